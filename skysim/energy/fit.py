"""Fit the Crazyflie cells (OCV curve, R0, RC pairs) to real battery logs.

Expected layout of ``data_dir`` (that of the shared data folder):

- ``cf21-hover-steps/combined_data.csv``: a Crazyflie 2.1 on its own 250 mAh cell, tests at fixed
  thrust commands, vbat every 100 ms. The current comes from the command through the firmware's
  battery-compensated mapping (command -> grams) and the power model (grams -> watts -> amps).
  Tests logged one after another without a restart of the drone form a *session*: the logger's
  clock runs on between them, and the cell rests in the gaps, so the motors-off tests after a
  motor test show the slow recovery over tens of seconds that one test alone cannot.
- ``cf20-battery-flights/Real_path_N.csv`` (optional): a Crazyflie 2.0 with three decks, Kalman z
  and vbat every 10 ms. The current comes from the hover-equivalent thrust m (g + a_z), with the
  mass and the decks' current of its build (``assets/drones/builds.toml``).

The CF2.0 flies another, older cell: it shares the OCV curve, the time constants and the
low-charge resistance rise (same chemistry and size) but gets its own resistances
(:data:`CF20_OWN`); its capacity is held at its pack's (a prior). The
CF2.1 parameters are written to ``out``, the CF2.0's to ``cf20_out`` when given.

Fit: ``scipy.optimize.least_squares``, robust (soft-L1) voltage residuals, each data set weighted
equally, the OCV steps pulled towards the firmware's table. Unknown initial charges of the fitted
sessions are fitted too. Every hover session is fitted: the sessions differ from one another by
more than any parameter explains (the apparent resistance of two sessions of one afternoon at
the same charge differs by 40 %), so a fixed split leaves out part of what the cell does, and
the cell's fast pair came out 4 mohm with a third of the sessions held out against 16-17 mohm
with all of them. The held-out hover score is cross-validated instead: the sessions fall into
``hover_holdout_every`` folds, and each fold is scored by a fit without it. A held-out session
starts from its first rested reading (or, without one, from the charge that reproduces its final
reading); CF2.0 flights from their pre-flight rest voltage. Of the CF2.0 flights every
``fit_every``-th is fitted and the rest held out.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from datetime import datetime
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy.optimize import brentq, least_squares
from scipy.signal import savgol_filter

from epds.core.atomic import write_json
from epds.core.cell import CellParams, voltage_trace
from epds.core.config import Field, check_section, read_json_object
from epds.core.drone import load_build
from epds.core.errors import ConfigError
from epds.core.logs import read_columns, standardise_columns
from epds.core.paths import shipped
from epds.core.units import GRAMS_PER_KG
from skysim.energy.power import PowerModel
from skysim.vehicle.build import build_airframe, build_power

HOVER_CSV = Path("cf21-hover-steps") / "combined_data.csv"
CF20_DIR = Path("cf20-battery-flights")
CF20_PATTERN = re.compile(r"Real_path_(\d+)\.csv")
HOVER_COLUMNS = ("timestamp (s)", "battery_voltage (V)", "thrust", "source_file")
HOVER_FILE_CLOCK = re.compile(r"_(\d{8}_\d{6})\.csv$")
"""A hover test's file name ends with the wall-clock date and time its logging started."""
PRIORS_FILE = ("data", "battery", "fit_priors.json")

ROBUST_SCALE_V = 0.03
"""Residuals beyond about this size (spikes, bumps of the airframe) count linearly, not squared."""

MIN_LOG_SAMPLES = 10
"""A hover log needs at least one second of samples to say anything about the cell."""

SIGNIFICANT_DIGITS = 6
"""Digits written to the parameter file; metrics are computed with the rounded parameters."""

FAST_PAIR_MAX_TAU_S = 20.0
"""With two RC pairs, the fast one (charge transfer, seconds) stays below this time constant
and the slow one (diffusion, tens to hundreds of seconds) above it."""

CF20_OWN_EXTRA: tuple[str, ...] = ()
"""Further parameters the CF2.0's cell may fit on its own (names of :data:`_START`)."""
CF20_OWN = ("r0_ohm", "r1_ohm", "r2_ohm", *CF20_OWN_EXTRA)
"""What the CF2.0's older cell fits on its own: its resistances, the slow pair's among them in
place of the capacity, which is held at its pack's. The rest (OCV curve, time constants, the
low-charge resistance rise) it shares with the CF2.1's. Fitting its own low-charge rise as well
was tried with every hover session fitted and the recovery counted per sample: the held-out
CF2.0 flights improve (median 0.0429 V against 0.0453 V), but the CF2.1's rise is then fixed by
its few low-charge hover sessions alone, and a session the fit has not seen is predicted far
worse (0.123 V cross-validated against 0.073 V with the rise shared): the CF2.0 flights, which
run down to 3.2 V, are what teaches the CF2.1 cell its low-charge behaviour."""

ABSENT_AT_ZERO = ("r1_ohm", "r2_ohm", "r0_low_soc_gain")
"""Parameters whose lower bound, zero, is a physical limit: a fitted zero says the logs show no
such effect (reported as ``parameters_at_zero``), not that the search range was too narrow. The
time constant of a pair without resistance means nothing and is not reported at its bound."""

_BOUNDS = {
    "r0_ohm": (0.0, 0.5),
    "r1_ohm": (0.0, 0.2),
    "tau1_s": (0.1, 100.0),
    "r2_ohm": (0.0, 0.2),
    "tau2_s": (FAST_PAIR_MAX_TAU_S, 2000.0),
    "r0_low_soc_gain": (0.0, 20.0),
    "r0_low_soc_scale": (0.02, 0.3),
    "ocv_step_log": (-3.0, 3.0),
    "current_factor": (0.5, 1.5),
}
"""Search ranges that keep the optimiser physical (the CF2.0's resistances share the CF2.1's)."""

_START = {
    "r0_ohm": 0.1,
    "r1_ohm": 0.01,
    "tau1_s": 0.5,
    "r2_ohm": 0.01,
    "tau2_s": 60.0,
    "r0_low_soc_gain": 1.0,
    "r0_low_soc_scale": 0.1,
    "current_factor": 1.0,
}
"""The optimiser's first start."""

_RESTARTS = ({"tau1_s": 2.0, "r0_low_soc_scale": 0.05},)
"""Further starts (changes to ``_START``): the voltage residuals are not convex in the time
constants and the low-charge resistance rise, and a single start can settle in a local
minimum; the fit keeps the start that ends with the lowest cost."""

_TEXT = Field(str)
_SPREAD = Field(float, minimum=0.0, maximum=1.0 / 3.0, exclusive_maximum=True)
_PRIORS_SPEC = {
    "source": _TEXT,
    "capacity_mah": Field(float, minimum=0.0, exclusive_minimum=True, unit="mAh"), "capacity_source": _TEXT,
    "v_full": Field(float, minimum=3.0, maximum=4.5, unit="V"), "v_full_source": _TEXT,
    "ocv_prior_soc": Field(list), "ocv_prior_volts": Field(list), "ocv_prior_source": _TEXT,
    "ocv_knots_soc": Field(list), "ocv_knots_source": _TEXT,
    "ocv_prior_weight_v": Field(float, minimum=0.0, exclusive_minimum=True, unit="V"), "ocv_prior_weight_source": _TEXT,
    "rc_pairs": Field(int, choices=(1, 2)), "rc_pairs_source": _TEXT,
    "recovery_weight": Field(str, choices=("own_group", "per_sample")), "recovery_weight_source": _TEXT,
    "capacity_rel_std": _SPREAD, "r0_rel_std": _SPREAD, "spread_source": _TEXT,
    "cycle_capacity_fade": Field(float, minimum=0.0, maximum=0.01), "cycle_resistance_growth": Field(float, minimum=0.0,
                                                                                                     maximum=0.05),
    "fleet_cycles_max": Field(float, minimum=0.0, maximum=2000.0, unit="cycles"), "ageing_source": _TEXT,
    "adc_step_v_nominal": Field(float, minimum=0.0, exclusive_minimum=True, unit="V"), "adc_step_source": _TEXT,
    "sensor_noise_std_v_default": Field(float, minimum=0.0, unit="V"), "sensor_noise_source": _TEXT,
    "hover_build": _TEXT, "hover_build_source": _TEXT,
    "hover_holdout_every": Field(int, minimum=2), "hover_holdout_source": _TEXT,
    "session_clock_tolerance_s": Field(float, minimum=0.0, unit="s"), "session_source": _TEXT,
    "unlogged_load_step_v": Field(float, minimum=0.0, exclusive_minimum=True, unit="V"), "unlogged_load_source": _TEXT,
    "motor_start": Field(dict),
    "cf20": Field(dict),
}
_MOTOR_START_SPEC = {
    "rest_window_s": Field(float, minimum=0.0, exclusive_minimum=True, unit="s"),
    "drop_v": Field(float, minimum=0.0, exclusive_minimum=True, unit="V"),
    "source": _TEXT,
}
_CF20_SPEC = {
    "build": _TEXT, "build_source": _TEXT,
    "capacity_mah": Field(float, minimum=0.0, exclusive_minimum=True, unit="mAh"), "capacity_source": _TEXT,
    "log_period_s": Field(float, minimum=0.0, exclusive_minimum=True, unit="s"),
    "resample_period_s": Field(float, minimum=0.0, exclusive_minimum=True, unit="s"), "log_period_source": _TEXT,
    "acceleration_window_s": Field(float, minimum=0.0, exclusive_minimum=True, unit="s"), "acceleration_source": _TEXT,
    "fit_every": Field(int, minimum=2), "fit_every_source": _TEXT,
}


@dataclass(frozen=True)
class Trace:
    """One log (or session of logs) as the fit sees it: measured vbat, the current drawn, and
    which samples count. ``rest_v`` is the first rested reading, NaN when the log has none."""

    name: str
    vbat: np.ndarray
    current_a: np.ndarray
    weight: np.ndarray
    period_s: float
    rest_v: float = float("nan")
    files: tuple[str, ...] = ()
    recovery: np.ndarray | None = None
    """Samples of a motors-off test that follows a motor test: the cell recovering after a load."""


@dataclass(frozen=True)
class HoverLog:
    """One hover test: its readings, thrust commands, logger clock (s) and wall-clock start."""

    name: str
    vbat: np.ndarray
    command: np.ndarray
    period_s: float
    times_s: np.ndarray
    started: datetime | None = None

    @property
    def motors_off(self) -> bool:
        return bool(self.command.max() == 0.0)


def _round(value: float) -> float:
    return float(f"{value:.{SIGNIFICANT_DIGITS}g}")


def _rmse(errors: list[np.ndarray]) -> float | None:
    if not errors:
        return None
    joined = np.concatenate(errors)
    return _round(float(np.sqrt(np.mean(joined**2)))) if joined.size else None


def _recovery_mask(trace: Trace) -> np.ndarray:
    """Which of a trace's weighted samples show the cell recovering after a load."""
    if trace.recovery is None:
        return np.zeros(len(trace.vbat), dtype=bool)
    return trace.recovery & (trace.weight > 0)


def recovery_rise(trace: Trace, volts: np.ndarray) -> float | None:
    """How far ``volts`` rise from the last motors-off reading before a trace's first recovering
    test (the motor test's tail after its motors stopped) to that test's mean: the recovery after
    the load, free of the level that the initial charge and the current model set. None without
    such a test, or when the motor test ends under load (the rise would hold the ohmic jump)."""
    recovering = np.flatnonzero(_recovery_mask(trace) & np.isfinite(trace.vbat))
    if not recovering.size:
        return None
    resting_a = float(np.max(trace.current_a[recovering]))
    before = np.flatnonzero(np.isfinite(trace.vbat[: recovering[0]]))
    if not before.size or trace.current_a[before[-1]] > resting_a:
        return None
    gaps = np.flatnonzero(np.diff(recovering) > 1)
    run = recovering[: gaps[0] + 1] if gaps.size else recovering
    return float(np.mean(volts[run]) - volts[before[-1]])


def _median_rmse(errors: list[np.ndarray]) -> float | None:
    """The median over logs of each log's RMSE: a few logs far off (a pack that the rest voltage
    misjudges) move it less than the pooled RMSE."""
    values = [float(np.sqrt(np.mean(e**2))) for e in errors if e.size]
    return _round(float(np.median(values))) if values else None


def load_priors(path: Path | None = None) -> dict[str, Any]:
    """The fit's priors, validated: what the logs cannot tell (``data/battery/fit_priors.json``)."""
    path = path if path is not None else shipped(*PRIORS_FILE)
    values = check_section(read_json_object(path, "fit priors"), _PRIORS_SPEC, str(path))
    values["motor_start"] = check_section(values["motor_start"], _MOTOR_START_SPEC, f"{path}: motor_start")
    values["cf20"] = check_section(values["cf20"], _CF20_SPEC, f"{path}: cf20")
    return values


def motor_start_index(vbat: np.ndarray, period_s: float, rules: dict[str, Any]) -> int | None:
    """The first sample at which the motors run, from the voltage alone; None if they never start.

    A real log starts with the drone resting on the ground: the motors are taken as started at
    the first reading more than ``drop_v`` below the median of the first ``rest_window_s``.
    """
    vbat = np.asarray(vbat, dtype=float)
    rest = max(1, int(round(rules["rest_window_s"] / period_s)))
    finite = vbat[:rest][np.isfinite(vbat[:rest])]
    if not finite.size:
        return None
    below = np.flatnonzero(vbat < float(np.median(finite)) - rules["drop_v"])
    return int(below[0]) if below.size else None


def read_hover_logs(csv_path: Path) -> list[HoverLog]:
    """Split the combined hover CSV into one log per source file, in file-name order (tiny logs dropped)."""
    where = str(csv_path)
    table = read_columns(csv_path)
    missing = [c for c in HOVER_COLUMNS if c not in table]
    if missing:
        raise ConfigError(f"{csv_path}: missing columns {missing}; expected {list(HOVER_COLUMNS)}")
    columns = standardise_columns(table, where)
    times, vbat, names = columns["time_s"], columns["vbat"], table["source_file"]
    try:
        command = np.asarray(table["thrust"], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{csv_path}: column 'thrust' holds non-numeric values; fix or drop those rows") from exc
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(vbat)) and np.all(np.isfinite(command))):
        raise ConfigError(f"{csv_path}: a row holds an empty time, voltage or thrust; fix or drop the row")
    names = np.asarray([str(n) for n in names])
    logs = []
    for name in sorted(set(names)):
        rows = names == name
        if np.count_nonzero(rows) < MIN_LOG_SAMPLES:
            continue
        clock = HOVER_FILE_CLOCK.search(name)
        started = datetime.strptime(clock.group(1), "%Y%m%d_%H%M%S") if clock else None
        logs.append(HoverLog(name=name, vbat=vbat[rows], command=command[rows],
                             period_s=float(np.median(np.diff(times[rows]))), times_s=times[rows], started=started))
    return logs


def has_unlogged_load_change(log: HoverLog, threshold_v: float) -> bool:
    """True if, under the test's constant thrust command, the 1 s median voltage steps up by more than threshold."""
    window = max(1, int(round(1.0 / log.period_s)))
    held = log.vbat[log.command == log.command.max()][2:]
    rises = [np.median(held[i : i + window]) - np.median(held[i - window : i]) for i in range(window, len(held) - window + 1)]
    return bool(rises) and max(rises) > threshold_v


def follows_on(previous: HoverLog, log: HoverLog, tolerance_s: float) -> bool:
    """True if ``log`` was recorded after ``previous`` without a restart of the drone: the logger's
    clock ran on between them by as much as the wall clock of their file names."""
    if previous.started is None or log.started is None or log.times_s[0] <= previous.times_s[-1]:
        return False
    wall_s = (log.started - previous.started).total_seconds()
    return abs((log.times_s[0] - previous.times_s[0]) - wall_s) <= tolerance_s


def hover_sessions(logs: list[HoverLog], tolerance_s: float) -> list[list[HoverLog]]:
    """Group tests recorded one after another on one power-up, in the order they were recorded."""
    sessions: list[list[HoverLog]] = []
    for log in sorted(logs, key=lambda log: (log.started is None, log.started or datetime.min, log.name)):
        if sessions and follows_on(sessions[-1][-1], log, tolerance_s):
            sessions[-1].append(log)
        else:
            sessions.append([log])
    return sessions


def _spin_up_free(command: np.ndarray) -> np.ndarray:
    """Weights of a test's samples: the first and every thrust rise (rotor spin-up) carry none."""
    weight = np.ones_like(command)
    weight[0] = 0.0
    weight[1:][np.diff(command) > 0] = 0.0
    return weight


def _hover_current(command: np.ndarray, vbat: np.ndarray, power: PowerModel) -> np.ndarray:
    grams = power.thrust_g_from_command(command)
    per_motor_n = np.repeat((grams / GRAMS_PER_KG * power.gravity_m_s2 / power.motor_count)[:, None],
                            power.motor_count, axis=1)
    return power.current(per_motor_n, vbat)


def hover_trace(log: HoverLog, power: PowerModel) -> Trace:
    """Current from the thrust command; the first sample and every thrust rise (rotor spin-up) carry no weight."""
    return Trace(log.name, log.vbat, _hover_current(log.command, log.vbat, power), _spin_up_free(log.command),
                 log.period_s, files=(log.name,))


def session_trace(session: list[HoverLog], power: PowerModel) -> Trace:
    """A session as one trace on a common 100 ms grid: logged samples where there are logs, the
    cell resting under the electronics' idle current (no readings, no weight) in the gaps.

    Named after its first motor test; ``rest_v`` is the first reading when the session opens with
    the motors off (the cell rested before the first test)."""
    period = float(np.median([log.period_s for log in session]))
    vbat, current, weight, recovery = [], [], [], []
    for k, log in enumerate(session):
        if k:
            gap = int(round((log.times_s[0] - session[k - 1].times_s[-1]) / period)) - 1
            vbat.append(np.full(max(gap, 0), np.nan))
            current.append(np.full(max(gap, 0), power.electronics_current_a))
            weight.append(np.zeros(max(gap, 0)))
            recovery.append(np.zeros(max(gap, 0), dtype=bool))
        vbat.append(log.vbat)
        after_load = log.motors_off and any(not earlier.motors_off for earlier in session[:k])
        recovery.append(np.full(len(log.vbat), after_load))
        current.append(_hover_current(log.command, log.vbat, power))
        weight.append(np.ones_like(log.vbat) if log.motors_off else _spin_up_free(log.command))
    motor = next((log.name for log in session if not log.motors_off), session[0].name)
    rest_v = float(np.median(session[0].vbat)) if session[0].motors_off else float("nan")
    return Trace(motor, np.concatenate(vbat), np.concatenate(current), np.concatenate(weight), period, rest_v,
                 tuple(log.name for log in session), np.concatenate(recovery))


def cf20_mass_and_power(priors: dict[str, Any], power: PowerModel | None = None) -> tuple[float, PowerModel]:
    """The CF2.0 flights' take-off mass (kg) and power model, from their build's airframe and decks."""
    build = load_build(priors["cf20"]["build"])
    return build_airframe(build).mass_kg, build_power(build, power)


def read_cf20_flight(path: Path, power: PowerModel, mass_kg: float, settings: dict[str, Any],
                     motor_rules: dict[str, Any]) -> Trace:
    """Resample a CF2.0 flight to 100 ms and derive its current from m (g + a_z) once the motors start."""
    columns = standardise_columns(read_columns(path), f"CF2.0 flight {path}", dt=settings["log_period_s"],
                                  required=("z", "vbat"))
    raw = np.column_stack([columns["z"], columns["vbat"]])
    if not np.all(np.isfinite(raw)):
        raise ConfigError(f"{path}: empty or non-numeric z or vbat readings; fix or drop those rows")
    block = int(round(settings["resample_period_s"] / settings["log_period_s"]))
    usable = len(raw) // block * block
    if usable < 2 * block:
        raise ConfigError(f"{path}: fewer than {2 * block} readings; a flight log needs at least two resampled periods")
    resampled = raw[:usable].reshape(-1, block, raw.shape[1]).mean(axis=1)
    z, vbat = resampled[:, 0], resampled[:, 1]
    period = settings["resample_period_s"]
    window = int(round(settings["acceleration_window_s"] / period)) | 1
    accel_z = savgol_filter(z, window, 2, deriv=2, delta=period) if len(z) >= window else np.zeros_like(z)
    rest = max(1, int(round(motor_rules["rest_window_s"] / period)))
    rest_v = float(np.median(vbat[:rest]))
    start = motor_start_index(vbat, period, motor_rules)
    start = len(vbat) if start is None else start
    motors_on = np.arange(len(vbat)) >= start
    thrust_n = np.where(motors_on, mass_kg * np.clip(power.gravity_m_s2 + accel_z, 0.0, None), 0.0)
    per_motor_n = np.repeat((thrust_n / power.motor_count)[:, None], power.motor_count, axis=1)
    current = power.current(per_motor_n, vbat)
    weight = (np.arange(len(vbat)) > start).astype(float)
    return Trace(path.name, vbat, current, weight, period, rest_v, (path.name,))


def cf20_flight_paths(folder: Path) -> list[Path]:
    """The CF2.0 flights in a folder, in flight-number order."""
    numbered = sorted((int(match.group(1)), path) for path in folder.glob("Real_path_*.csv")
                      if (match := CF20_PATTERN.fullmatch(path.name)))
    return [path for _, path in numbered]


def _robust(residual_v: np.ndarray) -> np.ndarray:
    """Signed square root of the soft-L1 cost, so a plain least-squares solver minimises soft-L1."""
    z = (residual_v / ROBUST_SCALE_V) ** 2
    return np.sign(residual_v) * ROBUST_SCALE_V * np.sqrt(2.0 * (np.sqrt(1.0 + z) - 1.0))


class _Layout:
    """Where each quantity sits in the optimiser's parameter vector."""

    def __init__(self, n_rc_pairs: int, n_ocv_steps: int, with_cf20: bool, n_train: int):
        pairs = ["r1_ohm", "tau1_s", "r2_ohm", "tau2_s"][: 2 * n_rc_pairs]
        self.cell_names = ["r0_ohm", *pairs, "r0_low_soc_gain", "r0_low_soc_scale"]
        self.cf20_names = [f"cf20_{n}" for n in CF20_OWN if n in ("r0_ohm", *pairs, *CF20_OWN_EXTRA, "current_factor")]
        self.names = self.cell_names + ["ocv_step_log"] * n_ocv_steps + (self.cf20_names if with_cf20 else [])
        self.n_rc_pairs = n_rc_pairs
        self.n_ocv_steps = n_ocv_steps
        self.with_cf20 = with_cf20
        self.cell = slice(0, len(self.cell_names))
        self.ocv = slice(self.cell.stop, self.cell.stop + n_ocv_steps)
        self.cf20 = slice(self.ocv.stop, self.ocv.stop + (len(self.cf20_names) if with_cf20 else 0))
        self.soc0 = slice(len(self.names), len(self.names) + n_train)
        self.size = len(self.names) + n_train

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        ranges = dict(_BOUNDS)
        if self.n_rc_pairs == 2:
            ranges["tau1_s"] = (_BOUNDS["tau1_s"][0], FAST_PAIR_MAX_TAU_S)
        spans = [ranges[name] if name in ranges else ranges[name.removeprefix("cf20_")] for name in self.names]
        n_train = self.size - len(self.names)
        lower = np.array([lo for lo, _ in spans] + [0.0] * n_train)
        upper = np.array([hi for _, hi in spans] + [1.0] * n_train)
        return lower, upper


def _ocv_volts(step_log: np.ndarray, prior_volts: np.ndarray) -> np.ndarray:
    """Monotone OCV through the prior's end points: prior steps rescaled by exp(step_log), renormalised."""
    logits = np.log(np.diff(prior_volts)) + step_log
    weights = np.exp(logits - logits.max())
    steps = (prior_volts[-1] - prior_volts[0]) * weights / weights.sum()
    volts = np.concatenate(([prior_volts[0]], prior_volts[0] + np.cumsum(steps)))
    volts[-1] = prior_volts[-1]
    return volts


def _cell_from_vector(
    x: np.ndarray, layout: _Layout, base: dict[str, Any], knots: np.ndarray, prior_volts: np.ndarray
) -> CellParams:
    return CellParams(
        **base,
        **{name: float(value) for name, value in zip(layout.cell_names, x[layout.cell])},
        ocv_soc=tuple(knots),
        ocv_volts=tuple(_ocv_volts(x[layout.ocv], prior_volts)),
    )


def _cf20_cell(cell: CellParams, x: np.ndarray, layout: _Layout, capacity_mah: float) -> CellParams:
    """The CF2.0's cell: the CF2.1 curve and time constants with its own parameters and pack capacity."""
    own = {name.removeprefix("cf20_"): float(value) for name, value in zip(layout.cf20_names, x[layout.cf20])}
    own.pop("current_factor", None)
    return replace(cell, capacity_mah=capacity_mah, **own)


def _cf20_current_factor(x: np.ndarray, layout: _Layout) -> float:
    """The fitted scale of the CF2.0 flights' modelled current (1 when it is not fitted)."""
    own = dict(zip(layout.cf20_names, x[layout.cf20]))
    return float(own.get("cf20_current_factor", 1.0))


def _rounded(params: CellParams) -> CellParams:
    values = params.to_json_dict()
    for name, value in values.items():
        if isinstance(value, float):
            values[name] = _round(value)
        elif isinstance(value, list):
            values[name] = [_round(v) for v in value]
    return CellParams(**values)


def soc_from_rest(params: CellParams, rest_v: float, electronics_a: float) -> float:
    """Charge of a cell resting at ``rest_v`` while the electronics draw their idle current."""
    soc = float(np.interp(rest_v, params.ocv_volts, params.ocv_soc))
    for _ in range(2):
        ocv = rest_v + electronics_a * params.r0_ohm * float(params.r0_factor(soc))
        soc = float(np.interp(ocv, params.ocv_volts, params.ocv_soc))
    return soc


def soc_from_final_rest(params: CellParams, trace: Trace) -> float:
    """Initial charge whose simulated final sample equals the measured one (the test's last, rested reading)."""

    def mismatch(soc0: float) -> float:
        return float(voltage_trace(params, trace.current_a, trace.period_s, soc0)[-1] - trace.vbat[-1])

    low, high = mismatch(0.0), mismatch(1.0)
    if low >= 0.0:
        return 0.0
    if high <= 0.0:
        return 1.0
    return float(brentq(mismatch, 0.0, 1.0, xtol=1e-9))


def held_out_soc0(params: CellParams, trace: Trace, electronics_a: float) -> float:
    """The initial charge of a trace the fit has not seen: from its first rested reading when it
    has one, else from its final reading."""
    if np.isfinite(trace.rest_v):
        return soc_from_rest(params, trace.rest_v, electronics_a)
    return soc_from_final_rest(params, trace)


def estimate_adc_step(vbat: np.ndarray, nominal_v: float) -> float:
    """Step of the logged readings (they are integer multiples of it), or the nominal one if they are not."""
    counts = np.round(vbat / nominal_v)
    step = float(np.sum(vbat * counts) / np.sum(counts**2))
    off_grid = np.max(np.abs(vbat - counts * step))
    return step if off_grid < 0.05 * step else nominal_v


def estimate_sensor_noise(rest_logs: list[HoverLog], adc_step_v: float, default_v: float) -> float:
    """Reading noise before quantisation, from how often a motors-off reading flickers to the next step.

    With noise sigma well below a step and the resting voltage anywhere within a step, two readings
    differ with probability 2 sigma / (sqrt(pi) step); the logs flicker by one step at most.
    """
    diffs = [np.diff(log.vbat) for log in rest_logs if len(log.vbat) > 2]
    if not diffs:
        return default_v
    changed = float(np.mean(np.abs(np.concatenate(diffs)) > adc_step_v / 2.0))
    return changed * np.sqrt(np.pi) / 2.0 * adc_step_v


@dataclass(frozen=True)
class RealLogs:
    """The logs of one data folder, split into what is fitted and what is held out."""

    hover: list[HoverLog]
    rest_only: list[HoverLog]
    excluded: dict[str, str]
    sessions: list[Trace]
    """Every hover session with a motor test, in the order of its first motor test's name."""
    folds: list[list[int]]
    """Cross-validation folds: indices into ``sessions``, each session in exactly one fold."""
    cf20_fit: list[Trace]
    cf20_test: list[Trace]


def load_real_logs(data_dir: Path, priors: dict[str, Any], power: PowerModel,
                   cf20_power: PowerModel | None = None, cf20_mass_kg: float | None = None) -> RealLogs:
    """Read a data folder and split it as the fit does: hover sessions (all of those with a motor
    test are fitted; for the held-out score they fall into ``hover_holdout_every`` folds, session i
    in fold i mod that number; an excluded test ends its session) and CF2.0 flights (every
    ``fit_every``-th, from the first, fitted)."""
    hover = read_hover_logs(data_dir / HOVER_CSV)
    excluded = {
        log.name: "unlogged load change under a constant thrust command"
        for log in hover
        if not log.motors_off and has_unlogged_load_change(log, priors["unlogged_load_step_v"])
    }
    rest_only = [log for log in hover if log.motors_off]
    sessions = []
    for session in hover_sessions(hover, priors["session_clock_tolerance_s"]):
        run: list[HoverLog] = []
        for log in session:
            if log.name in excluded:
                sessions.append(run)
                run = []
            else:
                run.append(log)
        sessions.append(run)
    with_motors = sorted((s for s in sessions if any(not log.motors_off for log in s)),
                         key=lambda s: next(log.name for log in s if not log.motors_off))
    every = int(priors["hover_holdout_every"])
    traces = [session_trace(s, power) for s in with_motors]
    folds = [fold for fold in ([i for i in range(len(traces)) if i % every == j] for j in range(every))
             if fold]
    if not traces:
        raise ConfigError(
            f"{data_dir / HOVER_CSV}: no usable motor test to fit; the file needs logs with a nonzero thrust command"
        )
    settings = priors["cf20"]
    paths = cf20_flight_paths(data_dir / CF20_DIR)
    flights = []
    if paths:
        if cf20_power is None or cf20_mass_kg is None:
            cf20_mass_kg, cf20_power = cf20_mass_and_power(priors, power)
        flights = [read_cf20_flight(path, cf20_power, cf20_mass_kg, settings, priors["motor_start"]) for path in paths]
    fit_every = int(settings["fit_every"])
    return RealLogs(
        hover=hover,
        rest_only=rest_only,
        excluded=excluded,
        sessions=traces,
        folds=folds,
        cf20_fit=[t for i, t in enumerate(flights) if i % fit_every == 0],
        cf20_test=[t for i, t in enumerate(flights) if i % fit_every != 0],
    )


def _copied_priors(priors: dict[str, Any]) -> dict[str, Any]:
    """The parameters a cell file takes from the priors unchanged, and their sources."""
    names = ("capacity_rel_std", "r0_rel_std", "cycle_capacity_fade", "cycle_resistance_growth", "fleet_cycles_max")
    sources = {name: priors[key] for name, key in (("capacity_mah", "capacity_source"), ("v_full", "v_full_source"),
                                                   ("capacity_rel_std", "spread_source"),
                                                   ("r0_rel_std", "spread_source"),
                                                   ("cycle_capacity_fade", "ageing_source"),
                                                   ("cycle_resistance_growth", "ageing_source"),
                                                   ("fleet_cycles_max", "ageing_source"))}
    return {name: float(priors[name]) for name in names} | {"sources": sources}


def fit_battery(data_dir: Path, out: Path, cf20_out: Path | None = None, *,
                priors: dict[str, Any] | None = None,
                progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fit the cells to the logs in ``data_dir``; write the CF2.1 parameter file ``out`` (and the
    CF2.0's ``cf20_out`` when given and the folder has CF2.0 flights); return the metrics.

    The metrics are JSON-serialisable: vbat RMSE on the fitted and held-out hover sessions and on
    the fitted and held-out CF2.0 flights (None without CF2.0 logs), counts (``n_files``: hover
    test files plus CF2.0 flight files read) and the fitted cell parameters. ``progress``, when
    given, is told of each fit as it starts (the fit on every session, then one per fold).
    """
    data_dir = Path(data_dir)
    out = Path(out)
    priors = priors if priors is not None else load_priors()
    power = build_power(load_build(priors["hover_build"]))
    cf20_settings = priors["cf20"]
    cf20_mass_kg, cf20_power = cf20_mass_and_power(priors, power)
    logs = load_real_logs(data_dir, priors, power, cf20_power, cf20_mass_kg)
    train, cf20_fit, cf20_test = logs.sessions, logs.cf20_fit, logs.cf20_test

    all_vbat = np.concatenate([log.vbat for log in logs.hover])
    adc_step = estimate_adc_step(all_vbat, priors["adc_step_v_nominal"])
    copied = _copied_priors(priors)
    sources = copied.pop("sources")
    base = {
        "source": (
            "Fitted by skysim.energy.fit.fit_battery to real Crazyflie logs (see 'fit'); capacity, v_full, "
            "per-drone spreads, ageing and the OCV prior from data/battery/fit_priors.json (see 'sources'); ADC step "
            "and reading noise measured from the logged vbat values."
        ),
        "capacity_mah": float(priors["capacity_mah"]),
        "v_full": float(priors["v_full"]),
        **copied,
        "adc_step_v": adc_step,
        "sensor_noise_std_v": estimate_sensor_noise(logs.rest_only, adc_step, priors["sensor_noise_std_v_default"]),
    }
    knots = np.asarray(priors["ocv_knots_soc"], dtype=float)
    prior_volts = np.interp(knots, priors["ocv_prior_soc"], priors["ocv_prior_volts"])
    idle_a = power.electronics_current_a
    prior_weight = priors["ocv_prior_weight_v"] / np.sqrt(len(knots) - 1)
    cf20_capacity = float(cf20_settings["capacity_mah"])
    cf20_idle_a = cf20_power.electronics_current_a
    cf20_count = sum(int(t.weight.sum()) for t in cf20_fit)

    def solve(sessions: list[Trace]) -> tuple[np.ndarray, _Layout]:
        """The optimiser's solution on these hover sessions and the fitted CF2.0 flights."""
        layout = _Layout(int(priors["rc_pairs"]), len(knots) - 1, bool(cf20_fit), len(sessions))
        lower, upper = layout.bounds()

        def start_vector(start: dict[str, float]) -> np.ndarray:
            x0 = np.zeros(layout.size)
            x0[layout.cell] = [start[name] for name in layout.cell_names]
            prior_cell = _cell_from_vector(x0, layout, base, knots, prior_volts)
            if layout.with_cf20:
                x0[layout.cf20] = [start[name.removeprefix("cf20_")] for name in layout.cf20_names]
            x0[layout.soc0] = [held_out_soc0(prior_cell, trace, idle_a) for trace in sessions]
            return np.clip(x0, lower, upper)

        recovering = [_recovery_mask(t) for t in sessions]
        recovery_group = priors["recovery_weight"] == "own_group" and any(m.any() for m in recovering)
        hover_count = sum(int(((t.weight > 0) & ~m).sum()) if recovery_group else int((t.weight > 0).sum())
                          for t, m in zip(sessions, recovering))
        recovery_count = sum(int(m.sum()) for m in recovering)

        def residuals(x: np.ndarray) -> np.ndarray:
            cell = _cell_from_vector(x, layout, base, knots, prior_volts)
            parts = []
            for trace, soc0, recovers in zip(sessions, x[layout.soc0], recovering):
                error = voltage_trace(cell, trace.current_a, trace.period_s, soc0) - trace.vbat
                if recovery_group:
                    parts.append(_robust(error[(trace.weight > 0) & ~recovers]) / np.sqrt(hover_count))
                    parts.append(_robust(error[recovers]) / np.sqrt(recovery_count))
                else:
                    parts.append(_robust(error[trace.weight > 0]) / np.sqrt(hover_count))
            if layout.with_cf20:
                cf20 = _cf20_cell(cell, x, layout, cf20_capacity)
                scale = _cf20_current_factor(x, layout)
                for trace in cf20_fit:
                    soc0 = soc_from_rest(cf20, trace.rest_v, cf20_idle_a * scale)
                    error = voltage_trace(cf20, trace.current_a * scale, trace.period_s, soc0) - trace.vbat
                    parts.append(_robust(error[trace.weight > 0]) / np.sqrt(cf20_count))
            parts.append(prior_weight * x[layout.ocv])
            return np.concatenate(parts)

        solutions = [least_squares(residuals, start_vector(_START | change), bounds=(lower, upper), x_scale="jac")
                     for change in ({}, *_RESTARTS)]
        return min(solutions, key=lambda found: found.cost).x, layout

    scored_folds = [fold for fold in logs.folds if len(fold) < len(train)]
    fits = 1 + len(scored_folds)
    if progress is not None:
        progress(f"fit 1 of {fits}: every hover session ({len(train)}) and {len(cf20_fit)} CF2.0 flights")
    solution_x, layout = solve(train)
    lower, upper = layout.bounds()
    recovering = [_recovery_mask(t) for t in train]
    recovery_count = sum(int(m.sum()) for m in recovering)
    cell = _rounded(_cell_from_vector(solution_x, layout, base, knots, prior_volts))
    train_soc0 = solution_x[layout.soc0]

    def errors(params: CellParams, trace: Trace, soc0: float) -> np.ndarray:
        simulated = voltage_trace(params, trace.current_a, trace.period_s, soc0)
        return (simulated - trace.vbat)[trace.weight > 0]

    train_errors = [errors(cell, t, s) for t, s in zip(train, train_soc0)]
    recovery_errors = [(voltage_trace(cell, t.current_a, t.period_s, s) - t.vbat)[m]
                       for t, s, m in zip(train, train_soc0, recovering) if m.any()]
    rises = [(recovery_rise(t, t.vbat), recovery_rise(t, voltage_trace(cell, t.current_a, t.period_s, s)))
             for t, s in zip(train, train_soc0)]
    rises = [(real, sim) for real, sim in rises if real is not None and sim is not None]
    session_errors: dict[str, np.ndarray] = {}
    for k, fold in enumerate(scored_folds, start=2):
        if progress is not None:
            progress(f"fit {k} of {fits}: without cross-validation fold {k - 1} ({len(fold)} sessions)")
        fold_x, fold_layout = solve([t for i, t in enumerate(train) if i not in fold])
        fold_cell = _rounded(_cell_from_vector(fold_x, fold_layout, base, knots, prior_volts))
        for i in fold:
            session_errors[train[i].name] = errors(fold_cell, train[i], held_out_soc0(fold_cell, train[i], idle_a))
    test_errors = list(session_errors.values())
    cf20: CellParams | None = None
    cf20_fit_errors: list[np.ndarray] = []
    cf20_test_errors: list[np.ndarray] = []
    if layout.with_cf20:
        cf20 = _rounded(_cf20_cell(cell, solution_x, layout, cf20_capacity))
        cf20_scale = _round(_cf20_current_factor(solution_x, layout))
        for group, sink in ((cf20_fit, cf20_fit_errors), (cf20_test, cf20_test_errors)):
            for trace in group:
                scaled = replace(trace, current_a=trace.current_a * cf20_scale)
                sink.append(errors(cf20, scaled, soc_from_rest(cf20, trace.rest_v, cf20_idle_a * cf20_scale)))

    near = 1e-4 * (upper - lower)
    at_zero = sorted({name for name, value, lo, tol in zip(layout.names, solution_x, lower, near)
                      if name.removeprefix("cf20_") in ABSENT_AT_ZERO and value - lo < tol})
    slow_pair_absent = "r2_ohm" in at_zero and (not layout.with_cf20 or "cf20_r2_ohm" in at_zero)
    undefined = {"tau2_s"} if slow_pair_absent else set()
    at_bound = sorted(
        {
            name
            for name, value, lo, hi, tol in zip(layout.names, solution_x, lower, upper, near)
            if (value - lo < tol or hi - value < tol) and name not in {*at_zero, *undefined}
        }
    )
    metrics: dict[str, Any] = {
        "rmse_hover_train_v": _rmse(train_errors),
        "rmse_hover_test_v": _rmse(test_errors),
        "rmse_hover_test_per_session_v": {name: _rmse([e]) for name, e in session_errors.items()},
        "rmse_recovery_train_v": _rmse(recovery_errors),
        "n_recovery_samples": recovery_count,
        "recovery_rise_real_v": [_round(real) for real, _ in rises],
        "recovery_rise_sim_v": [_round(sim) for _, sim in rises],
        "rmse_cf20_v": _rmse(cf20_test_errors),
        "rmse_cf20_fit_v": _rmse(cf20_fit_errors),
        "median_flight_rmse_cf20_v": _median_rmse(cf20_test_errors),
        "median_flight_rmse_cf20_fit_v": _median_rmse(cf20_fit_errors),
        "n_files": len(logs.hover) + len(cf20_fit) + len(cf20_test),
        "n_hover_train": len(train),
        "n_hover_test": sum(len(fold) for fold in scored_folds),
        "n_cf20_fit": len(cf20_fit),
        "n_cf20_test": len(cf20_test),
        "rc_pairs": layout.n_rc_pairs,
        "r0_ohm": cell.r0_ohm,
        "r1_ohm": cell.r1_ohm,
        "tau1_s": cell.tau1_s,
        "r2_ohm": cell.r2_ohm,
        "tau2_s": cell.tau2_s,
        "r0_low_soc_gain": cell.r0_low_soc_gain,
        "r0_low_soc_scale": cell.r0_low_soc_scale,
        "adc_step_v": cell.adc_step_v,
        "sensor_noise_std_v": cell.sensor_noise_std_v,
        "cf20_r0_ohm": None if cf20 is None else cf20.r0_ohm,
        "cf20_r1_ohm": None if cf20 is None else cf20.r1_ohm,
        "cf20_r2_ohm": None if cf20 is None else cf20.r2_ohm,
        "cf20_tau1_s": None if cf20 is None else cf20.tau1_s,
        "cf20_r0_low_soc_gain": None if cf20 is None else cf20.r0_low_soc_gain,
        "parameters_at_search_bound": at_bound,
        "parameters_at_zero": at_zero,
    }
    cf20_file = None if cf20 is None or cf20_out is None else Path(cf20_out)
    fit_record = {
        "method": (
            "least_squares, soft-L1 voltage residuals (scale %.3g V), hover sessions and CF2.0 flights weighted "
            "equally (the recovery after a load as the priors' recovery_weight says), OCV steps pulled towards the "
            "firmware table; current = power model (data/power/cf21_power.json, with each build's deck current) at "
            "the logged vbat; every hover session fitted, rmse_hover_test_v cross-validated over hover_cv_folds "
            "(each fold's sessions scored by a fit without them)" % ROBUST_SCALE_V
        ),
        **metrics,
        "hover_csv": HOVER_CSV.as_posix(),
        "hover_build": priors["hover_build"],
        "hover_train_sessions": [list(t.files) for t in train],
        "hover_cv_folds": [[list(train[i].files) for i in fold] for fold in scored_folds],
        "hover_train_soc0": [_round(float(s)) for s in train_soc0],
        "hover_excluded_files": logs.excluded,
        "hover_rest_only_files": [log.name for log in logs.rest_only],
        "cf20_fit_files": [t.name for t in cf20_fit],
        "cf20_test_files": [t.name for t in cf20_test],
        "cf20_cell_file": None if cf20_file is None else cf20_file.name,
    }
    write_json(out, {**cell.to_json_dict(), "sources": sources, "fit": fit_record}, sort_keys=False)
    result = {"out": str(out), **metrics}
    if cf20_file is not None and cf20 is not None:
        cf20_values = cf20.to_json_dict() | {
            "source": (
                "Crazyflie 2.0 cell of the public CF2.0 battery flights, fitted by skysim.energy.fit.fit_battery jointly "
                f"with the Crazyflie 2.1 cell ({out.name}): the same OCV curve, time constants and low-charge "
                "resistance rise, its own resistances; capacity held at its pack's (data/battery/fit_priors.json cf20); a single measured pack, so no spread or ageing."
            ),
            "capacity_rel_std": 0.0, "r0_rel_std": 0.0, "fleet_cycles_max": 0.0,
        }
        cf20_sources = sources | {"capacity_mah": cf20_settings["capacity_source"],
                                  "mass": f"build {cf20_settings['build']} (assets/drones/builds.toml)"}
        cf20_fit_record = {
            "method": f"fitted jointly with the Crazyflie 2.1 cell; the whole fit's record is in {out.name}",
            "build": cf20_settings["build"],
            "mass_kg": _round(cf20_mass_kg),
            "rmse_cf20_fit_v": metrics["rmse_cf20_fit_v"],
            "rmse_cf20_v": metrics["rmse_cf20_v"],
            "median_flight_rmse_cf20_fit_v": metrics["median_flight_rmse_cf20_fit_v"],
            "median_flight_rmse_cf20_v": metrics["median_flight_rmse_cf20_v"],
            "n_cf20_fit": metrics["n_cf20_fit"],
            "n_cf20_test": metrics["n_cf20_test"],
        }
        write_json(cf20_file, {**cf20_values, "sources": cf20_sources, "fit": cf20_fit_record}, sort_keys=False)
        result["cf20_out"] = str(cf20_file)
    return result

"""The real battery logs the fit and the validation read, as traces of vbat and current.

Expected layout of a data folder (that of the shared data folder):

- ``cf21-hover-steps/combined_data.csv``: a Crazyflie 2.1 on its own 250 mAh cell, tests at fixed
  thrust commands, vbat every 100 ms. The current comes from the command through the firmware's
  battery-compensated mapping (command -> grams) and the power model (grams -> watts -> amps).
  Tests logged one after another without a restart of the drone form a *session*: the logger's
  clock runs on between them, and the cell rests in the gaps, so the motors-off tests after a
  motor test show the slow recovery over tens of seconds that one test alone cannot.
- ``cf20-battery-flights/Real_path_N.csv`` (optional): a Crazyflie 2.0 with three decks, Kalman z
  and vbat every 10 ms. The current comes from the hover-equivalent thrust m (g + a_z), with the
  mass and the decks' current of its build (``assets/drones/builds.toml``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
from scipy.signal import savgol_filter

from epds.core.drone import load_build
from epds.core.errors import ConfigError
from epds.core.logs import read_columns, standardise_columns
from epds.core.units import GRAMS_PER_KG
from skysim.energy.power import PowerModel, build_power
from skysim.vehicle.build import build_airframe

HOVER_CSV = Path("cf21-hover-steps") / "combined_data.csv"
CF20_DIR = Path("cf20-battery-flights")
CF20_PATTERN = re.compile(r"Real_path_(\d+)\.csv")
HOVER_COLUMNS = ("timestamp (s)", "battery_voltage (V)", "thrust", "source_file")
HOVER_FILE_CLOCK = re.compile(r"_(\d{8}_\d{6})\.csv$")
"""A hover test's file name ends with the wall-clock date and time its logging started."""

MIN_LOG_SAMPLES = 10
"""A hover log needs at least one second of samples to say anything about the cell."""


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

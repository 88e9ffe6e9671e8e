"""The battery fit's priors: what the logs cannot tell (capacities, spreads between packs,
ageing, the OCV prior) and the fit's settings, each with its source
(``data/battery/fit_priors.json``).

Each table is declared once, as a dataclass whose fields carry their checks; :func:`load_priors`
returns the checked values as a dict, so that a caller can override a setting with ``|``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from epds.core.cell import MAX_FLEET_CYCLES, SPREAD_CLIP_SIGMA
from epds.core.config import check_section, read_json_object, setting, spec_of
from epds.core.paths import shipped

PRIORS_FILE = ("data", "battery", "fit_priors.json")


def _spread() -> Any:
    """A relative spread between packs, below what lets a clipped draw reach zero."""
    return setting(float, minimum=0.0, maximum=1.0 / SPREAD_CLIP_SIGMA, exclusive_maximum=True)


@dataclass(frozen=True)
class FitPriors:
    """The top level of the priors file; ``motor_start`` and ``cf20`` are the tables below."""

    source: str = setting(str)
    capacity_mah: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="mAh")
    capacity_source: str = setting(str)
    v_full: float = setting(float, minimum=3.0, maximum=4.5, unit="V")
    v_full_source: str = setting(str)
    ocv_prior_soc: list = setting(list)
    ocv_prior_volts: list = setting(list)
    ocv_prior_source: str = setting(str)
    ocv_knots_soc: list = setting(list)
    ocv_knots_source: str = setting(str)
    ocv_prior_weight_v: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="V")
    ocv_prior_weight_source: str = setting(str)
    rc_pairs: int = setting(int, choices=(1, 2))
    rc_pairs_source: str = setting(str)
    recovery_weight: str = setting(str, choices=("own_group", "per_sample"))
    recovery_weight_source: str = setting(str)
    capacity_rel_std: float = _spread()
    r0_rel_std: float = _spread()
    spread_source: str = setting(str)
    cycle_capacity_fade: float = setting(float, minimum=0.0, maximum=0.01)
    cycle_resistance_growth: float = setting(float, minimum=0.0, maximum=0.05)
    fleet_cycles_max: float = setting(float, minimum=0.0, maximum=MAX_FLEET_CYCLES, unit="cycles")
    ageing_source: str = setting(str)
    adc_step_v_nominal: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="V")
    adc_step_source: str = setting(str)
    sensor_noise_std_v_default: float = setting(float, minimum=0.0, unit="V")
    sensor_noise_source: str = setting(str)
    hover_build: str = setting(str)
    hover_build_source: str = setting(str)
    hover_holdout_every: int = setting(int, minimum=2)
    hover_holdout_source: str = setting(str)
    session_clock_tolerance_s: float = setting(float, minimum=0.0, unit="s")
    session_source: str = setting(str)
    unlogged_load_step_v: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="V")
    unlogged_load_source: str = setting(str)
    motor_start: dict = setting(dict)
    cf20: dict = setting(dict)


@dataclass(frozen=True)
class MotorStart:
    """How a real log's motor start is found from its voltage (``motor_start``)."""

    rest_window_s: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="s")
    drop_v: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="V")
    source: str = setting(str)


@dataclass(frozen=True)
class Cf20Flights:
    """The CF2.0 battery flights: their build, pack, log rate and which of them are fitted (``cf20``)."""

    build: str = setting(str)
    build_source: str = setting(str)
    capacity_mah: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="mAh")
    capacity_source: str = setting(str)
    log_period_s: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="s")
    resample_period_s: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="s")
    log_period_source: str = setting(str)
    acceleration_window_s: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="s")
    acceleration_source: str = setting(str)
    fit_every: int = setting(int, minimum=2)
    fit_every_source: str = setting(str)


def load_priors(path: Path | None = None) -> dict[str, Any]:
    """The fit's priors, validated (``data/battery/fit_priors.json`` unless ``path`` is given)."""
    path = path if path is not None else shipped(*PRIORS_FILE)
    values = check_section(read_json_object(path, "fit priors"), spec_of(FitPriors), str(path))
    values["motor_start"] = check_section(values["motor_start"], spec_of(MotorStart), f"{path}: motor_start")
    values["cf20"] = check_section(values["cf20"], spec_of(Cf20Flights), f"{path}: cf20")
    return values

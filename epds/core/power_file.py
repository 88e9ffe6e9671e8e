"""The Crazyflie's power data (``data/power/cf21_power.json``), read and checked in one place.

The file holds Bitcraze's thrust-stand table, the power fit made from it and the current the
electronics draw with the motors off. The simulator builds its power model from it
(:func:`skysim.energy.power.load_power_model`); the planner and the pads' charger need only
the electronics' current (:func:`electronics_current_a`), the on-pad load of a powered drone.

>>> round(electronics_current_a(), 3)
0.24
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from epds.core.config import Field, check_section, read_json_object
from epds.core.errors import ConfigError
from epds.core.paths import shipped

POWER_FILE = ("data", "power", "cf21_power.json")

_POSITIVE = Field(float, minimum=0.0, exclusive_minimum=True)
_POWER_SPEC = {
    "source": Field(str),
    "electronics_current_a": Field(float, minimum=0.0, exclusive_minimum=True, maximum=1.0, unit="A"),
    "motor_power_w_per_g": _POSITIVE,
    "motors_spinning_power_w": Field(float, minimum=0.0),
    "motor_count": Field(int, minimum=1),
    "min_supply_voltage_v": _POSITIVE,
    "gravity_m_s2": _POSITIVE,
    "command_full_scale_g": _POSITIVE,
    "command_max": _POSITIVE,
    "paper_voltage_to_current": Field(dict),
    "bitcraze_table": Field(list),
}
_PAPER_SPEC = {"slope_a_per_v": Field(float), "intercept_a": Field(float), "source": Field(str, required=False)}
_TABLE_ROW_SPEC = {name: Field(float) for name in ("pwm_percent", "thrust_g", "current_a", "voltage_v")}


def read_power_file(path: Path | str | None = None) -> dict[str, Any]:
    """The power file's values (default: the shipped Crazyflie 2.1 file), validated: the
    paper's regression as a checked dict and the thrust-stand table as checked rows."""
    path = Path(path) if path is not None else shipped(*POWER_FILE)
    raw = read_json_object(path, "the power model")
    values = check_section({k: v for k, v in raw.items() if k in _POWER_SPEC}, _POWER_SPEC, str(path))
    values["paper_voltage_to_current"] = check_section(values["paper_voltage_to_current"], _PAPER_SPEC,
                                                       f"{path}: paper_voltage_to_current")
    rows = values["bitcraze_table"]
    if len(rows) < 2:
        raise ConfigError(f"{path}: field 'bitcraze_table' must list at least two rows of {sorted(_TABLE_ROW_SPEC)}")
    values["bitcraze_table"] = [
        check_section({k: r.get(k) for k in _TABLE_ROW_SPEC} if isinstance(r, dict) else r, _TABLE_ROW_SPEC,
                      f"{path}: bitcraze_table row {i + 1}") for i, r in enumerate(rows)]
    return values


def electronics_current_a(path: Path | str | None = None) -> float:
    """What the Crazyflie's own electronics draw with the motors off (A)."""
    return float(read_power_file(path)["electronics_current_a"])

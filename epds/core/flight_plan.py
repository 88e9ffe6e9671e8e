"""How a segment is flown, as both sides need it: ``assets/flight/plan.toml``, read once.

The simulator turns these settings into timed reference legs (:mod:`skysim.flight.plan`);
the planner times segments with the same climb and descent speeds, hovers and return lanes
(:meth:`PlanSettings.vertical_legs`), so the two agree on a segment's flight time. The
cruise speed's default and limits live here too: every configuration that sets a speed is
checked against them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from epds.core.config import Field, read_section, read_toml, setting
from epds.core.errors import ConfigError
from epds.core.limits import MAX_SEGMENT_S
from epds.core.paths import shipped


@dataclass(frozen=True)
class PlanSettings:
    """The validated flight-plan settings (see ``assets/flight/plan.toml`` for each one)."""

    climb_speed_mps: float = setting(float, minimum=0.0, exclusive_minimum=True)
    descend_speed_mps: float = setting(float, minimum=0.0, exclusive_minimum=True)
    hover_s: float = setting(float, minimum=0.0, maximum=MAX_SEGMENT_S, unit="s")
    return_lane_offset_m: float = setting(float, minimum=0.0)
    cruise_speed_mps: float = setting(float, minimum=0.0, exclusive_minimum=True)
    min_cruise_speed_mps: float = setting(float, minimum=0.0, exclusive_minimum=True)
    max_cruise_speed_mps: float = setting(float, minimum=0.0, exclusive_minimum=True)
    touchdown_height_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    touchdown_speed_mps: float = setting(float, minimum=0.0, exclusive_minimum=True)
    landing_timeout_s: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_SEGMENT_S, unit="s")
    node_zone_radius_m: float = setting(float, minimum=0.0)
    node_zone_margin_s: float = setting(float, minimum=0.0, maximum=MAX_SEGMENT_S, unit="s")
    hold_spacing_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    launch_bay_offset_m: float = setting(float, minimum=0.0, exclusive_minimum=True)
    separation_m: float = setting(float, minimum=0.0, exclusive_minimum=True)

    def vertical_legs(self, z_from: float, z_to: float, cruise_m: float) -> tuple[float, float, float]:
        """(climb m, descent m, fixed s) of a segment cruising at ``cruise_m``: the time of
        its vertical legs and its two hovers, which do not depend on the cruise speed."""
        climb = max(cruise_m - z_from, 0.0)
        descent = max(cruise_m - z_to, 0.0)
        fixed = climb / self.climb_speed_mps + 2 * self.hover_s + descent / self.descend_speed_mps
        return climb, descent, fixed

    def speed_field(self, required: bool = True) -> Field:
        """The configuration field of a cruise speed: within this file's limits, default its speed."""
        return Field(float, minimum=self.min_cruise_speed_mps, maximum=self.max_cruise_speed_mps,
                     required=required, default=self.cruise_speed_mps, unit="m/s")

    def check_speed(self, speed_mps: float, where: str) -> float:
        """``speed_mps`` if it lies within the cruise limits, else ConfigError naming ``where``."""
        if not self.min_cruise_speed_mps <= speed_mps <= self.max_cruise_speed_mps:
            raise ConfigError(f"{where}: cruise speed {speed_mps} m/s is outside {self.min_cruise_speed_mps}-"
                              f"{self.max_cruise_speed_mps} m/s (assets/flight/plan.toml)")
        return float(speed_mps)


def load_plan_settings(path: str | Path | None = None) -> PlanSettings:
    """Read and validate the flight-plan settings (default ``assets/flight/plan.toml``)."""
    path = Path(path) if path is not None else shipped("assets", "flight", "plan.toml")
    settings = read_section(PlanSettings, read_toml(path), str(path))
    if not settings.min_cruise_speed_mps <= settings.cruise_speed_mps <= settings.max_cruise_speed_mps:
        raise ConfigError(f"{path}: cruise_speed_mps {settings.cruise_speed_mps} lies outside "
                          f"min_cruise_speed_mps-max_cruise_speed_mps; fix the limits or the default")
    return settings

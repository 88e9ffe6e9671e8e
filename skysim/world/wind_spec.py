"""The one-word wind specs of the command line and of scenarios, and the paper's presets.

The paper's dataset was flown with an adjustable fan standing North, South or East of the
city model; :func:`wind_from_spec` rebuilds those conditions from one-word presets such as
``N6.1`` using the fan geometry in ``assets/wind/presets.toml``, and wraps the field in the
city's flow round the buildings (:class:`~skysim.world.city_flow.CityFlow`) when given them.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import numpy as np

from epds.core.config import Field, check_value, read_toml
from epds.core.errors import ConfigError
from epds.core.limits import MAX_WIND_KMH
from epds.core.paths import shipped
from epds.core.units import KMH_PER_MPS
from skysim.world.city_flow import CityFlow, load_city_flow_settings
from skysim.world.wind import ConstantWind, FanWind, Gusts, NoWind, WindField

if TYPE_CHECKING:
    from epds.core.layout import Building

COMPASS_DEG = {"N": 0.0, "E": 90.0, "S": 180.0, "W": 270.0}
"""Bearing of each side a fan may stand on, i.e. where its wind comes from."""

_SPEC_FORMS = (
    "none; <N|E|S|W><km/h> or <N|E|S|W>:<km/h> for a fan on that side (e.g. N6.1, e:7.6); "
    "const:vx,vy,vz for a uniform wind in m/s"
)


@dataclass(frozen=True)
class FanSettings:
    """The preset fan's geometry and turbulence, as read from the presets file."""

    distance_from_edge_m: float
    outlet_radius_m: float
    outlet_height_m: float
    spread_half_angle_deg: float
    core_length_diameters: float
    turbulence_intensity: float
    gust_modes: int
    gust_min_hz: float
    gust_max_hz: float


@dataclass(frozen=True)
class WindPresets:
    """The paper's wind conditions and the fan that reproduces them."""

    fan: FanSettings
    speeds_kmh: tuple[float, ...]
    sides: tuple[str, ...]

    def names(self) -> list[str]:
        """Preset names: ``none`` then e.g. ``N6.1`` for every side and speed."""
        return ["none"] + [f"{side}{speed:g}" for speed, side in product(self.speeds_kmh, self.sides)]


def _check_keys(table: object, expected: set[str], where: str) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a table")
    unknown = sorted(set(table) - expected)
    missing = sorted(expected - set(table))
    if unknown:
        raise ConfigError(
            f"{where}: unknown key(s) {', '.join(unknown)}; expected {', '.join(sorted(expected))}"
        )
    if missing:
        raise ConfigError(f"{where}: missing key(s) {', '.join(missing)}")
    return table


def load_presets(path: Path | str | None = None) -> WindPresets:
    """Read and validate the presets file (default ``assets/wind/presets.toml``)."""
    path = Path(path) if path is not None else shipped("assets", "wind", "presets.toml")
    doc = read_toml(path)
    _check_keys(doc, {"paper", "fan"}, str(path))
    fan = _check_keys(doc["fan"], {f.name for f in dataclasses.fields(FanSettings)}, "fan")
    paper = _check_keys(doc["paper"], {"speeds_kmh", "from"}, "paper")

    strictly_positive = {"outlet_radius_m", "spread_half_angle_deg", "core_length_diameters",
                         "gust_min_hz", "gust_max_hz"}
    values = {key: check_value(fan[key], Field(float, minimum=0.0, exclusive_minimum=key in strictly_positive),
                               f"fan.{key}") for key in fan}
    if not values["gust_modes"].is_integer() or values["gust_modes"] < 1:
        raise ConfigError(f"fan.gust_modes must be a whole number >= 1, got {fan['gust_modes']}")
    values["gust_modes"] = int(values["gust_modes"])
    if values["spread_half_angle_deg"] >= 90:
        raise ConfigError(
            f"fan.spread_half_angle_deg must be < 90, got {values['spread_half_angle_deg']}"
        )
    if values["gust_max_hz"] < values["gust_min_hz"]:
        raise ConfigError("fan.gust_max_hz must be >= fan.gust_min_hz")

    speeds, sides = paper["speeds_kmh"], paper["from"]
    if not isinstance(speeds, list) or not isinstance(sides, list):
        raise ConfigError("paper.speeds_kmh and paper.from must be lists")
    speeds_kmh = tuple(check_value(v, Field(float, minimum=0.0), "paper.speeds_kmh") for v in speeds)
    bad_sides = [s for s in sides if s not in COMPASS_DEG]
    if bad_sides:
        raise ConfigError(f"paper.from has unknown side(s) {bad_sides!r}; use {', '.join(COMPASS_DEG)}")
    return WindPresets(FanSettings(**values), speeds_kmh, tuple(sides))


def _spec_error(spec: str, problem: str, presets: WindPresets) -> ConfigError:
    return ConfigError(
        f"wind spec {spec!r}: {problem}. Paper presets: {', '.join(presets.names())}. "
        f"Forms: {_SPEC_FORMS}"
    )


def _preset_fan(side: str, speed_kmh: float, bounds: tuple[float, float, float, float],
                fan: FanSettings, seed: int) -> FanWind:
    """A fan outside the city on ``side``, aimed at the centre, giving ``speed_kmh`` there."""
    xmin, xmax, ymin, ymax = bounds
    bearing = math.radians(COMPASS_DEG[side])
    toward_fan = np.array([math.sin(bearing), math.cos(bearing)])
    half_width = abs(toward_fan[0]) * (xmax - xmin) / 2 + abs(toward_fan[1]) * (ymax - ymin) / 2
    to_centre = half_width + fan.distance_from_edge_m
    centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
    position = np.append(centre + toward_fan * to_centre, fan.outlet_height_m)
    speed = speed_kmh / KMH_PER_MPS
    core_length = fan.core_length_diameters * 2 * fan.outlet_radius_m
    gusts = Gusts(fan.turbulence_intensity, fan.gust_modes, (fan.gust_min_hz, fan.gust_max_hz),
                  convective_speed=speed, seed=seed)
    return FanWind(position, np.append(-toward_fan, 0.0), speed * max(1.0, to_centre / core_length),
                   fan.outlet_radius_m, fan.spread_half_angle_deg,
                   core_length_diameters=fan.core_length_diameters, gusts=gusts)


_SIDE_SPEED = re.compile(r"^([A-Za-z])\s*:?\s*([-+]?(?:\d+\.?\d*|\.\d+))$")


def wind_from_spec(spec: str, bounds: tuple[float, float, float, float], seed: int, *,
                   presets_path: Path | str | None = None,
                   buildings: Iterable[Building] | None = None,
                   city_flow_path: Path | str | None = None) -> WindField:
    """Build a wind field from a one-word spec for a city spanning ``bounds`` (x/y, metres).

    ``none`` is still air; ``N6.1`` (also ``n6.1``, ``N:6.1``) puts the preset fan North of
    the city so the mean wind at the centre (at the fan's height) is 6.1 km/h from North, with
    seeded gusts; the paper's conditions are listed by :meth:`WindPresets.names`, other
    non-negative speeds from N, E, S or W work the same way. ``const:vx,vy,vz`` is a uniform
    wind in m/s. With ``buildings`` (a layout's ``buildings.values()``) the wind meets them:
    a :class:`~skysim.world.city_flow.CityFlow` (coefficients from ``city_flow_path``, default
    ``assets/wind/city_flow.toml``) adds upwash at windward faces and shelter in wakes.
    """
    field = _open_field(spec, bounds, seed, presets_path)
    if buildings is None or isinstance(field, NoWind):
        return field
    return CityFlow(field, buildings, load_city_flow_settings(city_flow_path))


def _open_field(spec: str, bounds: tuple[float, float, float, float], seed: int,
                presets_path: Path | str | None) -> WindField:
    """The wind a spec names, as it blows with nothing in its way."""
    text = spec.strip()
    if text.lower() == "none":
        return NoWind()
    presets = load_presets(presets_path)
    if text.lower().startswith("const:"):
        parts = text[len("const:"):].split(",")
        try:
            components = [float(p) for p in parts]
        except ValueError:
            components = []
        if len(components) != 3 or not all(math.isfinite(c) for c in components):
            raise _spec_error(spec, "const needs three numbers vx,vy,vz in m/s", presets)
        if math.hypot(*components) * KMH_PER_MPS > MAX_WIND_KMH:
            raise _spec_error(spec, f"a wind of {math.hypot(*components):g} m/s is beyond the "
                              f"{MAX_WIND_KMH:g} km/h a wind spec may give", presets)
        return ConstantWind(components)

    match = _SIDE_SPEED.match(text)
    if match is None:
        raise _spec_error(spec, "unknown preset", presets)
    side, speed_kmh = match.group(1).upper(), float(match.group(2))
    if side not in COMPASS_DEG:
        raise _spec_error(spec, f"unknown side {side!r}", presets)
    if not 0 <= speed_kmh <= MAX_WIND_KMH:
        raise _spec_error(spec, f"wind speed must lie in 0-{MAX_WIND_KMH:g} km/h, got {speed_kmh:g}", presets)

    coords = [float(b) for b in bounds]
    valid = len(coords) == 4 and all(map(math.isfinite, coords))
    if not valid or coords[0] > coords[1] or coords[2] > coords[3]:
        raise ConfigError(
            f"city bounds must be finite (xmin, xmax, ymin, ymax) with min <= max, got {bounds!r}"
        )
    return _preset_fan(side, speed_kmh, tuple(coords), presets.fan, seed)

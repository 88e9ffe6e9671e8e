"""Wind fields: the air velocity every drone sees, evaluated for all drones at once.

Conventions: x East, y North, z up, metres, seconds. A field maps a time and an (N, 3) array
of positions to an (N, 3) array of air velocities in m/s. Wind *direction* is reported the
way an anemometer does: the compass bearing the wind comes FROM (0 = North, 90 = East), so a
wind "from North" blows toward -y.

The paper's dataset was flown with an adjustable fan standing North, South or East of the
city model; :func:`wind_from_spec` rebuilds those conditions from one-word presets such as
``N6.1`` using the fan geometry in ``assets/wind/presets.toml``. Fields are pure functions of
time and position (turbulence included), so a flight can be replayed or evaluated at any
instant without state.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from itertools import product
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Protocol, Sequence, runtime_checkable

import numpy as np

from epds.core.config import Field, check_value, read_toml
from epds.core.errors import ConfigError
from epds.core.limits import MAX_WIND_KMH
from epds.core.paths import shipped
from epds.core.units import KMH_PER_MPS

if TYPE_CHECKING:
    from epds.core.layout import Building

COMPASS_DEG = {"N": 0.0, "E": 90.0, "S": 180.0, "W": 270.0}
"""Bearing of each side a fan may stand on, i.e. where its wind comes from."""

CALM_MS = 1e-9
"""Horizontal speeds below this (m/s) count as calm: numerical noise, not a direction."""

_SPEC_FORMS = (
    "none; <N|E|S|W><km/h> or <N|E|S|W>:<km/h> for a fan on that side (e.g. N6.1, e:7.6); "
    "const:vx,vy,vz for a uniform wind in m/s"
)


def _points(positions: np.ndarray) -> np.ndarray:
    """Positions as a float (N, 3) array; anything else is a caller bug."""
    pts = np.asarray(positions, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {pts.shape}")
    return pts


@runtime_checkable
class WindField(Protocol):
    """Anything that gives the air velocity (N, 3) in m/s at time t for (N, 3) positions."""

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray: ...


class _Summable:
    """Lets concrete fields be combined with ``+`` into a :class:`CompositeWind`."""

    def __add__(self, other: WindField) -> CompositeWind:
        return CompositeWind([self, other])


class NoWind(_Summable):
    """Still air."""

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        return np.zeros_like(_points(positions))

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        return self.velocity(0.0, positions)


class ConstantWind(_Summable):
    """The same air velocity everywhere and always."""

    def __init__(self, velocity_xyz: Sequence[float]):
        vel = np.asarray(velocity_xyz, dtype=float)
        if vel.shape != (3,) or not np.all(np.isfinite(vel)):
            raise ConfigError(
                f"constant wind needs three finite components in m/s, got {velocity_xyz!r}"
            )
        self.velocity_xyz = vel

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        vel = np.empty(_points(positions).shape)
        vel[:] = self.velocity_xyz
        return vel

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        return self.velocity(0.0, positions)


class CompositeWind(_Summable):
    """The sum of several fields, e.g. a fan plus a steady draught."""

    def __init__(self, fields: Sequence[WindField]):
        flat: list[WindField] = []
        for field in fields:
            flat.extend(field.fields if isinstance(field, CompositeWind) else [field])
        self.fields = tuple(flat)

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        pts = _points(positions)
        total = np.zeros_like(pts)
        for field in self.fields:
            total += field.velocity(t, pts)
        return total

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        """Sum of the parts' gust-free fields (each part must have ``mean_velocity``)."""
        pts = _points(positions)
        return sum((field.mean_velocity(pts) for field in self.fields), np.zeros_like(pts))


class Gusts:
    """Seeded, stateless unit fluctuations: a few random plane waves per velocity component.

    Each component is a sum of ``modes`` sinusoids with random frequency in ``band_hz``,
    random phase and random propagation direction; the wavelength follows Taylor's frozen
    turbulence, convective_speed / frequency (a zero convective speed gives gusts that vary in
    time only). Amplitudes are scaled so each component has unit RMS over time, and
    ``intensity`` is the RMS relative to the local mean speed that a field applies. The same
    seed gives the same gusts at every (t, position), in any order.
    """

    def __init__(self, intensity: float, modes: int, band_hz: tuple[float, float],
                 convective_speed: float, seed: int):
        low, high = band_hz
        if intensity < 0 or modes < 1 or not 0 < low <= high or convective_speed < 0:
            raise ConfigError(
                "gusts need intensity >= 0, modes >= 1, 0 < min Hz <= max Hz and convective "
                f"speed >= 0; got {intensity}, {modes}, {band_hz}, {convective_speed}"
            )
        rng = np.random.default_rng(seed)
        self.intensity = float(intensity)
        self._omega = 2 * math.pi * rng.uniform(low, high, size=(3, modes))
        heading = rng.normal(size=(3, modes, 3))
        heading /= np.linalg.norm(heading, axis=-1, keepdims=True)
        wavenumber = self._omega / convective_speed if convective_speed > 0 else 0.0 * self._omega
        self._wavevector = heading * wavenumber[..., None]
        self._phase = rng.uniform(0.0, 2 * math.pi, size=(3, modes))
        self._amplitude = math.sqrt(2.0 / modes)

    def unit(self, t: float, positions: np.ndarray) -> np.ndarray:
        """Unit-RMS fluctuation (N, 3) at time t."""
        pts = _points(positions)
        arg = self._omega * t - np.einsum("nd,cmd->ncm", pts, self._wavevector) + self._phase
        return self._amplitude * np.sin(arg).sum(axis=-1)


class FanWind(_Summable):
    """A fan's round jet: a potential core, then free-jet decay, spreading within a cone.

    Along the axis the mean speed stays at ``outlet_speed`` for the potential core
    (``core_length_diameters`` outlet diameters) and then decays as 1/distance, the self-similar
    round-jet law; together with the linear cone growth this keeps the jet's momentum flux
    constant. Across the axis the speed follows (1 - (r/R)^2)^2, where the cone radius
    R = outlet_radius + distance * tan(spread_half_angle) grows from the outlet; it is zero at
    and beyond the cone's edge and behind the outlet plane. Optional ``gusts`` add turbulence
    whose RMS is ``gusts.intensity`` times the local mean speed, so still air stays still.
    """

    def __init__(self, position: Sequence[float], direction: Sequence[float], outlet_speed: float,
                 outlet_radius: float, spread_half_angle_deg: float, *,
                 core_length_diameters: float, gusts: Gusts | None = None):
        pos = np.asarray(position, dtype=float)
        axis = np.asarray(direction, dtype=float)
        norm = float(np.linalg.norm(axis)) if axis.shape == (3,) else 0.0
        if pos.shape != (3,) or not np.all(np.isfinite(pos)) or not norm > 0:
            raise ConfigError(
                "a fan needs a 3D position and a non-zero 3D direction, "
                f"got {position!r}, {direction!r}"
            )
        if outlet_speed < 0 or outlet_radius <= 0 or core_length_diameters <= 0:
            raise ConfigError(
                "a fan needs outlet_speed >= 0, outlet_radius > 0 and core_length_diameters > 0, "
                f"got {outlet_speed}, {outlet_radius}, {core_length_diameters}"
            )
        if not 0 < spread_half_angle_deg < 90:
            raise ConfigError(
                f"a fan's spread half-angle must lie in (0, 90) degrees, got {spread_half_angle_deg}"
            )
        self.position = pos
        self.axis = axis / norm
        self.outlet_speed = float(outlet_speed)
        self.outlet_radius = float(outlet_radius)
        self.core_length = core_length_diameters * 2 * self.outlet_radius
        self._tan_spread = math.tan(math.radians(spread_half_angle_deg))
        self.gusts = gusts

    def centreline_speed(self, distance: np.ndarray) -> np.ndarray:
        """Mean speed on the axis at the given distances in front of the outlet."""
        x = np.asarray(distance, dtype=float)
        decay = self.core_length / np.maximum(x, self.core_length)
        return np.where(x > 0, self.outlet_speed * decay, 0.0)

    def _mean_speed(self, pts: np.ndarray) -> np.ndarray:
        rel = pts - self.position
        x = rel @ self.axis
        across = rel - x[:, None] * self.axis
        r = np.sqrt(np.add.reduce(across * across, axis=1))
        eta = r / (self.outlet_radius + np.maximum(x, 0.0) * self._tan_spread)
        profile = np.where(eta < 1.0, (1.0 - eta**2) ** 2, 0.0)
        return self.centreline_speed(x) * profile

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        """Time-averaged air velocity (N, 3), without gusts."""
        return self._mean_speed(_points(positions))[:, None] * self.axis

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        pts = _points(positions)
        speed = self._mean_speed(pts)
        vel = speed[:, None] * self.axis
        if self.gusts is not None:
            vel += (self.gusts.intensity * speed)[:, None] * self.gusts.unit(t, pts)
        return vel


def _wrap360(deg: np.ndarray) -> np.ndarray:
    """Angles in [0, 360); np.mod alone can round a tiny negative up to exactly 360."""
    wrapped = np.mod(deg, 360.0)
    return np.where(wrapped >= 360.0, 0.0, wrapped)


def speed_and_direction(wind: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal wind speed (km/h) and the bearing it comes from (degrees, 0 = North).

    Like a horizontal anemometer and vane, the vertical component is ignored. Calm air
    (horizontal speed below ``CALM_MS``) has no direction; it is reported as 0 by convention.
    """
    vel = _points(wind)
    east, north = vel[:, 0], vel[:, 1]
    speed = np.hypot(east, north)
    from_deg = _wrap360(np.degrees(np.arctan2(-east, -north)))
    return speed * KMH_PER_MPS, np.where(speed > CALM_MS, from_deg, 0.0)


def relative_direction_deg(from_dir_deg: np.ndarray, course_rad: np.ndarray) -> np.ndarray:
    """Where the wind comes from relative to the course, degrees clockwise in [0, 360).

    ``course_rad`` is the direction of travel measured like yaw (counter-clockwise from East).
    0 is a head wind, 90 comes from the right, 180 is a tail wind, 270 comes from the left.
    The result inherits the calm-air convention of :func:`speed_and_direction`, so mask calm
    samples by speed where the angle matters.
    """
    heading_deg = 90.0 - np.degrees(np.asarray(course_rad, dtype=float))
    rel = _wrap360(np.asarray(from_dir_deg, dtype=float) - heading_deg)
    return np.atleast_1d(rel)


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
    from skysim.world.city_flow import CityFlow, load_city_flow_settings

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

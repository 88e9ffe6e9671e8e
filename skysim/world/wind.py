"""Wind fields: the air velocity every drone sees, evaluated for all drones at once.

Conventions: x East, y North, z up, metres, seconds. A field maps a time and an (N, 3) array
of positions to an (N, 3) array of air velocities in m/s. Wind *direction* is reported the
way an anemometer does: the compass bearing the wind comes FROM (0 = North, 90 = East), so a
wind "from North" blows toward -y.

Fields are pure functions of time and position (turbulence included), so a flight can be
replayed or evaluated at any instant without state. The command line names a field by a
one-word spec (:func:`skysim.world.wind_spec.wind_from_spec`).
"""

from __future__ import annotations

import math
from typing import Protocol, Sequence, runtime_checkable

import numpy as np

from epds.core.errors import ConfigError
from epds.core.units import KMH_PER_MPS

CALM_MS = 1e-9
"""Horizontal speeds below this (m/s) count as calm: numerical noise, not a direction."""


def as_points(positions: np.ndarray) -> np.ndarray:
    """Positions as a float (N, 3) array; anything else is a caller bug."""
    pts = np.asarray(positions, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {pts.shape}")
    return pts


@runtime_checkable
class WindField(Protocol):
    """Anything that gives the air velocity (N, 3) in m/s at time t for (N, 3) positions."""

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray: ...


class Summable:
    """Lets concrete fields be combined with ``+`` into a :class:`CompositeWind`."""

    def __add__(self, other: WindField) -> CompositeWind:
        return CompositeWind([self, other])


class NoWind(Summable):
    """Still air."""

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        return np.zeros_like(as_points(positions))

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        return self.velocity(0.0, positions)


class ConstantWind(Summable):
    """The same air velocity everywhere and always."""

    def __init__(self, velocity_xyz: Sequence[float]):
        vel = np.asarray(velocity_xyz, dtype=float)
        if vel.shape != (3,) or not np.all(np.isfinite(vel)):
            raise ConfigError(
                f"constant wind needs three finite components in m/s, got {velocity_xyz!r}"
            )
        self.velocity_xyz = vel

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        vel = np.empty(as_points(positions).shape)
        vel[:] = self.velocity_xyz
        return vel

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        return self.velocity(0.0, positions)


class CompositeWind(Summable):
    """The sum of several fields, e.g. a fan plus a steady draught."""

    def __init__(self, fields: Sequence[WindField]):
        flat: list[WindField] = []
        for field in fields:
            flat.extend(field.fields if isinstance(field, CompositeWind) else [field])
        self.fields = tuple(flat)

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        pts = as_points(positions)
        total = np.zeros_like(pts)
        for field in self.fields:
            total += field.velocity(t, pts)
        return total

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        """Sum of the parts' gust-free fields (each part must have ``mean_velocity``)."""
        pts = as_points(positions)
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
        pts = as_points(positions)
        arg = self._omega * t - np.einsum("nd,cmd->ncm", pts, self._wavevector) + self._phase
        return self._amplitude * np.sin(arg).sum(axis=-1)


class FanWind(Summable):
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
        return self._mean_speed(as_points(positions))[:, None] * self.axis

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        pts = as_points(positions)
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
    vel = as_points(wind)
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

"""Downwash: the air a flying drone blows down onto the drones below it.

Each flying drone's four rotor wakes are taken together as one round jet (the jet model of
:class:`skysim.world.wind.FanWind`): it leaves with the far-wake speed of momentum theory,
2 v_i from the drone's present thrust and inflow, over the contracted wake of all four rotors
(half their disc area, radius sqrt(2) R), and spreads and decays as a free jet (the airframe's
``wake_spread_half_angle_deg`` and ``wake_core_length_diameters``). The wake trails away from
the drone along -(2 v_i b3 + airspeed): straight down in still air, swept downwind as the air
moves past the drone. Its air moves along -b3 relative to the surrounding air, so what it adds
at a point is the jet's speed there times -b3.

A drone never meets its own wake, and only drones downstream of a wake (below it) do. The
jet is evaluated at each rotor hub of the drones it may reach, so a drone half under a wake
feels it on the rotors that are. Near the upper drone, within a couple of rotor diameters,
the four rotor wakes have not yet merged into one jet, and wakes pass through roofs: both are
limits of the model.
"""

from __future__ import annotations

import math

import numpy as np

from skysim.vehicle.airframe import MAX_WAKE_SPREAD_DEG, Airframe
from skysim.vehicle.rotor import RotorAero
from skysim.world.wind import FanWind

_SCREEN_TAN = math.tan(math.radians(MAX_WAKE_SPREAD_DEG))
"""Drones outside a cone of this half-angle around a wake's axis (wider than any jet the
airframe allows) are not evaluated at all."""


class RotorWakes:
    """The wakes of a fleet's flying drones, evaluated at the rotors of the drones below."""

    def __init__(self, airframe: Airframe, rotor: RotorAero):
        self.rotor = rotor
        self.outlet_radius_m = math.sqrt(2.0) * airframe.prop_radius_m
        self.spread_half_angle_deg = airframe.wake_spread_half_angle_deg
        self.core_length_diameters = airframe.wake_core_length_diameters
        xy = airframe.motor_positions
        self._hubs_body = np.column_stack([xy, np.zeros(len(xy))])
        self._screen_margin_m = self.outlet_radius_m + airframe.arm_m

    def _axis(self, rot: np.ndarray, airspeed: np.ndarray, wake_speed: np.ndarray) -> np.ndarray:
        """Unit direction (k, 3) along which each wake trails from its drone."""
        trail = -(wake_speed[:, None] * rot[:, :, 2] + airspeed)
        return trail / np.sqrt(np.add.reduce(trail * trail, axis=1, keepdims=True))

    def rotor_airspeed(self, pos: np.ndarray, rot: np.ndarray, airspeed: np.ndarray,
                       thrust_n: np.ndarray) -> np.ndarray | None:
        """Airspeed (k, 4, 3) at each rotor of the flying drones once the others' wakes are
        added, world frame; None when no drone lies in another's wake.

        ``pos`` (k, 3), ``rot`` (k, 3, 3), ``airspeed`` (k, 3: velocity minus wind) and the
        per-motor thrusts ``thrust_n`` (k, 4) are those of the flying drones at this instant.
        """
        if len(pos) < 2:
            return None
        hover_wake = 2.0 * self.rotor.hover_induced_velocity(thrust_n).mean(axis=1)
        lifting = hover_wake > 0.0
        if not lifting.any():
            return None
        axis = np.zeros_like(pos)
        axis[lifting] = self._axis(rot[lifting], airspeed[lifting], hover_wake[lifting])
        rel = pos[None, :, :] - pos[:, None, :]
        along = np.einsum("std,sd->st", rel, axis)
        across2 = np.einsum("std,std->st", rel, rel) - along * along
        reach = self._screen_margin_m + _SCREEN_TAN * along
        reached = lifting[:, None] & (along > 0.0) & (across2 < reach * reach)
        sources = np.flatnonzero(reached.any(axis=1))
        if sources.size == 0:
            return None
        air_body = np.einsum("nji,nj->ni", rot[sources], airspeed[sources])[:, None, :]
        wake_speed = 2.0 * self.rotor.induced_velocity(thrust_n[sources], air_body).mean(axis=1)
        wake_axis = self._axis(rot[sources], airspeed[sources], wake_speed)
        hubs = pos[:, None, :] + np.einsum("kij,rj->kri", rot, self._hubs_body)
        added = np.zeros_like(hubs)
        for source, speed, direction in zip(sources, wake_speed, wake_axis):
            targets = np.flatnonzero(reached[source])
            jet = FanWind(pos[source], direction, float(speed), self.outlet_radius_m,
                          self.spread_half_angle_deg, core_length_diameters=self.core_length_diameters)
            points = hubs[targets].reshape(-1, 3)
            jet_speed = jet.mean_velocity(points) @ direction
            added[targets] -= jet_speed.reshape(-1, len(self._hubs_body), 1) * rot[source, :, 2]
        return airspeed[:, None, :] - added

"""Rotor aerodynamics beyond the static thrust stand, for every rotor of every drone at once.

- Inflow. Momentum theory with Glauert's combined inflow, v_i = v_h^2 / sqrt(V_x^2 + (V_c + v_i)^2),
  v_h = sqrt(T / (2 rho A)), gives the induced velocity of a rotor in edgewise flow V_x (in the
  disc plane) and axial flow V_c (air moving down through the disc, as in a climb or a
  downdraft, positive). The shaft power is kappa T v_i + T V_c + P_0 (Leishman 2006, ch. 2 and
  5): the induced loss, the work done on the air that moves through the disc (an exact term,
  no kappa) and the profile power, which grows as 1 + K mu^2 with the advance ratio
  mu = V_x / (Omega R). With s = kappa FM the induced share of the hover shaft power
  P_h = kappa T v_h / s, the three over P_h are s v_i / v_h, FM V_c / v_h and
  (1 - s)(1 + K mu^2); their sum is the ratio of a rotor's power to what the thrust stand
  measured for the same thrust (:meth:`RotorAero.power_ratio`); the motor's efficiency is taken
  as the stand's.
- Surface effect. Over a roof or the ground a rotor lifts more for the same power:
  T_IGE / T_OGE = 1 / (1 - (R / 4z)^2) (Cheeseman and Bennett, 1955), held at its value at
  ``ground_effect_min_height_radii`` below that height, where the image-rotor model overstates
  the gain and diverges at z = R/4 (:meth:`RotorAero.surface_thrust_ratio`). The surface under
  a drone is the roof whose footprint holds it, else the ground (:class:`SurfaceBelow`).

Coefficients and their sources are in the airframe URDF.
"""

from __future__ import annotations

import math

import numpy as np

from epds.core.layout import CityLayout
from skysim.vehicle.aero import RPM_TO_RAD_S
from skysim.vehicle.airframe import Airframe

_NEWTON_STEPS = 30
"""Newton iterations allowed for Glauert's equation; from its upper bound it converges
monotonically and quadratically, in a handful for any flow."""
_NEWTON_TOLERANCE = 1e-12


def glauert_inflow(edgewise: np.ndarray, axial: np.ndarray) -> np.ndarray:
    """Induced velocity over its hover value, v_i / v_h, for flows ``edgewise`` = V_x / v_h and
    ``axial`` = V_c / v_h (arrays that broadcast).

    Solves x = 1 / sqrt(a^2 + (c + x)^2) by Newton's method on x^2 (a^2 + (c + x)^2) = 1, whose
    left side is convex and increasing for x > 0, from the bound min(1, 1 / hypot(a, c)).

    Momentum theory holds while air flows down through the disc (c >= 0). Between c = 0 and
    c = -2 (descent or an updraft: the vortex-ring state) it has no valid solution, and measured
    induced power stays close to its hover value over most of that range (Leishman 2006,
    sec. 2.14), so air moving up through the disc is counted as none: c is held at 0. The
    windmill-brake state beyond c = -2, an updraft of about 8 m/s, lies outside what is flown.
    """
    return _glauert(np.asarray(edgewise, dtype=float), np.maximum(np.asarray(axial, dtype=float), 0.0))


def _glauert(a: np.ndarray, c: np.ndarray, updates: bool = False) -> np.ndarray:
    """:func:`glauert_inflow` for float arrays, ``c`` already held at 0 and above. The bound
    min(1, 1 / h) is taken as 1 / max(h, 1), the same number without a division by zero; the
    steps stop once every one is within tolerance (counted: cheaper than ``all`` on the few
    rotors of a fleet, and a NaN never counts as converged). With ``updates``, see
    :func:`_glauert_per_update`."""
    a2 = a * a
    x = 1.0 / np.maximum(np.hypot(a, c), 1.0)
    if updates:
        return _glauert_per_update(a2, c, x)
    for _ in range(_NEWTON_STEPS):
        s = c + x
        q = a2 + s * s
        step = (x * x * q - 1.0) / (2.0 * x * (q + x * s))
        x = x - step
        if np.count_nonzero(np.abs(step) <= _NEWTON_TOLERANCE * x) == x.size:
            break
    return x


def _glauert_per_update(a2: np.ndarray, c: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Newton's steps for arrays whose first axis holds separate controller updates: each
    update's result is taken at the step it would have stopped at alone (once all of its own
    rotors have converged), so one call for several updates gives the numbers of one call per
    update. Updates are checked one by one only once enough rotors have converged for one to
    be done."""
    updates = x.shape[0]
    per_update = x.size // updates
    result = np.empty_like(x)
    pending = np.ones(updates, dtype=bool)
    for _ in range(_NEWTON_STEPS):
        s = c + x
        q = a2 + s * s
        step = (x * x * q - 1.0) / (2.0 * x * (q + x * s))
        x = x - step
        converged = np.abs(step) <= _NEWTON_TOLERANCE * x
        if np.count_nonzero(converged) < per_update:
            continue
        done = pending & converged.reshape(updates, -1).all(axis=1)
        result[done] = x[done]
        pending &= ~done
        if not pending.any():
            return result
    result[pending] = x[pending]
    return result


class RotorAero:
    """Inflow and surface effect of one airframe's rotors in air of a given density."""

    def __init__(self, airframe: Airframe, air_density: float):
        self.radius_m = airframe.prop_radius_m
        self.disc_area_m2 = math.pi * self.radius_m**2
        self._two_rho_area = 2.0 * air_density * self.disc_area_m2
        self.induced_share = airframe.induced_power_share
        self.figure_of_merit = airframe.figure_of_merit
        self.profile_k = airframe.profile_power_k
        self.min_surface_height_m = airframe.ground_effect_min_height_radii * self.radius_m
        self.rotor_plane_height_m = airframe.rotor_plane_height_m
        self._tip_speed_per_rpm = RPM_TO_RAD_S * self.radius_m
        self._profile_share = 1.0 - self.induced_share

    def hover_induced_velocity(self, thrust_n: np.ndarray) -> np.ndarray:
        """v_h = sqrt(T / (2 rho A)) of rotors making ``thrust_n`` (N) in still air."""
        return np.sqrt(np.maximum(np.asarray(thrust_n, dtype=float), 0.0) / self._two_rho_area)

    def _inflow(self, thrust_n: np.ndarray, air_body: np.ndarray):
        """v_h, the flows normalised by it, and where the rotor lifts at all."""
        v_h = self.hover_induced_velocity(thrust_n)
        lifting = v_h > 0.0
        scale = 1.0 / np.where(lifting, v_h, 1.0)
        edgewise = np.hypot(air_body[..., 0], air_body[..., 1])
        axial = air_body[..., 2]
        return v_h, lifting, edgewise, edgewise * scale, axial * scale

    def induced_velocity(self, thrust_n: np.ndarray, air_body: np.ndarray) -> np.ndarray:
        """Induced velocity v_i (m/s) of rotors with thrusts (..., 4) meeting air ``air_body``
        (the rotor's velocity relative to the air in body axes, (..., 4, 3) or (..., 1, 3))."""
        v_h, _, _, a, c = self._inflow(thrust_n, air_body)
        return v_h * glauert_inflow(a, c)

    def power_ratio(self, thrust_n: np.ndarray, rpm: np.ndarray, air_body: np.ndarray,
                    updates: bool = False) -> np.ndarray:
        """Power of each rotor (..., 4) over the static thrust stand's power at the same thrust:
        s v_i / v_h + FM V_c / v_h + (1 - s) (1 + K mu^2), s = kappa FM the induced share of
        hover shaft power (V_c is held at 0 where air moves up through the disc).

        ``air_body`` is the rotor's velocity relative to the air in body axes ((..., 4, 3) or
        (..., 1, 3)): its z component is V_c, its xy part V_x. A rotor that does not lift has
        ratio 1 (it draws no induced power to scale). With ``updates``, the first axis holds
        separate controller updates, each worked out as a call of its own would."""
        _, lifting, edgewise, a, c = self._inflow(thrust_n, air_body)
        through = np.maximum(c, 0.0)
        induced = _glauert(a, through, updates)
        tip_speed = np.asarray(rpm, dtype=float) * self._tip_speed_per_rpm
        spinning = lifting & (tip_speed > 0.0)
        mu = edgewise / np.where(spinning, tip_speed, 1.0)
        ratio = (self.induced_share * induced + self.figure_of_merit * through
                 + self._profile_share * (1.0 + self.profile_k * mu * mu))
        return np.where(spinning, ratio, 1.0)

    def surface_thrust_ratio(self, height_m: np.ndarray) -> np.ndarray:
        """T_IGE / T_OGE of rotors whose discs are ``height_m`` above the surface below them."""
        z = np.maximum(np.asarray(height_m, dtype=float), self.min_surface_height_m)
        image = self.radius_m / (4.0 * z)
        return 1.0 / (1.0 - image * image)


class SurfaceBelow:
    """Height of what lies under each drone: the roof whose footprint holds its xy, else the
    ground (z = 0), for all drones and buildings at once."""

    def __init__(self, layout: CityLayout):
        towers = list(layout.buildings.values())
        self._xmin = np.array([b.xmin for b in towers])
        self._xmax = np.array([b.xmax for b in towers])
        self._ymin = np.array([b.ymin for b in towers])
        self._ymax = np.array([b.ymax for b in towers])
        self._height = np.array([b.height for b in towers])

    def height(self, xy: np.ndarray) -> np.ndarray:
        """Surface height (k,) under the points ``xy`` (k, 2 or more columns; x, y first)."""
        x = xy[:, 0:1]
        y = xy[:, 1:2]
        over = (x >= self._xmin) & (x <= self._xmax) & (y >= self._ymin) & (y <= self._ymax)
        return np.maximum.reduce(np.where(over, self._height, 0.0), axis=1, initial=0.0)

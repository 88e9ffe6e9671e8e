"""Aerodynamic body drag from the airspeed (drone velocity minus wind velocity).

Two terms, both acting against the airspeed:
- rotor-induced drag, linear in airspeed and in the summed rotor speed, anisotropic in the
  body frame (blade flapping; coefficients from the airframe URDF);
- parasitic drag of the frame, quadratic in airspeed.
A head wind therefore costs thrust and a tail wind saves some; what the airspeed does to the
motors' power for that thrust (translational lift, which at a few m/s outweighs the extra
drag) is :mod:`skysim.vehicle.rotor`'s. The body-z part of the rotor drag is the thrust a
rotor loses to axial inflow at a given speed (the identification measured it as a force
against vertical motion), so the power model is given the rotor's thrust net of it
(:meth:`BodyDrag.rotor_axial_loss`).
"""

from __future__ import annotations

import numpy as np

from skysim.vehicle.airframe import Airframe

RPM_TO_RAD_S = 2.0 * np.pi / 60.0


class BodyDrag:
    def __init__(self, airframe: Airframe, air_density: float):
        self.rotor_coeff = np.array([airframe.rotor_drag_xy, airframe.rotor_drag_xy,
                                     airframe.rotor_drag_z])
        self.parasitic = 0.5 * air_density * airframe.parasitic_cd * airframe.parasitic_area_m2

    def force_body(self, air_body: np.ndarray, rpm: np.ndarray) -> np.ndarray:
        """Body-frame drag (N, 3) for the airspeed in body axes (N, 3) and rotor speeds (N, 4)."""
        omega_sum = np.add.reduce(rpm, axis=1) * RPM_TO_RAD_S
        speed = np.sqrt(np.add.reduce(air_body * air_body, axis=1))
        coeff = self.rotor_coeff * omega_sum[:, None] + (self.parasitic * speed)[:, None]
        return -coeff * air_body

    def rotor_axial_loss(self, axial_airspeed: np.ndarray, rpm: np.ndarray) -> np.ndarray:
        """Each rotor's share (N, 4) of the body-z rotor drag above, k_z Omega_i V_z: the thrust a
        rotor loses at a given speed when air flows through its disc (positive in a climb or a
        downdraft). ``axial_airspeed`` is V_z per drone (N, 1) or per rotor (N, 4)."""
        return self.rotor_coeff[2] * (rpm * RPM_TO_RAD_S) * axial_airspeed

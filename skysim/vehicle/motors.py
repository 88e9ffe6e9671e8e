"""Brushed motors with propellers: PWM command -> rpm (first-order lag) -> thrust and drag torque.

State is one (N, 4) array of rotor speeds for all drones. The lag is integrated exactly over
each physics substep, so the controller may run slower than the physics.

No two drones' motors and propellers are alike: :class:`MotorSpread` (``assets/drones/spread.toml``)
draws, once per fleet, a thrust-coefficient factor per drone (its kf relative to the airframe's)
and an electrical power factor (its motors' power for a thrust relative to the thrust stand's).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epds.core.config import check_sections, read_section, read_toml, setting
from epds.core.paths import shipped
from skysim.vehicle.airframe import Airframe


class MotorBank:
    """Rotor speeds of N drones' four motors."""

    def __init__(self, airframe: Airframe, n_drones: int, kf_factor: np.ndarray | None = None):
        """``kf_factor`` (n_drones,) scales each drone's thrust and rotor torque for a rotor
        speed (default 1: every drone as the airframe's coefficients)."""
        self.airframe = airframe
        self.rpm = np.zeros((n_drones, 4))
        factor = np.ones(n_drones) if kf_factor is None else np.asarray(kf_factor, dtype=float)
        if factor.shape != (n_drones,) or not np.all(factor > 0):
            raise ValueError(f"kf_factor must be {n_drones} positive numbers, got shape {factor.shape}")
        self.kf_factor = factor
        self._decay_cache: dict[tuple[float, int], np.ndarray] = {}
        xy = airframe.motor_positions
        self._torque_map = np.column_stack([
            airframe.kf * xy[:, 1], -airframe.kf * xy[:, 0], airframe.km * airframe.spin_directions,
        ])

    def target_rpm(self, pwm: np.ndarray) -> np.ndarray:
        """Steady-state rpm for a PWM command, saturated at the PWM limits.

        A PWM of zero means the motor is switched off (landed), not commanded to idle.
        """
        af = self.airframe
        clipped = np.maximum(np.minimum(pwm, af.pwm_max), af.pwm_min)
        return np.where(pwm <= 0, 0.0, af.pwm_to_rpm_slope * clipped + af.pwm_to_rpm_offset)

    def pwm_for_rpm(self, rpm: np.ndarray) -> np.ndarray:
        af = self.airframe
        pwm = (rpm - af.pwm_to_rpm_offset) / af.pwm_to_rpm_slope
        return np.clip(pwm, af.pwm_min, af.pwm_max)

    def substep_rpm(self, index: np.ndarray, pwm: np.ndarray, dt: float,
                    substeps: int) -> np.ndarray:
        """Rotor speeds of drones ``index`` after each of ``substeps`` physics steps under a
        held PWM command (k, 4); returns (substeps, k, 4) and keeps the last as the state."""
        target = self.target_rpm(pwm)
        decay = self._decay_cache.get((dt, substeps))
        if decay is None:
            decay = self._decay(dt, substeps)
        rpm = target + (self.rpm[index] - target) * decay
        self.rpm[index] = rpm[-1]
        return rpm

    def _decay(self, dt: float, substeps: int) -> np.ndarray:
        key = (dt, substeps)
        if key not in self._decay_cache:
            steps = np.arange(1, substeps + 1)
            self._decay_cache[key] = np.exp(-dt * steps / self.airframe.motor_tau_s)[:, None, None]
        return self._decay_cache[key]

    def stop(self, index) -> None:
        self.rpm[index] = 0.0

    def thrust(self, index: np.ndarray, rpm: np.ndarray) -> np.ndarray:
        """Per-motor thrust (N) along body z, out of ground effect, of drones ``index`` at rotor
        speeds ``rpm`` (..., k, 4)."""
        return (self.airframe.kf * self.kf_factor[index])[:, None] * (rpm * rpm)

    def body_torque(self, index: np.ndarray, rpm: np.ndarray, lift_ratio: np.ndarray) -> np.ndarray:
        """Body-frame torque (..., k, 3) of drones ``index`` from the thrust differences, scaled
        by each drone's ``lift_ratio`` (k,) over a surface, and the rotor drag torques."""
        return self._torque(rpm * rpm, self.kf_factor[index][:, None], lift_ratio)

    def thrust_and_torque(self, index: np.ndarray, rpm: np.ndarray,
                          lift_ratio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`thrust` and :meth:`body_torque` at once, from one square of the rotor speeds."""
        squared = rpm * rpm
        factor = self.kf_factor[index]
        return (self.airframe.kf * factor)[:, None] * squared, self._torque(squared, factor[:, None], lift_ratio)

    def _torque(self, rpm_squared: np.ndarray, kf_factor: np.ndarray, lift_ratio: np.ndarray) -> np.ndarray:
        torque = (rpm_squared * kf_factor) @ self._torque_map
        torque[..., :2] *= lift_ratio[:, None]
        return torque


@dataclass(frozen=True)
class MotorSpread:
    """How much drones of one type differ: relative standard deviations of the kf factor and
    the electrical power factor, each drawn as 1 + sd z with z standard normal, clipped at
    +-``clip_sd``."""

    kf_relative_sd: float
    power_relative_sd: float
    clip_sd: float

    @classmethod
    def none(cls) -> MotorSpread:
        """No spread: every drone exactly as the airframe's kf and the thrust stand's power."""
        return cls(kf_relative_sd=0.0, power_relative_sd=0.0, clip_sd=0.0)

    def draw(self, n_drones: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(kf factor, power factor) of ``n_drones`` drones, each (n_drones,)."""
        z = np.clip(rng.standard_normal((2, n_drones)), -self.clip_sd, self.clip_sd)
        return 1.0 + self.kf_relative_sd * z[0], 1.0 + self.power_relative_sd * z[1]


@dataclass(frozen=True)
class _Spread:
    """``[kf]`` or ``[power]``: one factor's relative spread between drones, and its source."""

    relative_sd: float = setting(float, minimum=0.0, maximum=0.2)
    source: str = setting(str)


@dataclass(frozen=True)
class _Draw:
    """``[draw]``: where each draw is clipped. With sd at most 0.2 and clips at most 4 sd, every
    factor stays above 0.2."""

    clip_sd: float = setting(float, minimum=0.0, maximum=4.0)
    source: str = setting(str)


def load_motor_spread(path: str | Path | None = None) -> MotorSpread:
    """Read and validate the per-drone motor spread (default ``assets/drones/spread.toml``)."""
    path = Path(path) if path is not None else shipped("assets", "drones", "spread.toml")
    where = str(path)
    raw = read_toml(path)
    check_sections(raw, ("kf", "power", "draw"), where)
    kf = read_section(_Spread, raw["kf"], f"{where} [kf]")
    power = read_section(_Spread, raw["power"], f"{where} [power]")
    draw = read_section(_Draw, raw["draw"], f"{where} [draw]")
    return MotorSpread(kf.relative_sd, power.relative_sd, draw.clip_sd)

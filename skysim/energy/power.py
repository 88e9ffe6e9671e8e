"""Electrical current a Crazyflie draws for a given motor thrust and battery voltage.

The firmware compensates motor PWM for battery voltage, so a thrust command maps to a thrust,
and a thrust costs a fixed electrical power. The current is therefore I = I_electronics + P(T)/V:
it rises as the battery sags. P(T) is fitted to Bitcraze's thrust-stand table; the table and the
fit live in ``data/power/cf21_power.json``. Away from the stand's still air a rotor needs more
or less power for the same thrust: the caller gives that ratio per motor
(:meth:`skysim.vehicle.rotor.RotorAero.power_ratio`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from epds.core.drone import Build
from epds.core.errors import ConfigError
from epds.core.power_file import read_power_file
from epds.core.units import GRAMS_PER_KG


@dataclass(frozen=True)
class ThrustTable:
    """Bitcraze's thrust-stand rows: whole-drone thrust, current and supply voltage per PWM step."""

    pwm_fraction: np.ndarray
    thrust_g: np.ndarray
    current_a: np.ndarray
    voltage_v: np.ndarray

    @classmethod
    def from_rows(cls, rows: list[dict[str, float]]) -> ThrustTable:
        return cls(
            pwm_fraction=np.array([r["pwm_percent"] / 100.0 for r in rows]),
            thrust_g=np.array([r["thrust_g"] for r in rows]),
            current_a=np.array([r["current_a"] for r in rows]),
            voltage_v=np.array([r["voltage_v"] for r in rows]),
        )


def fit_power_table(table: ThrustTable) -> dict[str, float]:
    """Fit the electrical model to the thrust-stand table.

    The motors-off row gives the electronics' current (an LDO regulator: constant current).
    The motors' power on the other rows, (I - I_electronics) * V, is fitted as a straight line in
    thrust: a slope in watts per gram and an intercept for four motors spinning at no load.
    """
    off = table.thrust_g == 0.0
    if np.count_nonzero(off) != 1:
        raise ConfigError("power table: needs exactly one motors-off row (thrust_g 0) for the electronics' current")
    electronics_a = float(table.current_a[off][0])
    on = ~off
    motor_power = (table.current_a[on] - electronics_a) * table.voltage_v[on]
    slope, intercept = np.polyfit(table.thrust_g[on], motor_power, 1)
    predicted_power = slope * table.thrust_g[on] + intercept
    predicted_current = electronics_a + predicted_power / table.voltage_v[on]

    def r_squared(measured: np.ndarray, predicted: np.ndarray) -> float:
        return float(1.0 - np.sum((measured - predicted) ** 2) / np.sum((measured - measured.mean()) ** 2))

    return {
        "electronics_current_a": electronics_a,
        "motor_power_w_per_g": float(slope),
        "motors_spinning_power_w": float(intercept),
        "fit_r2_power": r_squared(motor_power, predicted_power),
        "fit_r2_current": r_squared(table.current_a[on], predicted_current),
        "fit_rmse_current_a": float(np.sqrt(np.mean((predicted_current - table.current_a[on]) ** 2))),
    }


@dataclass(frozen=True)
class PowerModel:
    """Current drawn by a fleet of quadrotors from per-motor thrusts and terminal voltages."""

    electronics_current_a: float
    motor_power_w_per_g: float
    motors_spinning_power_w: float
    motor_count: int
    min_supply_voltage_v: float
    gravity_m_s2: float
    command_full_scale_g: float
    command_max: float
    paper_current_slope_a_per_v: float
    paper_current_intercept_a: float
    table: ThrustTable

    def motor_power_w(self, thrust_n: np.ndarray, power_ratio: np.ndarray | float = 1.0) -> np.ndarray:
        """Electrical power of the motors, (N, motors) thrusts in newtons -> (N,) watts.

        ``power_ratio`` (broadcast to the thrusts) scales each motor's thrust-stand power for
        the flow its rotor meets (1: the stand's still air)."""
        thrust = np.maximum(np.asarray(thrust_n, dtype=float), 0.0)
        if thrust.ndim != 2:
            raise ValueError("thrust_n must have shape (N, motors)")
        grams = thrust / self.gravity_m_s2 * GRAMS_PER_KG
        spinning_per_motor = self.motors_spinning_power_w / self.motor_count
        static = self.motor_power_w_per_g * grams + spinning_per_motor * (grams > 0.0)
        return (static * power_ratio).sum(axis=1)

    def current_for_power(self, motor_power_w: np.ndarray, v_terminal: np.ndarray | float) -> np.ndarray:
        """Total battery current (A): electronics plus motor power (N,) over the terminal voltage.

        Below the firmware's 2 V sanity floor the compensation stops, so the voltage used for
        the division is held there instead of letting the current diverge.
        """
        power = np.asarray(motor_power_w, dtype=float)
        volts = np.maximum(np.asarray(v_terminal, dtype=float), self.min_supply_voltage_v)
        return self.electronics_current_a + power / volts

    def current(self, thrust_n: np.ndarray, v_terminal: np.ndarray | float) -> np.ndarray:
        """Total battery current (A) for per-motor thrusts (N, motors) in the stand's still air."""
        return self.current_for_power(self.motor_power_w(thrust_n), v_terminal)

    def thrust_g_from_command(self, command: np.ndarray | float) -> np.ndarray:
        """Whole-drone thrust (g) the firmware produces for a 16-bit thrust command (battery-compensated)."""
        return np.asarray(command, dtype=float) / self.command_max * self.command_full_scale_g

    def thrust_from_pwm_table(self, pwm_fraction: np.ndarray | float) -> np.ndarray:
        """Whole-drone thrust (g) the thrust stand measured at a PWM duty (0..1), interpolated."""
        return np.interp(np.asarray(pwm_fraction, dtype=float), self.table.pwm_fraction, self.table.thrust_g)

    def paper_current(self, v_terminal: np.ndarray | float) -> np.ndarray:
        """The paper's voltage-to-current regression, offered for comparison only.

        Fitted on the thrust stand's supply-cable voltage, it is not physical for a battery: the
        battery-model current (``current``) is the default.
        """
        return self.paper_current_slope_a_per_v * np.asarray(v_terminal, dtype=float) + self.paper_current_intercept_a


def load_power_model(path: Path | str | None = None) -> PowerModel:
    """The power model of a power file (default: the shipped Crazyflie 2.1 fit), validated by
    :func:`epds.core.power_file.read_power_file`."""
    values = read_power_file(path)
    paper = values["paper_voltage_to_current"]
    rows = values["bitcraze_table"]
    return PowerModel(
        electronics_current_a=values["electronics_current_a"],
        motor_power_w_per_g=values["motor_power_w_per_g"],
        motors_spinning_power_w=values["motors_spinning_power_w"],
        motor_count=values["motor_count"],
        min_supply_voltage_v=values["min_supply_voltage_v"],
        gravity_m_s2=values["gravity_m_s2"],
        command_full_scale_g=values["command_full_scale_g"],
        command_max=values["command_max"],
        paper_current_slope_a_per_v=paper["slope_a_per_v"],
        paper_current_intercept_a=paper["intercept_a"],
        table=ThrustTable.from_rows(rows),
    )


def build_power(build: Build, power: PowerModel | None = None) -> PowerModel:
    """The power model with the build's decks' current added to the electronics' (a deck draws
    it in flight and on a pad; :mod:`epds.core.drone`)."""
    base = power or load_power_model()
    return replace(base, electronics_current_a=base.electronics_current_a + build.deck_current_a)

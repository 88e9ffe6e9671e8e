"""A fleet's energy: each drone's cell, the current its motors draw, the pads' chargers and
the vbat sensor, advanced together once per telemetry period.

The fleet reports, once per controller update, the motors' mean thrust and rotor speeds over
its physics steps and the air through the rotors (:meth:`EnergySystem.run_motors`); the rotor
model gives the ratio of their power to the thrust stand's for that flow, and electrical power
is affine in thrust, so the power of the mean thrust is the mean power. Nothing reads that
power before the next telemetry instant, so the updates of a period are worked out together
then (:meth:`EnergySystem.settle_motors`), with the numbers each would have had on its own.
At each telemetry instant the energy system catches up (:meth:`EnergySystem.advance`) with
the mean power of the period: current = electronics + P / V. The cells' time constants
(seconds) make one update per 100 ms exact enough.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from epds.core.cell import CellParams, CellState
from epds.core.units import COULOMB_PER_MAH, MAH_PER_AMP_SECOND
from skysim.energy.bank import CellBank
from skysim.energy.charger import Charger
from skysim.energy.power import PowerModel
from skysim.energy.sensor import VoltageSensor

if TYPE_CHECKING:
    from skysim.vehicle.rotor import RotorAero

_NO_DRONES = np.empty(0, dtype=np.intp)
"""What :meth:`EnergySystem.advance` returns when no charge ends (nobody charging)."""


class EnergySystem:
    """Cells, power model, chargers and sensor of ``n`` drones."""

    def __init__(self, n: int, *, cell_params: CellParams, power: PowerModel, charger: Charger, rotor: RotorAero,
                 cell_rng: np.random.Generator, sensor_rng: np.random.Generator, initial_voltage: float,
                 period_s: float, motor_power_factor: np.ndarray | None = None):
        """``period_s`` is the telemetry period, the step :meth:`advance` is called at; ``rotor``
        gives each rotor's power over the thrust stand's for the flow it meets;
        ``motor_power_factor`` (n,) scales each drone's motor power (default 1: the thrust
        stand's motors)."""
        self.rotor = rotor
        self._updates: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]] = []
        self.bank = CellBank(cell_params, n, cell_rng)
        self.bank.set_rest_voltage(np.arange(n), initial_voltage)
        self.sensor = VoltageSensor(cell_params, sensor_rng)
        self.power = power
        self.charger = charger
        self.period_s = period_s
        self.charging = np.zeros(n, dtype=bool)
        self.current = np.zeros(n)
        self.v_terminal = self.bank.terminal_voltage(self.current)
        self.drawn_mah = np.zeros(n)
        self._takeoff_mah = np.zeros(n)
        self._takeoff_soc = np.ones(n)
        factor = np.ones(n) if motor_power_factor is None else np.asarray(motor_power_factor, dtype=float)
        if factor.shape != (n,) or not np.all(factor > 0):
            raise ValueError(f"motor_power_factor must be {n} positive numbers, got shape {factor.shape}")
        self.motor_power_factor = factor
        self._power_steps = np.zeros(n)
        self.motor_power_w = np.zeros(n)
        """Each drone's motor power (W) at its latest controller update."""

    @property
    def soc(self) -> np.ndarray:
        return self.bank.soc

    def run_motors(self, drones: np.ndarray, thrust_n: np.ndarray, rpm: np.ndarray, air_body: np.ndarray,
                   steps: int) -> None:
        """The listed drones' motors made per-motor thrusts ``thrust_n`` (k, 4) at rotor speeds
        ``rpm`` (k, 4), on average over ``steps`` physics steps, meeting air ``air_body`` (the
        rotors' velocity relative to the air in body axes, (k, 4, 3) or (k, 1, 3)). The arrays
        are kept until :meth:`settle_motors`, and must not be changed."""
        self._updates.append((drones, thrust_n, rpm, air_body, steps))

    def settle_motors(self) -> None:
        """Work out the motor power of the controller updates reported since the last call:
        successive updates of the same drones at once (:meth:`RotorAero.power_ratio` with
        ``updates``), then summed into the period in the order they came."""
        updates, self._updates = self._updates, []
        first = 0
        while first < len(updates):
            drones, _, _, air, steps = updates[first]
            last = first + 1
            while last < len(updates) and _same_drones(updates[last], drones, air.shape, steps):
                last += 1
            self._add_power(updates[first:last])
            first = last

    def _add_power(self, updates: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]]) -> None:
        """Motor power of successive updates of the same drones, added to the period's sum."""
        drones, thrust, rpm, air, steps = updates[0]
        if len(updates) == 1:
            ratio = self.rotor.power_ratio(thrust, rpm, air)
        else:
            thrust = np.array([u[1] for u in updates])
            ratio = self.rotor.power_ratio(thrust, np.array([u[2] for u in updates]), np.array([u[3] for u in updates]),
                                           updates=True)
        motors = thrust.shape[-1]
        power = self.power.motor_power_w(thrust.reshape(-1, motors), ratio.reshape(-1, motors))
        power = power.reshape(-1, len(drones)) * self.motor_power_factor[drones]
        total = self._power_steps[drones]
        for update_power in power:
            total = total + update_power * steps
        self._power_steps[drones] = total
        self.motor_power_w[drones] = power[-1]

    def advance(self, seconds: float, steps: int, unpowered: np.ndarray) -> np.ndarray:
        """Advance every cell by ``seconds`` (``steps`` physics steps) under its mean motor power
        or its charger; ``unpowered`` drones (wrecked, switched off, fed by their pad) draw nothing
        from their cells. Returns the drones whose
        charge ended (rested at 4.15 V) at this instant."""
        self.settle_motors()
        current = self.power.current_for_power(self._power_steps / steps, self.v_terminal)
        real_s: float | np.ndarray = seconds
        charging = self.charging.any()
        if charging:
            charge = self.charger.charge_current(self.bank.cells, self.bank.state, self.charging)
            current = np.where(self.charging, charge, current)
            real_s = self.charger.real_seconds(seconds, self.charging)
        current[unpowered] = 0.0
        self.bank.step(current, real_s)
        self.drawn_mah += current * (real_s * MAH_PER_AMP_SECOND)
        self.current = current
        self.v_terminal = self.bank.terminal_voltage(current)
        self._power_steps[:] = 0.0
        if not charging:
            return _NO_DRONES
        full = np.flatnonzero(self.charging & self.charger.is_full(self.bank.ocv()))
        self.charging[full] = False
        return full

    def take_off(self, drone: int) -> None:
        """The drone leaves its pad: its charge stops, and its segment's energy counts from now."""
        self.charging[drone] = False
        self._takeoff_mah[drone] = self.drawn_mah[drone]
        self._takeoff_soc[drone] = self.bank.state.soc[drone]

    def total_drawn_mah(self, drone: int) -> float:
        """Charge the drone has drawn since the fleet began (charging counts negative)."""
        return float(self.drawn_mah[drone])

    def since_takeoff_mah(self, drone: int) -> float:
        """Charge drawn since the drone's last take-off (mAh)."""
        return float(self.drawn_mah[drone] - self._takeoff_mah[drone])

    def read_vbat(self, drones: np.ndarray) -> np.ndarray:
        """What the firmware reports for the listed drones (one draw of sensor noise per drone)."""
        return self.sensor.read(self.v_terminal)[drones]

    def charge_time_s(self, drone: int, below_takeoff_mah: float | None = None) -> float:
        """Simulated seconds the drone's charger takes to fill its cell: from its present state,
        or from rest ``below_takeoff_mah`` under the charge it last took off with. The same
        charge :meth:`advance` runs, one telemetry period at a time."""
        cells = self.bank.cells.select(np.array([drone]))
        state = self.bank.state
        if below_takeoff_mah is None:
            start = CellState(state.soc[[drone]], state.v_rc[[drone]])
        else:
            soc = self._takeoff_soc[drone] - below_takeoff_mah * COULOMB_PER_MAH / cells.capacity_as[0]
            start = cells.at_rest(float(np.clip(soc, 0.0, 1.0)))
        return float(self.charger.select(np.array([drone])).charge_duration_s(cells, start, self.period_s)[0])

    def capacity_mah(self, drone: int) -> float:
        """The drone's own cell capacity."""
        return float(self.bank.capacity_c[drone] * MAH_PER_AMP_SECOND)


def _same_drones(update: tuple, drones: np.ndarray, air_shape: tuple[int, ...], steps: int) -> bool:
    """The update is of the same drones as ``drones``, with air of the same shape and the same steps."""
    other = update[0]
    return (update[3].shape == air_shape and update[4] == steps
            and (other is drones or np.array_equal(other, drones)))

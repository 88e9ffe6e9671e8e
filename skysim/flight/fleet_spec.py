"""What a fleet is built from: its city, how many drones, what they are, and their seeds.

Every part left None is the shipped default, filled in by :meth:`FleetSpec.resolved` when
the fleet is built, so a caller names only what it changes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import KW_ONLY, dataclass

import numpy as np

from epds.core.cell import CellParams, load_cell_params
from epds.core.drone import Build, load_build
from epds.core.flight_plan import PlanSettings, load_plan_settings
from epds.core.layout import CityLayout
from skysim.energy.charger import Charger
from skysim.energy.power import PowerModel, build_power
from skysim.vehicle.airframe import Airframe
from skysim.vehicle.build import build_airframe
from skysim.vehicle.control import ControlGains, load_control_gains
from skysim.vehicle.motors import MotorSpread, load_motor_spread
from skysim.world.settings import PhysicsSettings, load_physics_settings
from skysim.world.wind import NoWind, WindField


@dataclass(frozen=True)
class FleetSpec:
    """``n_drones`` quadrotors in ``layout``'s city.

    ``seed`` drives sensor noise; ``cell_seed`` (default: derived from ``seed``) draws the
    drones' cells and, from a stream of its own, their motors' spread (``motor_spread``,
    default ``assets/drones/spread.toml``), so the same physical drones can fly several runs. ``build`` (default: the
    paper's drone, ``assets/drones/builds.toml``) gives the airframe with its decks, the
    electronics' current and the cell; ``airframe``, ``power`` and ``cell_params`` override
    its parts. ``charge_time_scale`` (default from ``assets/charging.toml``: 1.0, real time)
    speeds the pads' chargers up. Pads are powered chargers (``pads_feed_drones``): a drone
    resting on one draws nothing from its cell; a replayed log's floor is not, so there the
    electronics drain the cell as on the real drone.
    """

    layout: CityLayout
    n_drones: int
    _: KW_ONLY
    seed: int = 0
    wind: WindField | None = None
    airframe: Airframe | None = None
    settings: PhysicsSettings | None = None
    gains: ControlGains | None = None
    plan_settings: PlanSettings | None = None
    cell_params: CellParams | None = None
    power: PowerModel | None = None
    charger: Charger | None = None
    initial_voltage: float = 4.15
    cell_seed: int | None = None
    charge_time_scale: float | None = None
    build: Build | None = None
    motor_spread: MotorSpread | None = None
    pads_feed_drones: bool = True

    def __post_init__(self) -> None:
        if self.n_drones < 1:
            raise ValueError(f"a fleet needs at least one drone, got {self.n_drones}")

    def resolved(self) -> FleetSpec:
        """This spec with every part left None set to its default (the build's, the shipped files')."""
        build = self.build or load_build()
        power = self.power or build_power(build)
        return dataclasses.replace(
            self, build=build, airframe=self.airframe or build_airframe(build),
            settings=self.settings or load_physics_settings(), plan_settings=self.plan_settings or load_plan_settings(),
            wind=self.wind or NoWind(), gains=self.gains or load_control_gains(),
            cell_params=self.cell_params or load_cell_params(build.cell_path()), power=power,
            charger=self.charger or Charger.for_pads(power.electronics_current_a, self.charge_time_scale),
            motor_spread=self.motor_spread or load_motor_spread())

    def random_streams(self) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
        """The generators of the drones' cells, of their voltage sensors' noise and of their
        motors' spread."""
        cell_seq, sensor_seq = np.random.SeedSequence(self.seed).spawn(2)
        if self.cell_seed is not None:
            cell_seq = np.random.SeedSequence(self.cell_seed)
        motor_rng = np.random.default_rng(cell_seq.spawn(1)[0])
        return np.random.default_rng(cell_seq), np.random.default_rng(sensor_seq), motor_rng

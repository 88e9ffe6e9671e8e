"""The physics backend of the take-off environment (:mod:`epds.gym`), for validating a policy.

epds never imports the simulator, so the environment's ``backend="physics"`` is registered
here, in the one wing that joins the scheduler to physics. Importing this module registers
it (and the environment's id), so either of these flies an episode in PyBullet::

    import skysim.operation.gym
    env = gymnasium.make("skyway/TakeoffScheduling-v0", backend="physics")

    env = gymnasium.make("skysim.operation.gym:skyway/TakeoffScheduling-v0", backend="physics")

Each episode is a fresh world of the default city (``cbd7``), still air unless ``wind`` is
given, the drones' cells drawn from ``cell_seed`` (the demo scenario's 7), the pads at the
episode's charge time scale; the world is closed when the episode ends.
"""

from __future__ import annotations

from collections.abc import Sequence

from epds.backend import FlightBackend
from epds.core.errors import ConfigError
from epds.core.layout import load_layout
from epds.gym.env import register_backend  # importing epds.gym registers the environment's id
from epds.definitions import ER
from epds.network import SkywayNetwork
from epds.simulation import SimulationSettings
from skysim.flight.backend import PhysicsBackend
from skysim.flight.fleet import Fleet
from skysim.flight.fleet_spec import FleetSpec
from skysim.world.wind_spec import wind_from_spec

CELL_SEED = 7
"""Seed of the drones' cells, the demo scenario's (configs/scenarios/demo.toml)."""


class EpisodeBackend(PhysicsBackend):
    """The physics backend owning its world: :meth:`close` shuts the Bullet client down."""

    def close(self) -> None:
        self.fleet.close()


def physics_backend(network: SkywayNetwork, settings: SimulationSettings, requests: Sequence[ER], *,
                    wind: str = "none", cell_seed: int = CELL_SEED) -> FlightBackend:
    """A fresh world flying the episode's requests (``wind``: a spec of ``skysim.world.wind_spec``)."""
    layout = load_layout()
    if network.name != layout.name:
        raise ConfigError(f"the physics backend flies the city {layout.name}, not network {network.name}; "
                          f"give the scenario network = \"{layout.name}\"")
    field = wind_from_spec(wind, layout.bounds(), settings.seed, buildings=layout.buildings.values())
    fleet = Fleet(FleetSpec(layout, len(requests), seed=settings.seed, wind=field, cell_seed=cell_seed,
                            charge_time_scale=settings.charge_time_scale))
    return EpisodeBackend(fleet, {r.id: r.source for r in requests}, speed_mps=settings.speed_mps)


register_backend("physics", physics_backend)

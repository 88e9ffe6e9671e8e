"""The delivery simulation's settings: ``configs/simulation.toml``, validated on load.

The cruise speed's default and limits come from the flight plan (``assets/flight/plan.toml``),
the pads' charger and time scale from ``assets/charging.toml`` and the drone's decks and
cell from its build (``assets/drones/builds.toml``), each read from its one home; the
simulation file may override the speed and the time scale for a run.

The pads' pace is set one of two ways: ``stop_recharge_s``, the paper's "recharging time"
(a stop's recharge averaged over the network's segments, 150 s by default), which needs the
network and is applied by :func:`load_run`; or ``charge_time_scale`` directly. Giving a time
scale (in the file or with :meth:`SimulationSettings.with_values`) drops the average.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from epds.core.cell import load_cell_params
from epds.core.charging import load_charging
from epds.core.config import (
    Field,
    check_section,
    check_sections,
    check_value,
    read_section,
    read_toml,
    setting,
    spec_of,
)
from epds.core.drone import Build, load_build, with_cell
from epds.core.errors import ConfigError
from epds.core.flight_plan import load_plan_settings
from epds.core.limits import MAX_DRONES, MAX_REQUESTS, MAX_RUN_S, MAX_SEED
from epds.core.paths import shipped
from epds.core.power_file import electronics_current_a
from epds.definitions import DroneSpec
from epds.network import (
    NetworkSettings,
    SkywayNetwork,
    build_network,
    load_measurements,
    network_settings,
)

_SECTIONS = ("simulation", "drone", "flight", "network")


@dataclass(frozen=True)
class _DroneSection:
    """``[drone]``: the build and the bare airframe's mass and current line, which
    :func:`_drone` adds the build's decks to."""

    build: str = setting(str)
    airframe_mass_g: float = setting(float, minimum=0.0, exclusive_minimum=True)
    max_payload_g: float = setting(float, minimum=0.0)
    current_per_g_a: float = setting(float, minimum=0.0)
    current_offset_a: float = setting(float, minimum=0.0)


def simulation_spec() -> dict[str, Field]:
    """The ``[simulation]`` fields; speed and charge time checked and defaulted by their home files."""
    spec = spec_of(SimulationSettings)
    spec["speed_mps"] = load_plan_settings().speed_field(required=False)
    spec["charge_time_scale"] = load_charging().time_scale_field()
    return spec


@dataclass(frozen=True, kw_only=True)
class SimulationSettings:
    """The validated ``configs/simulation.toml``. ``requests`` None gives each of the
    ``drones`` one request; a count gives that many requests to the ``drones``, each serving
    several in turn (:mod:`epds.simulation.requests`)."""

    drones: int = setting(int, minimum=1, maximum=MAX_DRONES)
    requests: int | None = setting(int, minimum=1, maximum=MAX_REQUESTS, default=None)
    speed_mps: float = setting(float)
    """Within the flight plan's cruise limits, default its speed (:func:`simulation_spec`)."""
    charge_time_scale: float = setting(float)
    """Within ``assets/charging.toml``'s bounds, default its scale (:func:`simulation_spec`)."""
    stop_recharge_s: float | None = setting(float, minimum=1.0, maximum=MAX_RUN_S, default=None, unit="s")
    prediction_share: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=0.95)
    seed: int = setting(int, minimum=0, maximum=MAX_SEED)
    release_interval_s: float = setting(float, minimum=0.0, maximum=MAX_RUN_S, unit="s")
    payload_min_g: float = setting(float, minimum=0.0)
    payload_max_g: float = setting(float, minimum=0.0)
    recharge_at_destination: bool = setting(bool)
    bounded_wait_factor: float = setting(float, minimum=1.0, maximum=100.0)
    """The ``bounded-wait`` discipline's bound on a wait, over its FCFS estimate
    (:class:`~epds.composition.control_center.ControlCenter`)."""
    replan_at_stations: bool = setting(bool)
    """Plan a pad-aware plan's drone again at a station it no longer keeps its plan at."""
    replan_tolerance_s: float = setting(float, minimum=0.0, maximum=MAX_RUN_S, unit="s")
    """How far a pad-aware plan's drone may be off its plan at a station before it is planned
    again there (:meth:`~epds.simulation.scheduler.Scheduler.off_plan`)."""
    replan_on_lost_slot: bool = setting(bool)
    """Plan such a drone again also when the pad its plan chose next is taken meanwhile."""
    dataset: str = setting(str)
    drone: DroneSpec
    build: Build
    """The drone that flies, with the cell file given to :func:`load_settings` where one was."""
    network: NetworkSettings
    source: str

    def with_values(self, **values) -> SimulationSettings:
        """The same settings with some ``[simulation]`` values replaced (and re-checked)."""
        spec = simulation_spec()
        for name, value in values.items():
            if name not in spec:
                raise ConfigError(f"'{name}' is not a [simulation] setting; valid: {sorted(spec)}")
            if value is not None or name not in ("stop_recharge_s", "requests"):
                values[name] = check_value(value, spec[name], f"setting '{name}'")
        if "charge_time_scale" in values and "stop_recharge_s" not in values:
            values["stop_recharge_s"] = None
        merged = replace(self, **values)
        _check_payload_range(merged.payload_min_g, merged.payload_max_g, merged.drone, "settings")
        charging = replace(merged.drone.charging, charge_time_scale=merged.charge_time_scale)
        return replace(merged, drone=replace(merged.drone, charging=charging))


def _check_payload_range(low: float, high: float, drone: DroneSpec, where: str) -> None:
    if low > high:
        raise ConfigError(f"{where}: payload_min_g {low:g} is above payload_max_g {high:g}; swap them")
    if high > drone.max_payload_g:
        raise ConfigError(f"{where}: payload_max_g {high:g} g is over the drone's maximum {drone.max_payload_g:g} g")


def load_settings(path: str | Path | None = None, *, cell: str | Path | None = None) -> SimulationSettings:
    """Read and validate the simulation configuration (default ``configs/simulation.toml``);
    ``cell``, a cell parameter file, replaces the build's cell (its capacity is the planner's)."""
    path = Path(path) if path is not None else shipped("configs", "simulation.toml")
    raw = read_toml(path)
    where = str(path)
    check_sections(raw, _SECTIONS, where)
    simulation = check_section(raw["simulation"], simulation_spec(), f"{where} [simulation]")
    if "charge_time_scale" in raw["simulation"] and "stop_recharge_s" in raw["simulation"]:
        raise ConfigError(f"{where} [simulation]: give stop_recharge_s or charge_time_scale, not both: each sets "
                          "the pads' pace")
    section = read_section(_DroneSection, raw["drone"], f"{where} [drone]")
    build = with_cell(load_build(section.build), cell)
    drone = _drone(section, build, simulation["charge_time_scale"])
    _check_payload_range(simulation["payload_min_g"], simulation["payload_max_g"], drone, f"{where} [simulation]")
    network = network_settings(raw["network"], raw["flight"], where)
    return SimulationSettings(drone=drone, build=build, network=network, source=where, **simulation)


def _drone(values: _DroneSection, build: Build, charge_time_scale: float) -> DroneSpec:
    """The planner's drone: the bare airframe's mass and current line from the file, plus the
    build's decks (their mass off the payload, their current on the electronics and on the pad)
    and its cell's capacity."""
    charging = replace(load_charging(), charge_time_scale=charge_time_scale)
    return DroneSpec(capacity_mah=load_cell_params(build.cell_path()).capacity_mah, charging=charging,
                     on_pad_load_a=electronics_current_a() + build.deck_current_a,
                     airframe_mass_g=values.airframe_mass_g + build.deck_mass_g,
                     max_payload_g=max(values.max_payload_g - build.deck_mass_g, 0.0),
                     current_per_g_a=values.current_per_g_a,
                     current_offset_a=values.current_offset_a + build.deck_current_a)


def load_network(spec: str, settings: SimulationSettings, dataset: str | Path | None = None) -> SkywayNetwork:
    """A network by name, with its energies from ``dataset`` (the configured one by default)."""
    measurements = load_measurements(dataset if dataset is not None else settings.dataset, settings.drone)
    return build_network(spec, settings.drone, measurements, settings.network)


def mean_stop_recharge_s(network: SkywayNetwork, settings: SimulationSettings) -> float:
    """A stop's recharge averaged over the network's directed segments, each flown at the run's
    speed with no package, at the run's pads: the paper's "recharging time" (50-150 s)."""
    energies = [network.energy_mah(u, v, settings.speed_mps) for u, v in network.graph.edges]
    if not energies:
        raise ConfigError(f"network {network.name} has no segments to average a recharge over")
    return sum(settings.drone.recharge_s(e) for e in energies) / len(energies)


def recharge_to_flight_ratio(network: SkywayNetwork, settings: SimulationSettings) -> float:
    """Seconds of recharge per second of flight over the network's segments (the paper's
    testbed: about 7, a full charge of about 3,000 s against a full discharge of 420 s)."""
    flights = [network.flight_s(u, v, settings.speed_mps) for u, v in network.graph.edges]
    return mean_stop_recharge_s(network, settings) * len(flights) / sum(flights)


def load_run(spec: str, settings: SimulationSettings,
             dataset: str | Path | None = None) -> tuple[SimulationSettings, SkywayNetwork]:
    """The network and the settings a run uses: with ``stop_recharge_s`` set, the pads' pace
    that gives that average recharge on this network (:func:`with_stop_recharge`), in both.

    >>> settings, network = load_run("cbd7", load_settings())
    >>> settings.stop_recharge_s, round(mean_stop_recharge_s(network, settings), 6)
    (150.0, 150.0)
    """
    network = load_network(spec, settings, dataset)
    if settings.stop_recharge_s is None:
        return settings, network
    paced = with_stop_recharge(settings, network, settings.stop_recharge_s)
    return paced, network.with_drone(paced.drone)


def with_stop_recharge(settings: SimulationSettings, network: SkywayNetwork,
                       stop_recharge_s: float) -> SimulationSettings:
    """The settings with the pads' time scale at which a stop recharges ``stop_recharge_s`` on
    average over the network's segments (:func:`mean_stop_recharge_s`). Each stop's recharge
    stays proportional to the energy it puts back; only the charger's pace changes.

    >>> settings = load_settings()
    >>> network = load_network("cbd7", settings)
    >>> round(mean_stop_recharge_s(network, with_stop_recharge(settings, network, 150.0)), 6)
    150.0
    """
    if not stop_recharge_s > 0.0:
        raise ConfigError(f"the recharge per stop must be positive, got {stop_recharge_s}")
    real_time_s = mean_stop_recharge_s(network, settings) * settings.charge_time_scale
    return settings.with_values(charge_time_scale=real_time_s / stop_recharge_s, stop_recharge_s=stop_recharge_s)

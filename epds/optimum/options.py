"""The instance the optimum is solved for: each request's path options and, for each leg of
each option, the flight, energy and stay the replay will give it.

A request's options are the distinct paths every planner gives it (the initial composition's
planning, :func:`epds.composition.plan_requests`), so that whichever approach flies, its paths
are among the options, and optionally the ``k`` fastest simple paths by flight time over the
segments the planners may use (:meth:`epds.planning.Problem.edges`: within one charge with the
payload). Every leg is drawn as the simulation's replay will draw it: drone ``r``'s ``i``-th
segment (:meth:`epds.replay.ReplayBackend.foresee`). An option whose drawn flight is a
recorded crash, or draws more than a full battery, cannot be delivered and is left out. A
planner that refuses the network (brute force above its size limit) is left out too: its
approaches cannot run there either. A planner of timelines (``pad-aware``...) plans each request
again over the pads' timelines as it flies, so its paths are not known before the schedule;
planned up front, with no reservation, they are A*'s, which the options hold already. It is left
out, and the bound holds for the options' paths: a timeline planner's detour may fly others.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import networkx as nx

from epds.composition import PLANNERS, Failure, plan_requests
from epds.composition.approaches import REASON_CRASH, REASON_UNREACHABLE
from epds.core.errors import ConfigError
from epds.definitions import ER
from epds.network import SkywayNetwork
from epds.planning import TIMELINE_PLANNERS, Problem
from epds.replay import ReplayBackend
from epds.simulation.settings import SimulationSettings

K_SHORTEST = "k-shortest"
"""How an option found by the k shortest paths, not by a planner, is labelled."""


@dataclass(frozen=True)
class Leg:
    """One segment of an option, as the replay will fly it."""

    src: str
    dst: str
    flight_s: float
    energy_mah: float
    stay_s: float
    planned_energy_mah: float


@dataclass(frozen=True)
class PathOption:
    """A path a request may fly, who proposed it, and its legs."""

    path: tuple[str, ...]
    legs: tuple[Leg, ...]
    found_by: tuple[str, ...]
    first_flight_s: float
    """The planner's estimate of the first segment's flight (the FCFS rank's key)."""


@dataclass(frozen=True)
class Instance:
    """Requests, their options, and those that no option delivers."""

    network: SkywayNetwork
    settings: SimulationSettings
    requests: tuple[ER, ...]
    options: dict[int, tuple[PathOption, ...]]
    undeliverable: tuple[Failure, ...]
    planners: tuple[str, ...]
    k_paths: int

    @property
    def scheduled(self) -> tuple[ER, ...]:
        """The requests with at least one option, in id order."""
        return tuple(r for r in self.requests if r.id in self.options)

    def fcfs_key(self, request: ER, option: PathOption) -> tuple[float, int]:
        """The initial composition's FCFS key with this path (:func:`epds.composition.fcfs_key`)."""
        return request.release_s + option.first_flight_s, request.id

    @property
    def most_legs(self) -> int:
        """Legs flown in all if every request took its longest option (the rounding's count)."""
        return sum(max(len(o.legs) for o in options) for options in self.options.values())


def build_instance(network: SkywayNetwork, requests: Sequence[ER], settings: SimulationSettings, *,
                   k_paths: int = 0) -> Instance:
    """Every request's options and their legs, drawn as ``epds simulate`` with these settings draws them."""
    speed, drone = settings.speed_mps, settings.drone
    paths: dict[int, dict[tuple[str, ...], list[str]]] = {r.id: {} for r in requests}
    failures: dict[int, Failure] = {}
    planners, refused = [], []
    for name in (p for p in PLANNERS if p not in TIMELINE_PLANNERS):
        try:
            plans, failed = plan_requests(requests, network, name, speed=speed, drone=drone)
        except ConfigError as error:
            refused.append(error)
            continue
        planners.append(name)
        for rid, plan in plans.items():
            paths[rid].setdefault(plan.path, []).append(name)
        for failure in failed:
            failures.setdefault(failure.request.id, failure)
    if not planners:
        raise refused[0]
    for request in requests:
        if k_paths and paths[request.id]:
            for path in _fastest_paths(network, request, settings, k_paths):
                paths[request.id].setdefault(path, []).append(K_SHORTEST)
    backend = ReplayBackend(network, speed_mps=speed, seed=settings.seed)
    options: dict[int, tuple[PathOption, ...]] = {}
    for request in requests:
        kept, reasons = [], []
        for path, found_by in paths[request.id].items():
            option, reason = _option(network, backend, settings, request, path, tuple(found_by))
            if option is not None:
                kept.append(option)
            else:
                reasons.append(reason)
        if kept:
            options[request.id] = tuple(kept)
        elif request.id not in failures:
            failures[request.id] = Failure(request, REASON_CRASH if any(r[0] == REASON_CRASH for r in reasons)
                                           else REASON_UNREACHABLE, "; ".join(r[1] for r in reasons))
    undeliverable = tuple(failures[r.id] for r in requests if r.id in failures and r.id not in options)
    return Instance(network, settings, tuple(requests), options, undeliverable, tuple(planners), k_paths)


def _fastest_paths(network: SkywayNetwork, request: ER, settings: SimulationSettings, k: int):
    """The ``k`` fastest simple paths over the segments a planner may use with this payload."""
    problem = Problem(network, request.source, request.destination, speed=settings.speed_mps,
                      recharge_rate=settings.drone.recharge_rate_mah_per_s, payload_g=request.payload_g,
                      capacity_mah=settings.drone.capacity_mah, wait_at=None)
    graph = nx.DiGraph()
    graph.add_weighted_edges_from((u, v, flight) for u, v, flight, _ in problem.edges())
    if request.source not in graph or request.destination not in graph:
        return []
    try:
        found = nx.shortest_simple_paths(graph, request.source, request.destination, weight="weight")
        return [tuple(p) for p in itertools.islice(found, k)]
    except nx.NetworkXNoPath:
        return []


def _option(network: SkywayNetwork, backend: ReplayBackend, settings: SimulationSettings, request: ER,
            path: tuple[str, ...], found_by: tuple[str, ...]) -> tuple[PathOption | None, tuple[str, str] | None]:
    """The option with its drawn legs, or None and why it cannot be delivered."""
    capacity = settings.drone.capacity_mah
    legs = []
    for index, (u, v) in enumerate(itertools.pairwise(path)):
        if backend.foresee_crash(request.id, u, v, request.payload_g, leg=index):
            return None, (REASON_CRASH, f"path {'-'.join(path)}: its leg {u}-{v} replays a recorded crash")
        flight, energy = backend.foresee(request.id, u, v, request.payload_g, leg=index)
        if energy > capacity + 1e-9:
            return None, (REASON_UNREACHABLE, f"path {'-'.join(path)}: its leg {u}-{v} draws {energy:.2f} mAh, "
                                              f"more than the battery's {capacity:g} mAh")
        last = index == len(path) - 2
        stay = backend.recharge_s(request.id, energy) if not last or settings.recharge_at_destination else 0.0
        legs.append(Leg(u, v, flight, energy, stay, network.energy_mah(u, v, settings.speed_mps, request.payload_g)))
    first = network.flight_s(path[0], path[1], settings.speed_mps)
    return PathOption(path, tuple(legs), found_by, first), None

"""Path planners for one delivery: the cheapest feasible path from a source to a destination.

Every planner has the same signature::

    plan(network, src, dst, *, speed, recharge_rate, payload_g, capacity_mah=None, wait_at=None)
        -> PlanResult(path, flight_s, recharge_s, wait_s, total_s, compute_s, ...)

The cost of a path is its delivery time: the flight time of every segment at ``speed``, the
recharge at every intermediate station (the battery is refilled completely, which takes
``energy / recharge_rate``), and the waiting for a free pad at each node landed on when
``wait_at(node, arrival_s)`` says how long that is (arrival measured from the departure; it
must never let a later arrival leave earlier, which holds for waiting behind reservations).
A segment is usable only if its energy with the payload fits in a full battery
(``capacity_mah``, the drone's by default).

Families: :mod:`~epds.planning.dijkstra`, :mod:`~epds.planning.bellman_ford`,
:mod:`~epds.planning.astar` (straight-line flight-time heuristic),
:mod:`~epds.planning.epds_heuristic` (the paper's eq. 1),
:mod:`~epds.planning.brute_force` (every simple path), :mod:`~epds.planning.pad_aware`
(A* in time over the pads' reservation timelines) and :mod:`~epds.planning.pad_promised` (the
same search around the stays earlier plans promised too). :func:`planner` finds one by name.
"""

from __future__ import annotations

import importlib
import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol

from epds.core.errors import ConfigError, RouteError
from epds.network import SkywayNetwork

WaitFunction = Callable[[str, float], float]
"""``wait_at(node, arrival_s) -> seconds`` before a pad at ``node`` is free."""

PLANNER_MODULES = {
    "astar": "astar",
    "dijkstra": "dijkstra",
    "bellman-ford": "bellman_ford",
    "brute-force": "brute_force",
    "epds": "epds_heuristic",
    "pad-aware": "pad_aware",
    "pad-aware-promised": "pad_promised",
}

TIMELINE_PLANNERS = frozenset({"pad-aware", "pad-aware-promised"})
"""Planners that read the control center's timelines (``nodes`` at ``depart_s``) and choose the
pads and landings too: the delivery simulation plans their requests again when the drone is
ready to leave, over the timelines of that moment, and grants the gaps they found."""


PROMISING_PLANNERS = frozenset({"pad-aware-promised"})
"""Timeline planners that also plan around the stays the plans before them promised the stations
(:class:`epds.planning.pad_promised.PromisedStays`, one per simulation, given as ``promised``)."""


class NoFeasiblePath(RouteError):
    """No path joins the two nodes with every segment within one battery charge."""


@dataclass(frozen=True)
class PlanResult:
    """A planned path and its delivery time, split into its parts."""

    path: tuple[str, ...]
    flight_s: float
    recharge_s: float
    wait_s: float
    total_s: float
    compute_s: float
    energy_mah: float
    expanded: int
    algorithm: str


class Planner(Protocol):
    def __call__(self, network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float,
                 payload_g: float, capacity_mah: float | None = None,
                 wait_at: WaitFunction | None = None) -> PlanResult: ...


def planner(name: str) -> Planner:
    """The ``plan`` function of a planner family by its command-line name."""
    module = PLANNER_MODULES.get(name)
    if module is None:
        raise ConfigError(f"planner '{name}' is unknown; choose one of {sorted(PLANNER_MODULES)}")
    return importlib.import_module(f"epds.planning.{module}").plan


class Problem:
    """One request's search space: usable segments, their costs, and the path's bookkeeping."""

    def __init__(self, network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float,
                 payload_g: float, capacity_mah: float | None, wait_at: WaitFunction | None):
        network.check_node(src)
        network.check_node(dst)
        if src == dst:
            raise RouteError(f"source and destination are both {src}; a delivery needs two different nodes")
        network.drone.check_payload(payload_g)
        if not math.isfinite(recharge_rate) or recharge_rate <= 0:
            raise ConfigError(f"recharge rate {recharge_rate!r} mAh/s must be positive")
        self.network = network
        self.src = src
        self.dst = dst
        self.speed = speed
        self.recharge_rate = recharge_rate
        self.payload_g = payload_g
        self.capacity_mah = network.drone.capacity_mah if capacity_mah is None else capacity_mah
        self.wait_at = wait_at
        self.factor = network.drone.payload_factor(payload_g)
        self.adjacency = network.adjacency(speed)
        self.costs = network.memo(("planning costs", speed, self.factor, recharge_rate, self.capacity_mah),
                                  self._usable_costs)
        """``{u: ((v, flight_s, recharge_s at v), ...)}`` over the usable segments, shared by
        the requests of one drone and payload."""
        self.expanded = 0

    def _usable_costs(self) -> dict[str, tuple[tuple[str, float, float], ...]]:
        return {u: tuple((v, flight, self.recharge_s(energy)) for v, flight, energy in rows if self.usable(energy))
                for u, rows in self.adjacency.items()}

    def recharge_s(self, energy_empty_mah: float) -> float:
        return energy_empty_mah * self.factor / self.recharge_rate

    def usable(self, energy_empty_mah: float) -> bool:
        return energy_empty_mah * self.factor <= self.capacity_mah

    def successors(self, u: str, elapsed_s: float) -> list[tuple[str, float]]:
        """(v, time ready to leave v, or the landing time at the destination) for usable segments."""
        self.expanded += 1
        if self.wait_at is not None:
            return [(v, self._ready_s(v, elapsed_s, flight, recharge)) for v, flight, recharge in self.costs[u]]
        dst = self.dst
        return [(v, elapsed_s + flight) if v == dst else (v, elapsed_s + flight + recharge)
                for v, flight, recharge in self.costs[u]]

    def step(self, v: str, elapsed_s: float, flight: float, energy: float) -> float:
        return self._ready_s(v, elapsed_s, flight, self.recharge_s(energy))

    def _ready_s(self, v: str, elapsed_s: float, flight: float, recharge: float) -> float:
        """The one rule :meth:`successors` also follows (written out there for speed): the
        arrival, any wait for a pad, then the recharge, none at the destination."""
        arrival = elapsed_s + flight
        if self.wait_at is not None:
            arrival += max(self.wait_at(v, arrival), 0.0)
        if v == self.dst:
            return arrival
        return arrival + recharge

    def edges(self) -> Iterator[tuple[str, str, float, float]]:
        """Every usable segment (u, v, flight_s, empty energy), in a fixed order."""
        for u in sorted(self.adjacency):
            for v, flight, energy in self.adjacency[u]:
                if self.usable(energy):
                    yield u, v, flight, energy

    def unreachable(self) -> NoFeasiblePath:
        return NoFeasiblePath(
            f"no path from {self.src} to {self.dst} in network {self.network.name} keeps every segment "
            f"within one battery charge ({self.capacity_mah:g} mAh with a {self.payload_g:g} g payload); "
            "lighten the package, pick nodes in the same part of the network, or add segments"
        )

    def result(self, path: list[str] | tuple[str, ...], compute_s: float, algorithm: str) -> PlanResult:
        return evaluate_path(self.network, path, speed=self.speed, recharge_rate=self.recharge_rate,
                             payload_g=self.payload_g, wait_at=self.wait_at, compute_s=compute_s,
                             expanded=self.expanded, algorithm=algorithm)


def evaluate_path(network: SkywayNetwork, path: list[str] | tuple[str, ...], *, speed: float, recharge_rate: float,
                  payload_g: float, wait_at: WaitFunction | None = None, compute_s: float = 0.0,
                  expanded: int = 0, algorithm: str = "given") -> PlanResult:
    """Delivery time of ``path`` split into flight, recharge and waiting, summed in path order."""
    factor = network.drone.payload_factor(payload_g)
    flight_total = recharge_total = wait_total = energy_total = 0.0
    elapsed = 0.0
    adjacency = network.adjacency(speed)
    for index, (u, v) in enumerate(itertools.pairwise(path)):
        match = [row for row in adjacency[u] if row[0] == v]
        if not match:
            network.segment(u, v)
        _, flight, energy = match[0]
        arrival = elapsed + flight
        flight_total += flight
        energy_total += energy * factor
        if wait_at is not None:
            wait = max(wait_at(v, arrival), 0.0)
            wait_total += wait
            arrival += wait
        if index < len(path) - 2:
            recharge = energy * factor / recharge_rate
            recharge_total += recharge
            arrival += recharge
        elapsed = arrival
    return PlanResult(tuple(path), flight_total, recharge_total, wait_total, elapsed, compute_s,
                      energy_total, expanded, algorithm)


def walk_back(previous: dict[str, str], src: str, dst: str) -> list[str]:
    """The path to ``dst`` from a predecessor map."""
    path = [dst]
    while path[-1] != src:
        path.append(previous[path[-1]])
    path.reverse()
    return path


def better(new: float, old: float, via: str, old_via: str | None) -> bool:
    """Strictly cheaper, or as cheap through a node with a smaller id (a fixed tie-break)."""
    return new < old or (new == old and old_via is not None and via < old_via)

"""A* in time over the pads' reservation timelines: the path and the waits that land soonest.

The other planners cost a path as if every pad were free (or as ``wait_at(node, arrival)``
says, which cannot know how long the drone will stay). This one reads the stations as the
control center holds them at planning time (``nodes``: :class:`epds.definitions.Node`, one
timeline of reserved ``[start, end)`` intervals per pad, ``end`` None while a stay's end is
unknown, which holds the pad from its start on) and lands only in a gap of a pad long enough
for the whole stay.

In the manner of safe-interval path planning, a state is a node, a pad of it and the free
interval of that pad the drone lands in (named by the landing time); its key is the time the
drone is ready to leave the node. The successors of a state, one per usable segment, take
off, fly, and land at the earliest time a pad is free for the whole stay
(:meth:`Node.earliest_slot`, the control center's own rule), the lowest-numbered pad of a tie:

- at an intermediate node the stay is the recharge of the segment flown there,
  ``energy / recharge_rate`` (:meth:`Problem.recharge_s`); the drone is ready when it ends;
- at the destination the delivery ends at landing, but the pad must also be free for the
  stay the scheduler makes there: the recharge when ``recharge_at_destination`` is set (as
  in ``configs/simulation.toml``), none otherwise.

A drone waits on the ground before it takes off, never in the air and never on a pad (the
control center's rule: a recharged drone that must wait leaves its pad), so waiting is free
and unbounded. Hence arriving later can never make the drone leave a node earlier (FIFO:
the starts a later arrival may land at are a subset of an earlier one's, and a drone leaves
a station full whichever way it came), so the earliest state at a node dominates every later
one there, whatever its pad, and only it is kept. With FIFO costs a best-first search on the
earliest ready time is exact. Its heuristic is the time to go were every pad free
(:func:`free_time_to_go`: the flights and recharges of the fastest path left, one backward
Dijkstra per destination, kept with the network): admissible and consistent, since waits only
add to a segment's cost, and at least A*'s straight-line time, so the search
(:func:`lazy_search`, :func:`epds.planning.astar.search` with each landing worked out only
when its segment comes first) settles no more states than with that one. With
no reservations it returns A*'s path and time (ties between equally fast paths aside, which
the tests and the day's runs do not meet). ``wait_at``, if given, delays each arrival before
the pads are searched, as in the other planners (it must be FIFO too, as their rule says).
``promised``: a second set of timelines of the same pads, the stays earlier plans will ask
for (:mod:`epds.planning.pad_promised`), which a landing must fit around too.

A drone planned again at a station (:meth:`epds.simulation.scheduler.Scheduler.plan_again`)
plans from there, through none of the stations it has passed (``avoid``: a request's path
visits a node once); it holds no reservation ahead of it then, so none of its own is in the
way.

>>> from epds.definitions import Node
>>> from epds.simulation import load_settings, load_network
>>> net = load_network("cbd7", load_settings())
>>> rate = net.drone.recharge_rate_mah_per_s
>>> plan(net, "N1", "N6", speed=0.06, recharge_rate=rate, payload_g=0).path
('N1', 'N2', 'N5', 'N6')
>>> held = Node("N2", net.pad_count("N2"))
>>> for pad in range(held.pad_count):
...     held, _ = held.reserve(100 + pad, 0.0, None, pad=pad)
>>> plan(net, "N1", "N6", speed=0.06, recharge_rate=rate, payload_g=0, nodes={"N2": held}).path
('N1', 'N4', 'N5', 'N6')
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from epds.core.errors import ConfigError
from epds.definitions import Node, ReservationError
from epds.network import SkywayNetwork
from epds.planning import PlanResult, Problem, WaitFunction, evaluate_path, walk_back


BOUND_TOLERANCE_S = 1e-6
"""How far past the free time to go a path kept from before may land and still count as a
fastest one: the rounding of the same flights and recharges summed in another order."""


@dataclass(frozen=True)
class Stop:
    """Where and when the plan lands at one node: ``pad`` is held over
    ``[landing_s, landing_s + stay_s)`` (simulation times, as in the timelines); ``wait_s`` is
    the time spent on the ground before the take-off to it."""

    node: str
    pad: int
    landing_s: float
    stay_s: float
    wait_s: float


@dataclass(frozen=True)
class PadAwarePlan(PlanResult):
    """A :class:`PlanResult` with the pad and landing chosen at every node after the source."""

    stops: tuple[Stop, ...] = ()


class PadProblem(Problem):
    """One request's search over the stations' timelines; labels are seconds since departure."""

    def __init__(self, network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float,
                 payload_g: float, capacity_mah: float | None, wait_at: WaitFunction | None, depart_s: float,
                 nodes: Mapping[str, Node], recharge_at_destination: bool, promised: Mapping[str, Node],
                 avoid: frozenset[str] = frozenset()):
        super().__init__(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload_g,
                         capacity_mah=capacity_mah, wait_at=wait_at)
        if not math.isfinite(depart_s):
            raise ConfigError(f"departure time {depart_s!r} s is not a time; give a finite simulation time")
        self.depart_s = depart_s
        self.nodes = nodes
        self.recharge_at_destination = recharge_at_destination
        self.promised = promised
        self.avoid = avoid

    def stop(self, v: str, arrival_s: float, recharge_s: float) -> Stop | None:
        """The earliest landing at ``v`` for a drone that could arrive ``arrival_s`` after
        departure (:meth:`landing`), as a :class:`Stop`; None if none ever is."""
        landed = self.landing(v, arrival_s, recharge_s)
        return None if landed is None else Stop(v, *landed)

    def landing(self, v: str, arrival_s: float, recharge_s: float) -> tuple[int, float, float, float] | None:
        """(pad, landing, stay, wait) of the earliest landing at ``v`` for a drone that could
        arrive ``arrival_s`` after departure, on the pad free first for its whole stay; None if
        none ever is. A node the timelines leave out has nothing reserved: its first pad at
        once, as its :meth:`Node.earliest_slot` would say."""
        wait = 0.0 if self.wait_at is None else max(self.wait_at(v, arrival_s), 0.0)
        earliest = self.depart_s + (arrival_s + wait)
        stay = recharge_s if v != self.dst or self.recharge_at_destination else 0.0
        station = self.nodes.get(v)
        promised = self.promised.get(v) if self.promised else None
        if station is None and promised is None:
            return 0, earliest, stay, wait
        try:
            if station is None:
                pad, landing = promised.earliest_slot(earliest, stay)
            else:
                pad, landing = station.earliest_slot(earliest, stay, also=promised)
        except ReservationError:
            return None
        return pad, landing, stay, wait + (landing - earliest)

    def destination_lands(self, soonest_s: float) -> bool:
        """Whether some pad of the destination has room for some last segment's stay from
        ``soonest_s`` after departure on. Where none has, no path lands there (a later arrival
        finds no more room), and the search is spared exploring every node to learn it."""
        if self.dst not in self.nodes and self.dst not in self.promised:
            return True
        if not math.isfinite(soonest_s):
            return False
        key = ("recharges into", self.dst, self.speed, self.factor, self.recharge_rate, self.capacity_mah)
        recharges = self.network.memo(key, lambda: sorted({recharge for rows in self.costs.values()
                                                           for v, _, recharge in rows if v == self.dst}))
        return any(self.landing(self.dst, soonest_s, recharge) is not None for recharge in recharges)

    def ready_s(self, stop: Stop, arrival_s: float) -> float:
        """Seconds since departure until the drone may leave ``stop`` (its landing at the
        destination): arrival, waiting, then the recharge, none at the destination."""
        landed = arrival_s + stop.wait_s
        return landed if stop.node == self.dst else landed + stop.stay_s

    def walk(self, path: Sequence[str], bound_s: float = math.inf) -> list[Stop] | None:
        """The stops along ``path`` as :meth:`landing` takes each pad, replayed from the
        departure; None where some stop never lands, or where the drone is ready later than
        ``bound_s`` after departure somewhere along it."""
        stops, elapsed = [], 0.0
        segments = self.segments()
        for u, v in zip(path, path[1:]):
            flight, recharge = segments[u, v]
            stop = self.stop(v, elapsed + flight, recharge)
            if stop is None:
                return None
            stops.append(stop)
            elapsed = self.ready_s(stop, elapsed + flight)
            if elapsed > bound_s:
                return None
        return stops

    def segments(self) -> dict[tuple[str, str], tuple[float, float]]:
        """(u, v) -> (flight, recharge) of every usable segment, kept with the network."""
        key = ("planning costs by segment", self.speed, self.factor, self.recharge_rate, self.capacity_mah)
        return self.network.memo(key, lambda: {(u, v): (f, r) for u, rows in self.costs.items()
                                               for v, f, r in rows})

    def kept_stops(self, path: Sequence[str], bound_s: float) -> list[Stop] | None:
        """The stops of ``path`` (from the source to the destination, through no avoided node, on
        usable segments) where it lands at the destination no later than ``bound_s`` after
        departure, else None. No path lands before the free time to go, so a path that meets
        it is a fastest one and the search could find none faster. Its free time (flights and
        recharges) is checked first, without a landing."""
        if len(path) < 2 or path[0] != self.src or path[-1] != self.dst or any(n in self.avoid for n in path):
            return None
        legs = [self.segments().get(leg) for leg in zip(path, path[1:])]
        if None in legs or sum(f + r for f, r in legs[:-1]) + legs[-1][0] > bound_s:
            return None
        return self.walk(path, bound_s)

    def result(self, path: list[str] | tuple[str, ...], compute_s: float, algorithm: str,
               stops: list[Stop] | None = None) -> PadAwarePlan:
        """The plan of ``path``; its ``stops`` as the search landed them, else walked again."""
        stops = self.walk(path) if stops is None else stops
        waits = {stop.node: stop.wait_s for stop in stops}
        plain = evaluate_path(self.network, path, speed=self.speed, recharge_rate=self.recharge_rate,
                              payload_g=self.payload_g, wait_at=lambda node, _arrival: waits[node],
                              compute_s=compute_s, expanded=self.expanded, algorithm=algorithm)
        return PadAwarePlan(**vars(plain), stops=tuple(stops))


def plan(network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float, payload_g: float,
         capacity_mah: float | None = None, wait_at: WaitFunction | None = None, depart_s: float = 0.0,
         nodes: Mapping[str, Node] | None = None, recharge_at_destination: bool = True,
         promised: Mapping[str, Node] | None = None, avoid: frozenset[str] = frozenset(),
         incumbent: Sequence[str] | None = None, algorithm: str = "pad-aware") -> PadAwarePlan:
    """The path, pads and waits that deliver soonest after ``depart_s`` around the reservations
    in ``nodes`` (the control center's stations; a node left out has every pad free), and
    around the stays in ``promised`` where given (the same pads' stays that plans made before
    will ask for, :mod:`epds.planning.pad_promised`), through no node of ``avoid`` (those a
    drone planned again on its way has passed). Exact: FIFO waits and an admissible,
    consistent heuristic. ``incumbent``: a path the drone already has (a plan made before, from
    here); where it still lands within ``BOUND_TOLERANCE_S`` of the free time to go it is a
    fastest path, and it is kept without a search (a search might pick another as fast)."""
    started = time.perf_counter()
    problem = PadProblem(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload_g,
                         capacity_mah=capacity_mah, wait_at=wait_at, depart_s=depart_s,
                         nodes={} if nodes is None else nodes, recharge_at_destination=recharge_at_destination,
                         promised={} if promised is None else promised, avoid=avoid)
    to_go = free_time_to_go(problem)
    kept = None if incumbent is None else problem.kept_stops(incumbent, to_go(src) + BOUND_TOLERANCE_S)
    if kept is not None:
        return problem.result(incumbent, time.perf_counter() - started, algorithm, kept)
    if not problem.destination_lands(to_go(src)):
        raise problem.unreachable()
    return lazy_search(problem, to_go, algorithm, started)


def lazy_search(problem: PadProblem, heuristic: Callable[[str], float], algorithm: str,
                started: float) -> PadAwarePlan:
    """:func:`epds.planning.astar.search` with each segment's landing worked out only when it
    comes first: a segment is queued with its ready time were the pad free (arrival, plus the
    recharge at a station), a lower bound since waits only add, and landed when popped; it is
    queued again with its real ready time where that is later. Every key stays a lower bound of
    the ready time it stands for, and a state is settled only from an entry whose time is
    real, so the search is as exact as the eager one, and the segments that never come first
    (most of them, on a busy day) are never landed."""
    src, dst, avoid, costs = problem.src, problem.dst, problem.avoid, problem.costs
    best = {src: 0.0}
    previous: dict[str, str] = {}
    landings: dict[str, tuple[int, float, float, float]] = {}
    order = itertools.count()
    heap: list[tuple] = [(heuristic(src), next(order), 0.0, src, None, 0.0, 0.0)]
    while heap:
        _, _, label, v, parent, arrival, recharge = heapq.heappop(heap)
        if parent is not None:
            if label >= best.get(v, math.inf):
                continue
            landed = problem.landing(v, arrival, recharge)
            if landed is None:
                continue
            _, _, stay, wait = landed
            real = arrival + wait if v == dst else arrival + wait + stay
            if real >= best.get(v, math.inf):
                continue
            best[v] = real
            previous[v] = parent
            landings[v] = landed
            heapq.heappush(heap, (real + heuristic(v), next(order), real, v, None, 0.0, 0.0))
            continue
        if label > best.get(v, math.inf):
            continue
        if v == dst:
            path = walk_back(previous, src, dst)
            return problem.result(path, time.perf_counter() - started, algorithm,
                                  [Stop(node, *landings[node]) for node in path[1:]])
        problem.expanded += 1
        for w, flight, charge in costs[v]:
            if w in avoid or w == src:
                continue
            reach = label + flight
            bound = reach if w == dst else reach + charge
            if bound >= best.get(w, math.inf):
                continue
            heapq.heappush(heap, (bound + heuristic(w), next(order), bound, w, v, reach, charge))
    raise problem.unreachable()


def free_time_to_go(problem: Problem) -> Callable[[str], float]:
    """n -> the time from leaving n to landing at the destination were every pad free: the
    flights and the recharges at the stations between, the shortest over the usable segments
    (Dijkstra backwards from the destination), kept with the network for the next request
    to the same destination and drone.

    A lower bound of the search's cost to go, since the pads' waits only add to it, and
    consistent, since each step of it is a segment's flight and recharge, which the search's
    step never undercuts; and at least the straight-line time (every flight is), so the search
    settles no more states than with it and finds the same optimum. A node that cannot reach
    the destination is infinitely far (the search never expands it)."""
    key = ("free time to go", problem.dst, problem.speed, problem.factor, problem.recharge_rate,
           problem.capacity_mah)
    return problem.network.memo(key, lambda: _backward_dijkstra(problem)).__getitem__


def _backward_dijkstra(problem: Problem) -> dict[str, float]:
    into: dict[str, list[tuple[str, float]]] = {node: [] for node in problem.costs}
    for u, rows in problem.costs.items():
        for v, flight, recharge in rows:
            into[v].append((u, flight if v == problem.dst else flight + recharge))
    to_go = dict.fromkeys(problem.costs, math.inf)
    to_go[problem.dst] = 0.0
    heap = [(0.0, problem.dst)]
    while heap:
        settled, v = heapq.heappop(heap)
        if settled > to_go[v]:
            continue
        for u, step in into[v]:
            if settled + step < to_go[u]:
                to_go[u] = settled + step
                heapq.heappush(heap, (to_go[u], u))
    return to_go

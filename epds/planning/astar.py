"""A* on delivery time with the straight-line flight time to the destination as heuristic.

h(n) = D(n, dst) / V, with D the horizontal line-of-sight distance between the roofs.
*Admissible and consistent*: skyways are flown level between vertical legs at the nodes, so
any path's horizontal length is at least D (triangle inequality) and flying it takes at least
D / V; recharging and waiting only add time. A* therefore returns an optimal path, like
Dijkstra, while settling fewer nodes. The search reopens nodes whose label improves, which
also keeps the bound of :mod:`epds.planning.epds_heuristic` (an inadmissible heuristic)
valid when it reuses :func:`search`.

>>> from epds.simulation import load_settings, load_network
>>> net = load_network("cbd7", load_settings())
>>> plan(net, "N1", "N6", speed=0.06, recharge_rate=net.drone.recharge_rate_mah_per_s, payload_g=0).path
('N1', 'N2', 'N5', 'N6')
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from collections.abc import Callable

from epds.network import SkywayNetwork
from epds.planning import PlanResult, Problem, WaitFunction, walk_back


def search(problem: Problem, heuristic: Callable[[str], float], algorithm: str, started: float) -> PlanResult:
    """Best-first search on g + h with reopening; stops when the destination is popped."""
    best = {problem.src: 0.0}
    previous: dict[str, str] = {}
    order = itertools.count()
    heap = [(heuristic(problem.src), next(order), 0.0, problem.src)]
    while heap:
        _, _, elapsed, u = heapq.heappop(heap)
        if elapsed > best.get(u, math.inf):
            continue
        if u == problem.dst:
            return problem.result(walk_back(previous, problem.src, problem.dst),
                                  time.perf_counter() - started, algorithm)
        for v, label in problem.successors(u, elapsed):
            if v == problem.src or label >= best.get(v, math.inf):
                continue
            best[v] = label
            previous[v] = u
            heapq.heappush(heap, (label + heuristic(v), next(order), label, v))
    raise problem.unreachable()


def straight_line_time(network: SkywayNetwork, dst: str, speed: float) -> Callable[[str], float]:
    """n -> D(n, dst) / V, for every node at once, kept with the network for the next request
    to the same destination."""
    table = network.memo(("straight-line time", dst, speed),
                         lambda: {node: network.horizontal_m(node, dst) / speed for node in network.nodes})
    return table.__getitem__


def plan(network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float, payload_g: float,
         capacity_mah: float | None = None, wait_at: WaitFunction | None = None) -> PlanResult:
    """The fastest feasible path from ``src`` to ``dst`` (exact: the heuristic is admissible)."""
    started = time.perf_counter()
    problem = Problem(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload_g,
                      capacity_mah=capacity_mah, wait_at=wait_at)
    return search(problem, straight_line_time(network, dst, speed), "astar", started)

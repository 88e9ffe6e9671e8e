"""Bellman-Ford on delivery time: relax every segment until no label improves.

At most |V| rounds over all |E| segments (|V| - 1 settle the times, one more settles the
tie-breaks), O(|V| |E|); it stops early once a round changes nothing. A round passes over the
segments leaving a node whose label has not changed since they were last relaxed: relaxing
them again could improve nothing, so the rounds, labels and tie-breaks are those of relaxing
every segment, at a fraction of the work on a large network. Costs are never
negative here, so it finds the same optimum as Dijkstra; ties go to the predecessor with the
smaller node id, as in :mod:`epds.planning.dijkstra`, so the two return the same plans (the
paper reports the same).

>>> from epds.simulation import load_settings, load_network
>>> net = load_network("cbd7", load_settings())
>>> plan(net, "N1", "N6", speed=0.06, recharge_rate=net.drone.recharge_rate_mah_per_s, payload_g=0).path
('N1', 'N2', 'N5', 'N6')
"""

from __future__ import annotations

import math
import time

from epds.network import SkywayNetwork
from epds.planning import PlanResult, Problem, WaitFunction, better, walk_back


def plan(network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float, payload_g: float,
         capacity_mah: float | None = None, wait_at: WaitFunction | None = None) -> PlanResult:
    """The fastest feasible path from ``src`` to ``dst`` (exact)."""
    started = time.perf_counter()
    problem = Problem(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload_g,
                      capacity_mah=capacity_mah, wait_at=wait_at)
    blocks: dict[str, list[tuple[str, float, float]]] = {}
    for u, v, flight, energy in problem.edges():
        if u != dst and v != src:
            blocks.setdefault(u, []).append((v, flight, energy))
    best = {src: 0.0}
    previous: dict[str, str] = {}
    dirty = {src}
    for _ in range(len(problem.adjacency)):
        changed = False
        for u, rows in blocks.items():
            if u not in dirty:
                continue
            dirty.discard(u)
            start = best[u]
            for v, flight, energy in rows:
                label = problem.step(v, start, flight, energy)
                if better(label, best.get(v, math.inf), u, previous.get(v)):
                    best[v] = label
                    previous[v] = u
                    dirty.add(v)
                    changed = True
        problem.expanded += 1
        if not changed:
            break
    if dst not in best:
        raise problem.unreachable()
    return problem.result(walk_back(previous, src, dst), time.perf_counter() - started, "bellman-ford")

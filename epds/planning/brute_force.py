"""Brute force: every simple path from the source to the destination, the fastest kept.

The paper's exhaustive baseline, O(N!) paths in a fully connected network. With ``prune``
(the default) a partial path is dropped when it provably cannot lead to a faster delivery:
its elapsed time plus the straight-line flight time still to go (an admissible bound, see
:mod:`epds.planning.astar`) cannot beat the best complete path found so far, or it reaches a
node no earlier than another partial path already did (a later arrival never leaves
earlier, and any cycle a completion would close can be cut out). The answer is the same
exact optimum, found sooner. Without pruning every simple path is timed, which is only
practical on small networks (``UNPRUNED_MAX_NODES``).

>>> from epds.simulation import load_settings, load_network
>>> net = load_network("cbd7", load_settings())
>>> plan(net, "N1", "N6", speed=0.06, recharge_rate=net.drone.recharge_rate_mah_per_s, payload_g=0).path
('N1', 'N2', 'N5', 'N6')
"""

from __future__ import annotations

import math
import time

from epds.core.errors import ConfigError
from epds.network import SkywayNetwork
from epds.planning import PlanResult, Problem, WaitFunction
from epds.planning.astar import straight_line_time

UNPRUNED_MAX_NODES = 12
"""Above this many nodes an unpruned enumeration takes too long to be a baseline."""
PRUNED_MAX_NODES = 60
"""Above this many nodes even the pruned enumeration is refused: its paths grow exponentially."""


def plan(network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float, payload_g: float,
         capacity_mah: float | None = None, wait_at: WaitFunction | None = None, prune: bool = True,
         max_nodes: int = PRUNED_MAX_NODES) -> PlanResult:
    """The fastest feasible path from ``src`` to ``dst`` by enumeration (exact)."""
    started = time.perf_counter()
    problem = Problem(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload_g,
                      capacity_mah=capacity_mah, wait_at=wait_at)
    nodes = len(network.nodes)
    limit = max_nodes if prune else min(max_nodes, UNPRUNED_MAX_NODES)
    if nodes > limit:
        raise ConfigError(
            f"brute force over network {network.name} ({nodes} nodes) would enumerate too many paths; "
            f"it is limited to {limit} nodes{'' if prune else ' without pruning'}: use a smaller network "
            "or another planner"
        )
    bound = straight_line_time(network, dst, speed) if prune else (lambda node: 0.0)
    best_time = math.inf
    best_path: list[str] | None = None
    earliest: dict[str, float] = {src: 0.0}
    path = [src]
    on_path = {src}

    def extend(u: str, elapsed: float) -> None:
        nonlocal best_time, best_path
        for v, label in problem.successors(u, elapsed):
            if v in on_path:
                continue
            if v == dst:
                if label < best_time:
                    best_time, best_path = label, path + [v]
                continue
            if prune:
                if label + bound(v) >= best_time or label >= earliest.get(v, math.inf):
                    continue
                earliest[v] = label
            path.append(v)
            on_path.add(v)
            extend(v, label)
            path.pop()
            on_path.discard(v)

    extend(src, 0.0)
    if best_path is None:
        raise problem.unreachable()
    return problem.result(best_path, time.perf_counter() - started, "brute-force")

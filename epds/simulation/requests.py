"""The request dispatcher: seeded random delivery requests ER <S, D, P> over a network.

By default each request has a drone of its own (the paper's experiments). With a fleet
smaller than the requests, drones serve several requests in turn (a day of operation):
request ``i`` is served by drone ``i mod fleet`` (its ``drone``; :func:`drone_chains` lists each
drone's requests), and starts where that drone's previous request ended, so a drone never
flies empty to a package.
"""

from __future__ import annotations

import numpy as np

from epds.core.errors import ConfigError
from epds.definitions import ER
from epds.network import SkywayNetwork


def dispatch_requests(network: SkywayNetwork, count: int, *, seed: int, payload_min_g: float = 0.0,
                      payload_max_g: float = 0.0, release_interval_s: float = 0.0,
                      fleet: int | None = None) -> list[ER]:
    """``count`` random requests: two different nodes, a payload, release times (seeded).

    With ``fleet`` drones, request ``i`` is served by drone ``i mod fleet`` and, past the first
    ``fleet``, starts at the destination of its drone's previous request; the first ``fleet``
    requests are those drawn without a fleet.

    >>> from epds.simulation import load_network, load_settings
    >>> net = load_network("cbd7", load_settings())
    >>> [(r.source, r.destination) for r in dispatch_requests(net, 3, seed=1)]
    [('N3', 'N4'), ('N4', 'N5'), ('N4', 'N2')]
    >>> [(r.source, r.destination) for r in dispatch_requests(net, 4, seed=1, fleet=2)]
    [('N3', 'N4'), ('N4', 'N5'), ('N4', 'N5'), ('N5', 'N1')]
    """
    if len(network.nodes) < 2:
        raise ConfigError(f"network {network.name} has fewer than two nodes; no delivery is possible")
    serving = _fleet(count, fleet)
    rng = np.random.default_rng([seed, 1])
    nodes = network.nodes
    index = {n: i for i, n in enumerate(nodes)}
    requests: list[ER] = []
    release = 0.0
    for rid in range(count):
        if rid < serving:
            a, b = rng.choice(len(nodes), size=2, replace=False)
        else:
            a = index[requests[rid - serving].destination]
            b = int(rng.integers(len(nodes) - 1))
            b += b >= a
        payload = float(rng.uniform(payload_min_g, payload_max_g)) if payload_max_g > payload_min_g else payload_min_g
        if release_interval_s > 0 and rid > 0:
            release += float(rng.exponential(release_interval_s))
        drone = None if fleet is None else rid % serving
        requests.append(ER(rid, nodes[int(a)], nodes[int(b)], payload, release, drone))
    return requests


def drone_chains(requests) -> list[list[int]]:
    """The request ids each drone serves, in turn (in id order): those that name the same
    ``drone`` share it, one without a drone has its own.

    >>> drone_chains([ER(0, "A", "B", 0.0, drone=1), ER(1, "B", "C", 0.0), ER(2, "B", "A", 0.0, drone=1)])
    [[0, 2], [1]]
    """
    chains: dict[object, list[int]] = {}
    for request in sorted(requests, key=lambda r: r.id):
        key = ("own", request.id) if request.drone is None else ("drone", request.drone)
        chains.setdefault(key, []).append(request.id)
    return list(chains.values())


def _fleet(count: int, fleet: int | None) -> int:
    if fleet is None:
        return max(count, 1)
    if fleet < 1:
        raise ConfigError(f"a fleet needs at least one drone, got {fleet}")
    return min(fleet, max(count, 1))

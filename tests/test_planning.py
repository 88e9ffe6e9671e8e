"""Path planners: exact ones agree, brute force is never beaten, heuristics keep their promises."""

from __future__ import annotations

import math
from dataclasses import replace

import networkx as nx
import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hyp_settings
from hypothesis import strategies as st

from epds.core.errors import ConfigError, RouteError
from epds.definitions import PayloadError
from epds.network import build_network, load_measurements
from epds.planning import PLANNER_MODULES, NoFeasiblePath, evaluate_path, planner
from epds.planning.astar import straight_line_time
from epds.planning.epds_heuristic import heuristic as epds_heuristic
from epds.planning.epds_heuristic import overestimate_bound_s
from epds.simulation import load_settings

DATASET = "data/sample_dataset"
FAST = hyp_settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(scope="module")
def settings():
    return load_settings()


@pytest.fixture(scope="module")
def networks(settings):
    measurements = load_measurements(DATASET, settings.drone)
    return {name: build_network(name, settings.drone, measurements, settings.network)
            for name in ("cbd7", "cbd36", "full:9", "random:40:3")}


def run(name, network, src, dst, payload=0.0, speed=0.06, **extra):
    return planner(name)(network, src, dst, speed=speed, recharge_rate=network.drone.recharge_rate_mah_per_s,
                         payload_g=payload, **extra)


pairs = st.tuples(st.integers(0, 10_000), st.integers(0, 10_000))
speeds = st.sampled_from([0.02, 0.06, 0.10])
payloads = st.sampled_from([0.0, 5.0, 9.0])


def pick(network, pair):
    nodes = network.nodes
    a = nodes[pair[0] % len(nodes)]
    b = nodes[pair[1] % (len(nodes) - 1)]
    if b == a:
        b = nodes[-1]
    return a, b


@FAST
@given(name=st.sampled_from(["cbd7", "cbd36", "random:40:3"]), pair=pairs, speed=speeds, payload=payloads)
def test_dijkstra_and_bellman_ford_give_the_same_plans(networks, name, pair, speed, payload):
    net = networks[name]
    src, dst = pick(net, pair)
    try:
        d = run("dijkstra", net, src, dst, payload, speed)
    except NoFeasiblePath:
        with pytest.raises(NoFeasiblePath):
            run("bellman-ford", net, src, dst, payload, speed)
        return
    b = run("bellman-ford", net, src, dst, payload, speed)
    assert b.path == d.path
    assert b.total_s == d.total_s


@FAST
@given(name=st.sampled_from(["cbd7", "cbd36", "full:9"]), pair=pairs, speed=speeds, payload=payloads)
def test_brute_force_is_never_worse_than_any_planner(networks, name, pair, speed, payload):
    net = networks[name]
    src, dst = pick(net, pair)
    best = run("brute-force", net, src, dst, payload, speed)
    for other in ("dijkstra", "bellman-ford", "astar", "epds"):
        assert best.total_s <= run(other, net, src, dst, payload, speed).total_s + 1e-9
    assert math.isclose(best.total_s, run("dijkstra", net, src, dst, payload, speed).total_s, abs_tol=1e-9)


def test_pruned_brute_force_finds_what_full_enumeration_finds(networks):
    net = networks["cbd7"]
    for src in net.nodes:
        for dst in net.nodes:
            if src != dst:
                pruned = run("brute-force", net, src, dst)
                every = run("brute-force", net, src, dst, prune=False)
                assert math.isclose(pruned.total_s, every.total_s, abs_tol=1e-9)


@FAST
@given(name=st.sampled_from(["cbd7", "cbd36", "random:40:3"]), pair=pairs, speed=speeds, payload=payloads)
def test_astar_is_optimal_and_epds_stays_within_its_bound(networks, name, pair, speed, payload):
    net = networks[name]
    src, dst = pick(net, pair)
    exact = run("dijkstra", net, src, dst, payload, speed).total_s
    assert math.isclose(run("astar", net, src, dst, payload, speed).total_s, exact, abs_tol=1e-9)
    bound = overestimate_bound_s(net, speed, net.drone.recharge_rate_mah_per_s, payload)
    assert run("epds", net, src, dst, payload, speed).total_s <= exact + bound + 1e-9


def cost_to_go(net, dst, speed, payload):
    """Exact remaining delivery time from every node to ``dst`` (networkx as the oracle)."""
    rate = net.drone.recharge_rate_mah_per_s

    def weight(u, v, _):
        cost = net.flight_s(u, v, speed)
        return cost if v == dst else cost + net.energy_mah(u, v, speed, payload) / rate

    return nx.single_source_dijkstra_path_length(net.graph.reverse(copy=False), dst,
                                                 weight=lambda v, u, d: weight(u, v, d))


@pytest.mark.parametrize("name", ["cbd7", "cbd36"])
def test_heuristics_are_admissible_or_overestimate_by_at_most_one_recharge(networks, name):
    net = networks[name]
    speed, payload = 0.06, 0.0
    rate = net.drone.recharge_rate_mah_per_s
    bound = overestimate_bound_s(net, speed, rate, payload)
    for dst in net.nodes[:8]:
        exact = cost_to_go(net, dst, speed, payload)
        straight = straight_line_time(net, dst, speed)
        eq1 = epds_heuristic(net, dst, speed, rate)
        for node, remaining in exact.items():
            assert straight(node) <= remaining + 1e-9
            assert eq1(node) <= remaining + bound + 1e-9


def test_dijkstra_matches_networkx_on_delivery_time(networks):
    net = networks["cbd36"]
    rate = net.drone.recharge_rate_mah_per_s
    for src, dst in [("N1", "N20"), ("N7", "N3"), ("N33", "N2"), ("N12", "N30")]:
        ours = run("dijkstra", net, src, dst)
        exact = cost_to_go(net, dst, 0.06, 0.0)[src]
        assert math.isclose(ours.total_s, exact, rel_tol=1e-12)
        again = evaluate_path(net, ours.path, speed=0.06, recharge_rate=rate, payload_g=0.0)
        assert math.isclose(again.total_s, ours.flight_s + ours.recharge_s + ours.wait_s)


def test_waiting_for_pads_is_part_of_the_cost(networks):
    net = networks["cbd7"]

    def wait_at(node, arrival):
        return (math.ceil(arrival / 40.0) * 40.0 - arrival) if node == "N2" else 0.0

    plans = {name: run(name, net, "N1", "N6", wait_at=wait_at) for name in PLANNER_MODULES}
    exact = plans["brute-force"].total_s
    for name in ("dijkstra", "bellman-ford", "astar"):
        assert math.isclose(plans[name].total_s, exact, abs_tol=1e-9)
    assert plans["dijkstra"].path == plans["bellman-ford"].path
    assert "N2" not in plans["dijkstra"].path or plans["dijkstra"].wait_s > 0
    assert plans["dijkstra"].total_s >= run("dijkstra", net, "N1", "N6").total_s


def test_path_cost_is_flight_plus_intermediate_recharge(networks):
    net = networks["cbd7"]
    plan = run("dijkstra", net, "N1", "N6", payload=5.0)
    rate = net.drone.recharge_rate_mah_per_s
    legs = list(zip(plan.path, plan.path[1:]))
    flight = sum(net.flight_s(u, v, 0.06) for u, v in legs)
    recharge = sum(net.energy_mah(u, v, 0.06, 5.0) / rate for u, v in legs[:-1])
    assert math.isclose(plan.flight_s, flight)
    assert math.isclose(plan.recharge_s, recharge)
    assert plan.wait_s == 0
    assert math.isclose(plan.total_s, flight + recharge)
    assert plan.compute_s >= 0 and plan.expanded > 0


@pytest.mark.parametrize("name", sorted(PLANNER_MODULES))
def test_bad_input_fails_with_a_clear_error(networks, name):
    net = networks["cbd7"]
    with pytest.raises(RouteError, match="unknown node 'N99'"):
        run(name, net, "N99", "N1")
    with pytest.raises(RouteError, match="source and destination are both N3"):
        run(name, net, "N3", "N3")
    with pytest.raises(PayloadError, match=f"over the drone's maximum of {net.drone.max_payload_g:g} g"):
        run(name, net, "N1", "N2", payload=40.0)
    with pytest.raises(NoFeasiblePath, match="within one battery charge"):
        run(name, net, "N1", "N6", capacity_mah=1.0)


@pytest.mark.parametrize("name", sorted(PLANNER_MODULES))
def test_a_path_only_uses_segments_that_fit_in_a_full_battery(networks, name):
    net = networks["cbd7"]
    capacity = 12.0
    heavy = [(u, v) for u, v in net.graph.edges if net.energy_mah(u, v, 0.06, 0.0) > capacity]
    assert heavy
    for src, dst in [("N1", "N7"), ("N7", "N1"), ("N7", "N6"), ("N1", "N3")]:
        try:
            plan = run(name, net, src, dst, capacity_mah=capacity)
        except NoFeasiblePath:
            continue
        for u, v in zip(plan.path, plan.path[1:]):
            assert net.energy_mah(u, v, 0.06, 0.0) <= capacity


def test_disconnected_destination_is_unreachable(settings):
    measurements = load_measurements(DATASET, settings.drone)
    sparse = replace(settings.network, random_radius_m=0.7)
    net = build_network("random:30:1", settings.drone, measurements, sparse)
    components = list(nx.weakly_connected_components(net.graph))
    assert len(components) > 1
    a = min(components[0])
    b = min(components[1])
    for name in PLANNER_MODULES:
        with pytest.raises(NoFeasiblePath):
            run(name, net, a, b)


def test_unknown_planner_and_oversized_brute_force_are_config_errors(networks):
    with pytest.raises(ConfigError, match="planner 'greedy' is unknown"):
        planner("greedy")
    with pytest.raises(ConfigError, match="limited to 12 nodes without pruning"):
        run("brute-force", networks["cbd36"], "N1", "N2", prune=False)

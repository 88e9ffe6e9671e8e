"""The pad-aware planner: A* when nothing is reserved, the brute-force optimum around reservations."""

from __future__ import annotations

import doctest
import itertools
import math
import random

import networkx as nx
import pytest

from epds.definitions import Node
from epds.network import SkywayNetwork, build_network, load_measurements
from epds.planning import NoFeasiblePath, Problem, astar, pad_aware
from epds.simulation import load_settings

DATASET = "data/sample_dataset"
SPEED = 0.06


@pytest.fixture(scope="module")
def cbd7():
    settings = load_settings()
    return build_network("cbd7", settings.drone, load_measurements(DATASET, settings.drone), settings.network)


def plan(name, network, src, dst, speed=SPEED, rate=None, **extra):
    module = pad_aware if name == "pad-aware" else astar
    return module.plan(network, src, dst, speed=speed, payload_g=0.0,
                       recharge_rate=network.drone.recharge_rate_mah_per_s if rate is None else rate, **extra)


def pairs(network):
    return [(a, b) for a in network.nodes for b in network.nodes if a != b]


def held(node, pad_count, *stays):
    """A station whose pads hold ``stays``: (pad, start, end or None) each."""
    station = Node(node, pad_count)
    for drone, (pad, start, end) in enumerate(stays):
        station, _ = station.reserve(1000 + drone, start, end, pad=pad)
    return station


# -- brute force: every simple path, every pad, each landing as early as that pad allows ------

def earliest_on_pad(timeline, arrival_s, stay_s):
    """The earliest t >= arrival_s with [t, t + stay_s) clear of every interval on the pad:
    the arrival itself or the end of some interval, whichever is first clear."""
    for t in sorted({arrival_s} | {i.end_s for i in timeline if i.end_s is not None and i.end_s > arrival_s}):
        if not any(overlaps(i, t, stay_s) for i in timeline):
            return t
    return math.inf


def overlaps(interval, start_s, stay_s):
    end = math.inf if interval.end_s is None else interval.end_s
    return start_s < end and interval.start_s < start_s + stay_s


def brute_force_total(network, src, dst, nodes, depart_s, rate, recharge_at_destination=True):
    graph = segment_graph(network, rate)
    return min((path_total(network, graph, path, nodes, depart_s, recharge_at_destination)
                for path in nx.all_simple_paths(graph, src, dst)), default=math.inf)


def path_total(network, graph, path, nodes, depart_s, recharge_at_destination=True):
    """The soonest landing at the end of ``path`` after ``depart_s`` over every choice of pads."""
    best = math.inf
    stations = [nodes.get(v, Node(v, network.pad_count(v))) for v in path[1:]]
    for pads in itertools.product(*(range(s.pad_count) for s in stations)):
        t = depart_s
        for (u, v), station, pad in zip(itertools.pairwise(path), stations, pads):
            last = v == path[-1]
            stay = graph.edges[u, v]["stay"] if not last or recharge_at_destination else 0.0
            t = earliest_on_pad(station.status[pad], t + graph.edges[u, v]["flight"], stay)
            if not last:
                t += stay
        best = min(best, t - depart_s)
    return best


def segment_graph(network, rate):
    problem = Problem(network, "N1", "N6", speed=SPEED, recharge_rate=rate, payload_g=0.0, capacity_mah=None,
                      wait_at=None)
    graph = nx.DiGraph()
    for u, v, flight, energy in problem.edges():
        graph.add_edge(u, v, flight=flight, stay=problem.recharge_s(energy))
    return graph


def random_stations(network, rng, horizon_s):
    """Every node's pads with a few random stays, now and then one of unknown end last."""
    nodes = {}
    for name in network.nodes:
        stays = []
        for pad in range(network.pad_count(name)):
            t = rng.uniform(-0.2, 0.3) * horizon_s
            for _ in range(rng.randint(0, 3)):
                start = t + rng.uniform(0.0, 0.3) * horizon_s
                if rng.random() < 0.15:
                    stays.append((pad, start, None))
                    break
                t = start + rng.uniform(0.05, 0.4) * horizon_s
                stays.append((pad, start, t))
        nodes[name] = held(name, network.pad_count(name), *stays)
    return nodes


def assert_lands_only_in_gaps(result, nodes):
    for stop in result.stops:
        if stop.node not in nodes:
            continue
        for interval in nodes[stop.node].status[stop.pad]:
            assert not interval.covers(stop.landing_s), (stop, interval)
            assert not overlaps(interval, stop.landing_s, stop.stay_s), (stop, interval)
            if interval.end_s is None:
                assert stop.landing_s + stop.stay_s <= interval.start_s, (stop, interval)


# -- with nothing reserved it is A* ---------------------------------------------------------

def test_with_no_reservations_it_returns_astars_path_and_time(cbd7):
    idle = {n: Node(n, cbd7.pad_count(n)) for n in cbd7.nodes}
    for src, dst in pairs(cbd7):
        expected = plan("astar", cbd7, src, dst)
        for extra in ({}, {"nodes": idle, "depart_s": 1234.5}):
            ours = plan("pad-aware", cbd7, src, dst, **extra)
            assert (ours.path, ours.total_s, ours.flight_s, ours.recharge_s, ours.wait_s) == \
                   (expected.path, expected.total_s, expected.flight_s, expected.recharge_s, expected.wait_s)
            assert [s.node for s in ours.stops] == list(ours.path[1:])
            assert all(s.pad == 0 and s.wait_s == 0.0 for s in ours.stops)


def test_wait_at_delays_arrivals_as_in_astar(cbd7):
    def wait_at(node, arrival):
        return (math.ceil(arrival / 40.0) * 40.0 - arrival) if node == "N2" else 0.0

    for src, dst in pairs(cbd7):
        expected = plan("astar", cbd7, src, dst, wait_at=wait_at)
        ours = plan("pad-aware", cbd7, src, dst, wait_at=wait_at)
        assert (ours.path, ours.total_s, ours.wait_s) == (expected.path, expected.total_s, expected.wait_s)


# -- around reservations it is the brute-force optimum ----------------------------------------

@pytest.mark.parametrize("seed", range(6))
def test_around_random_reservations_it_is_the_brute_force_optimum(cbd7, seed):
    rng = random.Random(seed)
    rate = cbd7.drone.recharge_rate_mah_per_s
    for src, dst in pairs(cbd7):
        horizon = 2.0 * plan("astar", cbd7, src, dst).total_s
        nodes = random_stations(cbd7, rng, horizon)
        depart = rng.uniform(0.0, 0.2) * horizon
        at_destination = rng.random() < 0.8
        exact = brute_force_total(cbd7, src, dst, nodes, depart, rate, at_destination)
        if math.isinf(exact):
            with pytest.raises(NoFeasiblePath):
                plan("pad-aware", cbd7, src, dst, nodes=nodes, depart_s=depart,
                     recharge_at_destination=at_destination)
            continue
        ours = plan("pad-aware", cbd7, src, dst, nodes=nodes, depart_s=depart, recharge_at_destination=at_destination)
        assert math.isclose(ours.total_s, exact, rel_tol=1e-12, abs_tol=1e-6), (src, dst, seed)
        assert math.isclose(ours.total_s, ours.flight_s + ours.recharge_s + ours.wait_s, abs_tol=1e-6)
        assert math.isclose(ours.stops[-1].landing_s - depart, ours.total_s, abs_tol=1e-6)
        assert_lands_only_in_gaps(ours, nodes)
        walked = pad_aware.PadProblem(cbd7, src, dst, speed=SPEED, recharge_rate=rate, payload_g=0.0,
                                      capacity_mah=None, wait_at=None, depart_s=depart, nodes=nodes,
                                      recharge_at_destination=at_destination, promised={}).walk(list(ours.path))
        assert list(ours.stops) == walked


@pytest.mark.parametrize("seed", range(3))
def test_a_path_kept_from_before_is_kept_only_where_it_is_a_fastest_one(cbd7, seed):
    """Offered every simple path as the one the drone already has, around random reservations,
    the plan is always the brute-force optimum; it keeps the offered path without settling a
    state exactly when that path lands no later than the free time to go, and then its stops
    are those the path's own walk gives."""
    rng = random.Random(seed)
    rate = cbd7.drone.recharge_rate_mah_per_s
    graph = segment_graph(cbd7, rate)
    kept = searched = 0
    for src, dst in pairs(cbd7):
        free = plan("pad-aware", cbd7, src, dst).total_s
        nodes = random_stations(cbd7, rng, 2.0 * free) if rng.random() < 0.7 else {}
        exact = brute_force_total(cbd7, src, dst, nodes, 0.0, rate)
        if math.isinf(exact):
            continue
        for path in nx.all_simple_paths(graph, src, dst):
            ours = plan("pad-aware", cbd7, src, dst, nodes=nodes, incumbent=tuple(path))
            assert math.isclose(ours.total_s, exact, rel_tol=1e-12, abs_tol=1e-6), (src, dst, path)
            meets = path_total(cbd7, graph, path, nodes, 0.0) <= free + pad_aware.BOUND_TOLERANCE_S
            assert (ours.expanded == 0) == meets, (src, dst, path)
            if meets:
                kept += 1
                assert ours.path == tuple(path)
            else:
                searched += 1
    assert kept > 0 and searched > 0


def test_a_stay_of_unknown_end_is_never_landed_on_after_its_start(cbd7):
    """N2 and N5 carry A*'s N1 -> N6 path; one pad of each is held from early on for good."""
    first = plan("astar", cbd7, "N1", "N6")
    nodes = {"N2": held("N2", 2, (0, 50.0, None)), "N5": held("N5", 2, (1, 100.0, None))}
    ours = plan("pad-aware", cbd7, "N1", "N6", nodes=nodes)
    assert_lands_only_in_gaps(ours, nodes)
    assert {(s.node, s.pad) for s in ours.stops} & {("N2", 0), ("N5", 1)} == set()
    assert ours.total_s == first.total_s


# -- hand-made cases ---------------------------------------------------------------------------

def diamond(cbd7, pads_at_b=1):
    """A -> B -> D (20 m) or A -> C -> D (2 x 11.18 m), 10 mAh a segment: at 1 m/s and 1 mAh/s
    every flight takes its length in seconds and every stay 10 s."""
    graph = nx.DiGraph()
    for name, xy, pads in (("A", (0, 0), 1), ("B", (10, 0), pads_at_b), ("C", (10, 5), 1), ("D", (20, 0), 1)):
        graph.add_node(name, position=(*xy, 1.0), pad_count=pads)
    for u, v in (("A", "B"), ("B", "D"), ("A", "C"), ("C", "D")):
        length = math.dist(graph.nodes[u]["position"], graph.nodes[v]["position"])
        graph.add_edge(u, v, length_m=length, fixed_s=0.0, energy_ref_mah=10.0, flight_ref_s=length)
    return SkywayNetwork("diamond", graph, cbd7.drone, cbd7.measurements)


def test_it_goes_round_a_station_whose_pad_is_held(cbd7):
    net = diamond(cbd7)
    assert plan("astar", net, "A", "D", speed=1.0, rate=1.0).path == ("A", "B", "D")
    nodes = {"B": held("B", 1, (0, 5.0, 100.0))}
    ours = plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, nodes=nodes)
    assert ours.path == ("A", "C", "D")
    assert math.isclose(ours.total_s, 2 * math.hypot(10, 5) + 10.0)
    assert ours.wait_s == 0.0


def test_it_passes_no_station_it_is_told_to_avoid(cbd7):
    """A drone planned again at a station passes none it has been through: round C, even with
    B free."""
    net = diamond(cbd7)
    ours = plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, avoid=frozenset({"B"}))
    assert ours.path == ("A", "C", "D")
    with pytest.raises(NoFeasiblePath):
        plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, avoid=frozenset({"B", "C"}))


def test_it_waits_on_the_ground_when_waiting_beats_the_detour(cbd7):
    """Held until 11 s, B is worth 1 s on the ground at A (31 s in all); held until 15 s it is
    not (35 s against 32.36 s round C)."""
    net = diamond(cbd7)
    ours = plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, nodes={"B": held("B", 1, (0, 5.0, 11.0))})
    assert ours.path == ("A", "B", "D")
    assert [(s.node, s.landing_s, s.wait_s) for s in ours.stops] == [("B", 11.0, 1.0), ("D", 31.0, 0.0)]
    assert ours.total_s == 31.0 and ours.wait_s == 1.0
    assert plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0,
                nodes={"B": held("B", 1, (0, 5.0, 15.0))}).path == ("A", "C", "D")


def test_it_lands_on_the_second_pad_when_the_first_is_held(cbd7):
    net = diamond(cbd7, pads_at_b=2)
    ours = plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, nodes={"B": held("B", 2, (0, 5.0, 100.0))})
    assert ours.path == ("A", "B", "D")
    assert [(s.node, s.pad, s.landing_s) for s in ours.stops] == [("B", 1, 10.0), ("D", 0, 30.0)]
    assert ours.total_s == 30.0


def test_a_gap_too_short_for_the_stay_is_not_used(cbd7):
    """B's pad is free over [10, 15): the drone lands then but would stay 10 s, so it waits
    for 40 s or goes round C, whichever is sooner (round C)."""
    net = diamond(cbd7)
    nodes = {"B": held("B", 1, (0, 0.0, 10.0), (0, 15.0, 40.0))}
    assert plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, nodes=nodes).path == ("A", "C", "D")


def test_the_destinations_stay_needs_a_free_pad_unless_there_is_no_recharge_there(cbd7):
    net = diamond(cbd7)
    nodes = {"D": held("D", 1, (0, 35.0, 60.0))}
    staying = plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, nodes=nodes)
    assert staying.path == ("A", "B", "D") and staying.total_s == 60.0
    leaving = plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, nodes=nodes, recharge_at_destination=False)
    assert leaving.total_s == 30.0 and leaving.stops[-1].stay_s == 0.0


def test_no_pad_ever_free_means_no_feasible_path(cbd7):
    net = diamond(cbd7)
    with pytest.raises(NoFeasiblePath, match="no path from A to D"):
        plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0, nodes={"D": held("D", 1, (0, 0.0, None))})
    with pytest.raises(NoFeasiblePath):
        plan("pad-aware", net, "A", "D", speed=1.0, rate=1.0,
             nodes={"B": held("B", 1, (0, 0.0, None)), "C": held("C", 1, (0, 0.0, None))})
    with pytest.raises(NoFeasiblePath, match="within one battery charge"):
        plan("pad-aware", cbd7, "N1", "N6", capacity_mah=1.0)


def test_the_module_examples_run():
    result = doctest.testmod(pad_aware, raise_on_error=False)
    assert result.attempted > 0 and result.failed == 0

"""Pad disciplines: which pending request a node grants first, on cases with known answers.

The hand-made case is one-pad N1 held by an occupant that lands at 20 s and stays 200 s (free
at 220 s); A asks at 1 s with a 30 s flight and a 100 s stay, B at 2 s with a 20 s flight
and a 50 s stay. FCFS grants A at once (take-off 190 s, so that it lands at 220 s) and B
after A's stay (take-off 320 - 20 = 300 s). Shortest-stay holds A's grant until it falls
due at 190 s, when both would land at 220 s: B's shorter stay goes first (take-off 200 s),
then A after it (270 - 30 = 240 s). Bounded-wait lets B overtake only if A's wait, 239 s
instead of its FCFS estimate 189 s, stays within the factor: 239 / 189 = 1.26.
"""

from __future__ import annotations

import pytest

from epds.composition import (
    APPROACHES,
    EVERY_APPROACH,
    PLANNERS,
    PRIORITY_APPROACHES,
    Approach,
    ControlCenter,
    Discipline,
    Regime,
    approach,
    initial_composition,
)
from epds.composition.approaches import ONLINE_APPROACHES, describe_approaches
from epds.core.errors import ConfigError
from epds.replay import ReplayBackend
from epds.simulation import DELIVERED, load_run, load_settings, run_requests
from epds.simulation.scheduler import Scheduler


@pytest.fixture(scope="module")
def cbd7():
    return load_run("cbd7", load_settings())


def test_every_existing_name_keeps_first_come_first_served():
    assert Approach("astar", Regime.ORACLE).discipline is Discipline.FCFS
    assert all(approach(name).discipline is Discipline.FCFS for name in APPROACHES)
    assert approach("epds") == Approach("epds", Regime.PREDICTED, Discipline.FCFS)


def test_planner_regime_discipline_names_parse_and_a_bad_discipline_is_refused_with_the_list():
    assert approach("astar/oracle/shortest-stay") == Approach("astar", Regime.ORACLE, Discipline.SHORTEST_STAY)
    assert approach("epds/predicted/bounded-wait") == Approach("epds", Regime.PREDICTED, Discipline.BOUNDED_WAIT)
    assert len(PRIORITY_APPROACHES) == len(PLANNERS) * len(Regime) * (len(Discipline) - 1)
    assert set(EVERY_APPROACH) == set(APPROACHES) | set(PRIORITY_APPROACHES) | set(ONLINE_APPROACHES)
    assert "shortest-stay, bounded-wait" in describe_approaches()
    with pytest.raises(ConfigError, match="a discipline of shortest-stay, bounded-wait"):
        approach("astar/oracle/lifo")


def hand_made(network, discipline, factor=None):
    """The module's case: the take-offs granted at N1, by drone (1 is A, 2 is B)."""
    center = ControlCenter(network, Regime.ORACLE, discipline, factor)
    takeoffs, wakes = {}, []
    for drone, flight, stay in ((0, 20.0, 200.0), (1, 30.0, 100.0), (2, 20.0, 50.0)):
        changes = center.request(drone, "N1", ready_s=float(drone), priority_s=float(drone), rank=drone,
                                 flight_s=flight, now_s=float(drone), stay_s=stay)
        takeoffs.update(changes.takeoffs)
        wakes += changes.wakes.values()
    while wakes:
        changes = center.wake(wakes.pop(0))
        takeoffs.update(changes.takeoffs)
        wakes += changes.wakes.values()
    return takeoffs, [g.drone for g in center.grants]


def test_shortest_stay_serves_a_later_shorter_stay_first_and_fcfs_does_not(cbd7):
    _, network = cbd7
    assert network.pad_count("N1") == 1
    assert hand_made(network, Discipline.FCFS) == ({0: 0.0, 1: 190.0, 2: 300.0}, [0, 1, 2])
    assert hand_made(network, Discipline.SHORTEST_STAY) == ({0: 0.0, 2: 200.0, 1: 240.0}, [0, 2, 1])


@pytest.mark.parametrize(("factor", "order"), [(1.0, [0, 1, 2]), (1.26, [0, 1, 2]), (1.27, [0, 2, 1]), (2.0, [0, 2, 1])])
def test_bounded_wait_lets_a_shorter_stay_overtake_only_within_the_factor(cbd7, factor, order):
    _, network = cbd7
    _, granted = hand_made(network, Discipline.BOUNDED_WAIT, factor)
    assert granted == order


def fly(settings, network, drones, regime, discipline):
    requests = run_requests(network, settings, drones)
    initial = initial_composition(requests, network, "astar", speed=settings.speed_mps, drone=settings.drone)
    backend = ReplayBackend(network, speed_mps=settings.speed_mps, seed=settings.seed)
    run = Scheduler(network, settings, regime, backend, None, initial, discipline=discipline)
    run.run()
    assert all(d.status == DELIVERED for d in run.drones.values())
    return run


@pytest.mark.parametrize("factor", [1.0, 2.0])
def test_bounded_wait_keeps_every_take_off_within_the_factor_of_its_fcfs_estimate(cbd7, factor):
    """With every flight and stay known (the oracle on the replay), no request waits more than
    the factor times its FCFS estimate. At 1 no request is overtaken here (every overtaking
    would delay someone past FCFS); at 2 some are."""
    settings, network = cbd7
    overtaken = 0
    for seed in range(4):
        run_settings = settings.with_values(seed=seed, bounded_wait_factor=factor)
        for drones in (10, 30):
            run = fly(run_settings, network, drones, Regime.ORACLE, Discipline.BOUNDED_WAIT)
            legs = [(d.id, leg) for d in run.drones.values() for leg in d.legs]
            assert len(run.center.deadlines) == len(legs)
            for drone, leg in legs:
                assert leg.takeoff_s <= run.center.deadlines[drone, leg.dst] + 1e-9
                assert leg.hover_s == 0.0
            by_node: dict[str, list] = {}
            for grant in run.center.grants:
                by_node.setdefault(grant.node, []).append(grant.priority_s)
            overtaken += sum(a > b for order in by_node.values() for a, b in zip(order, order[1:]))
    assert (overtaken > 0) == (factor > 1.0)


def test_fcfs_never_holds_a_grant_and_grants_in_arrival_order(cbd7):
    settings, network = cbd7
    run = fly(settings, network, 30, Regime.ORACLE, Discipline.FCFS)
    assert not run.center.deadlines
    by_node: dict[str, list] = {}
    for grant in run.center.grants:
        by_node.setdefault(grant.node, []).append((grant.priority_s, grant.granted_s))
    for order in by_node.values():
        assert order == sorted(order) and all(p == g for p, g in order)

"""The pad-aware planner as an approach on the replay: A* where nothing contends, no hover
where every stay is known, never two drones on a pad, and a detour where it is faster."""

from __future__ import annotations

from dataclasses import replace

import pytest

from epds.composition import ALIASES, APPROACHES, PLANNERS, ControlCenter, Discipline, Regime, approach
from epds.definitions import ER
from epds.planning import NoFeasiblePath
from epds.planning.pad_aware import plan
from epds.simulation import dispatch_requests, load_run, load_settings, run_requests, simulate
from pad_checks import assert_no_pad_held_twice


@pytest.fixture(scope="module")
def cbd7():
    return load_run("cbd7", load_settings())


def flown(result):
    """What a run did, request by request: everything but its wall time."""
    return result.outcomes, result.grants


@pytest.mark.parametrize("regime", list(Regime))
def test_with_no_contention_pad_aware_flies_exactly_as_astar(cbd7, regime):
    settings, network = cbd7
    apart = replace(settings, release_interval_s=5000.0)
    for seed in range(3):
        requests = dispatch_requests(network, 6, seed=seed, payload_min_g=settings.payload_min_g,
                                     payload_max_g=settings.payload_max_g, release_interval_s=apart.release_interval_s)
        alone = [requests[0]]
        for batch in (requests, alone):
            astar = simulate(network, batch, approach_name=f"astar/{regime}", settings=replace(apart, seed=seed))
            aware = simulate(network, batch, approach_name=f"pad-aware/{regime}", settings=replace(apart, seed=seed))
            assert flown(aware) == flown(astar)


@pytest.mark.parametrize("drones", [10, 30, 50])
def test_with_every_stay_known_no_drone_hovers_and_no_pad_holds_two(cbd7, drones):
    settings, network = cbd7
    for seed in range(10):
        seeded = replace(settings, seed=seed)
        result = simulate(network, run_requests(network, seeded, drones), approach_name="pad-aware/oracle",
                          settings=seeded)
        assert result.summary["delivered"] == drones
        assert all(o.hover_s == 0.0 for o in result.outcomes)
        assert_no_pad_held_twice(result)


@pytest.mark.parametrize("regime", [Regime.LANDING_REPORT, Regime.PREDICTED, Regime.PAD_FREE])
def test_no_pad_holds_two_drones_under_the_other_regimes(cbd7, regime):
    settings, network = cbd7
    for seed in range(3):
        seeded = replace(settings, seed=seed)
        result = simulate(network, run_requests(network, seeded, 30), approach_name=f"pad-aware/{regime}",
                          settings=seeded)
        assert result.summary["delivered"] == 30
        assert_no_pad_held_twice(result)


@pytest.mark.parametrize("regime", [Regime.ORACLE, Regime.LANDING_REPORT])
def test_a_drone_detours_around_a_station_whose_pads_are_taken(cbd7, regime):
    """Two deliveries to N2 take both its pads just before N1 -> N6 is released: A* waits for
    them on its path through N2, the pad-aware plan goes by N4 and never waits."""
    settings, network = cbd7
    requests = [ER(0, "N3", "N2", 0.0), ER(1, "N4", "N2", 0.0), ER(2, "N1", "N6", 0.0, release_s=1.0)]
    astar = simulate(network, requests, approach_name=f"astar/{regime}", settings=settings).outcomes[2]
    aware = simulate(network, requests, approach_name=f"pad-aware/{regime}", settings=settings).outcomes[2]
    assert astar.path == ("N1", "N2", "N5", "N6") and astar.ground_wait_s > 0
    assert aware.path == ("N1", "N4", "N5", "N6")
    assert aware.ground_wait_s == 0.0 and aware.hover_s == 0.0
    assert aware.delivery_s == pytest.approx(aware.flight_s + aware.charging_s, abs=1e-9)
    assert aware.delivery_s < astar.delivery_s


@pytest.mark.parametrize("regime", [Regime.ORACLE, Regime.LANDING_REPORT])
def test_a_short_stay_lands_in_the_gap_before_a_later_reservation(cbd7, regime):
    """N1 -> N6 reserves N6's one pad at 279.9 s once it lands at N5 (145.7 s), ready after its
    recharge there. N5 -> N6, released at 150 s, lands at 165.7 s and stays 107.1 s, clear of
    it: A* queues it after the reservation, the pad-aware plan flies it into the gap, and the
    first delivery is flown exactly as before."""
    settings, network = cbd7
    requests = [ER(0, "N1", "N6", 0.0), ER(1, "N5", "N6", 0.0, release_s=150.0)]
    astar = simulate(network, requests, approach_name=f"astar/{regime}", settings=settings).outcomes
    flown = simulate(network, requests, approach_name=f"pad-aware/{regime}", settings=settings)
    aware = flown.outcomes
    assert [(g.drone, g.node) for g in flown.grants if g.gap] == [(1, "N6")]
    assert aware[0] == astar[0]
    assert astar[1].legs[0].landing_s == pytest.approx(astar[0].legs[-1].leave_s, abs=1e-9)
    short, later = aware[1].legs[0], aware[0].legs[-1]
    assert (short.dst, short.pad) == (later.dst, later.pad)
    assert aware[1].ground_wait_s == 0.0 and aware[1].hover_s == 0.0
    assert short.landing_s == pytest.approx(150.0 + short.flight_s, abs=1e-9)
    assert short.leave_s <= later.landing_s


def test_a_plan_expects_an_unknown_stay_to_last_as_planned_and_sees_the_queue_behind_it(cbd7):
    """Under the landing report the control center holds N1's one pad for ever from drone 1's
    landing (its stay is unknown until it lands) and drone 2's request nowhere (it waits for
    that end): a plan read from those timelines finds no way to land at N1 at all. The
    stations a plan expects give drone 1 its planned 100 s and drone 2 its 50 s after it, so
    a third drone plans its landing for when both have left."""
    settings, network = cbd7
    center = ControlCenter(network, Regime.LANDING_REPORT)
    assert network.pad_count("N1") == 1
    center.request(1, "N1", ready_s=0.0, priority_s=0.0, rank=0, flight_s=20.0, now_s=0.0, planned_stay_s=100.0)
    center.took_off(1)
    center.request(2, "N1", ready_s=1.0, priority_s=1.0, rank=0, flight_s=10.0, now_s=1.0, planned_stay_s=50.0)
    assert [(i.drone, i.end_s) for i in center.nodes["N1"].status[0]] == [(1, None)]
    expected = center.expected["N1"]
    assert [(i.drone, i.start_s, i.end_s) for i in expected.status[0]] == [(1, 20.0, 120.0), (2, 120.0, 170.0)]
    rate = network.drone.recharge_rate_mah_per_s
    third = {"speed": settings.speed_mps, "recharge_rate": rate, "payload_g": 0.0, "depart_s": 2.0}
    with pytest.raises(NoFeasiblePath):
        plan(network, "N2", "N1", nodes=center.nodes, **third)
    landing = plan(network, "N2", "N1", nodes=center.expected, **third).stops[-1].landing_s
    assert landing == pytest.approx(170.0)
    center.landed(1, "N1", now_s=20.0, recharge_s=80.0)
    assert [(i.drone, i.start_s, i.end_s) for i in center.expected["N1"].status[0]] == [(1, 20.0, 100.0),
                                                                                         (2, 100.0, 150.0)]
    center.took_off(2)
    center.landed(2, "N1", now_s=100.0, recharge_s=40.0)
    assert center.expected["N1"] is center.nodes["N1"]


@pytest.mark.parametrize("approach_name", ["pad-aware", "pad-aware-promised", "pad-aware/oracle"])
def test_a_drone_off_its_plan_is_planned_again_at_the_station_and_keeps_its_way_there(cbd7, approach_name,
                                                                                      monkeypatch):
    """Under contention flights and stays differ from the plans: drones are planned again at
    stations (more plans than requests), and each flown path is still one path from its
    source, through no node twice, whose legs follow on one another."""
    from epds.simulation.scheduler import Scheduler

    settings, network = cbd7
    replans = []
    finish = Scheduler.finish
    monkeypatch.setattr(Scheduler, "finish", lambda run: (replans.append(run.replans), finish(run)))
    for seed in range(3):
        seeded = replace(settings, seed=seed)
        result = simulate(network, run_requests(network, seeded, 30), approach_name=approach_name, settings=seeded)
        assert result.summary["delivered"] == 30
        assert replans[-1] > 30
        for outcome in result.outcomes:
            assert len(set(outcome.path)) == len(outcome.path)
            assert outcome.path[0] == outcome.request.source and outcome.path[-1] == outcome.request.destination
            assert [(leg.src, leg.dst) for leg in outcome.legs] == list(zip(outcome.path, outcome.path[1:]))
        assert_no_pad_held_twice(result)


def test_the_existing_names_keep_their_meaning():
    assert PLANNERS[:6] == ("astar", "dijkstra", "bellman-ford", "brute-force", "epds", "pad-aware")
    assert approach("epds").planner == "epds" and approach("epds").regime is Regime.PREDICTED
    for name in ("astar", "dijkstra", "bellman-ford", "brute-force", "pad-aware"):
        assert ALIASES[name] == approach(f"{name}/landing-report")
    assert approach("pad-aware/oracle/shortest-stay").discipline is Discipline.SHORTEST_STAY
    assert all(APPROACHES[f"{p}/{r}"].planner == p for p in PLANNERS for r in Regime)

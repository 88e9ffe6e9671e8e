"""The pad-aware planner around promised stays: exact around the union of both timelines, and
pad-aware itself when nothing is promised."""

from __future__ import annotations

import doctest
import math
import random
from dataclasses import dataclass

import pytest
from test_pad_aware import brute_force_total, cbd7, earliest_on_pad, pairs, plan, random_stations  # noqa: F401

from epds.definitions import Node, ReservationError
from epds.planning import NoFeasiblePath, pad_aware, pad_promised
from epds.simulation import run_simulation


@dataclass(frozen=True)
class Union:
    """A station whose pads hold the stays of two nodes at once (the brute force's view)."""

    pad_count: int
    status: tuple


def union(*stations: Node | None) -> Union:
    present = [s for s in stations if s is not None]
    return Union(present[0].pad_count, tuple(sum((s.status[p] for s in present), ())
                                             for p in range(present[0].pad_count)))


def split(nodes: dict[str, Node], rng: random.Random) -> tuple[dict[str, Node], dict[str, Node]]:
    """Each node's stays dealt at random to the control center's timelines or to the promises
    (a stay of unknown end stays with the control center, as only its stays can be)."""
    real, promised = {}, {}
    for name, station in nodes.items():
        a, b = Node(name, station.pad_count), Node(name, station.pad_count)
        for pad, timeline in enumerate(station.status):
            for interval in timeline:
                if interval.end_s is None or rng.random() < 0.5:
                    a, _ = a.reserve(interval.drone, interval.start_s, interval.end_s, pad=pad)
                else:
                    b, _ = b.reserve(interval.drone, interval.start_s, interval.end_s, pad=pad)
        real[name] = a
        if rng.random() < 0.8:
            promised[name] = b
    return real, promised


@pytest.mark.parametrize("seed", range(20))
def test_earliest_slot_around_promises_is_the_earliest_over_both_timelines(seed):
    rng = random.Random(seed)
    for _ in range(50):
        pads = rng.randint(1, 3)
        real, promised = Node("X", pads), Node("X", pads)
        for pad in range(pads):
            for which in (0, 1):
                t = rng.uniform(0, 50)
                for drone in range(rng.randint(0, 4)):
                    start = t + rng.uniform(0, 30)
                    t = start + rng.uniform(0, 40)
                    station = real if which == 0 else promised
                    try:
                        station, _ = station.reserve(100 * which + 10 * pad + drone, start, t, pad=pad)
                    except ReservationError:
                        continue
                    real, promised = (station, promised) if which == 0 else (real, station)
        after, stay = rng.uniform(0, 120), rng.choice([0.0, rng.uniform(0, 30)])
        merged = union(real, promised)
        expected = min((earliest_on_pad(merged.status[p], after, stay), p) for p in range(pads))
        pad, start = real.earliest_slot(after, stay, also=promised)
        assert (start, pad) == expected


@pytest.mark.parametrize("seed", range(4))
def test_around_promised_stays_it_is_the_brute_force_optimum(cbd7, seed):  # noqa: F811
    rng = random.Random(seed)
    rate = cbd7.drone.recharge_rate_mah_per_s
    for src, dst in pairs(cbd7):
        horizon = 2.0 * plan("astar", cbd7, src, dst).total_s
        real, promised = split(random_stations(cbd7, rng, horizon), rng)
        merged = {n: union(real.get(n), promised.get(n)) for n in real}
        depart = rng.uniform(0.0, 0.2) * horizon
        exact = brute_force_total(cbd7, src, dst, merged, depart, rate)
        if math.isinf(exact):
            with pytest.raises(NoFeasiblePath):
                pad_aware.plan(cbd7, src, dst, speed=0.06, recharge_rate=rate, payload_g=0.0, nodes=real,
                               promised=promised, depart_s=depart)
            continue
        ours = pad_aware.plan(cbd7, src, dst, speed=0.06, recharge_rate=rate, payload_g=0.0, nodes=real,
                              promised=promised, depart_s=depart)
        assert math.isclose(ours.total_s, exact, rel_tol=1e-12, abs_tol=1e-6), (src, dst, seed)
        for stop in ours.stops:
            for interval in merged[stop.node].status[stop.pad]:
                end = math.inf if interval.end_s is None else interval.end_s
                assert not (stop.landing_s < end and interval.start_s < stop.landing_s + stop.stay_s)


def test_with_nothing_promised_it_is_pad_aware_and_promises_its_later_stops(cbd7):  # noqa: F811
    rng = random.Random(7)
    rate = cbd7.drone.recharge_rate_mah_per_s
    for src, dst in pairs(cbd7):
        nodes = random_stations(cbd7, rng, 2.0 * plan("astar", cbd7, src, dst).total_s)
        promised = pad_promised.PromisedStays(cbd7)
        try:
            expected = pad_aware.plan(cbd7, src, dst, speed=0.06, recharge_rate=rate, payload_g=0.0, nodes=nodes)
        except NoFeasiblePath:
            continue
        ours = pad_promised.plan(cbd7, src, dst, speed=0.06, recharge_rate=rate, payload_g=0.0, nodes=nodes,
                                 promised=promised)
        assert (ours.path, ours.stops, ours.total_s) == (expected.path, expected.stops, expected.total_s)
        held = sorted((n, p, i.start_s, i.end_s) for n, s in promised.nodes.items()
                      for p, line in enumerate(s.status) for i in line)
        assert held == sorted((s.node, s.pad, s.landing_s, s.landing_s + s.stay_s) for s in ours.stops[1:])


def test_a_plan_made_again_replaces_its_requests_promises_and_is_not_in_its_own_way(cbd7):  # noqa: F811
    """N1 -> N6 promises N5 and N6; planned again for the same request it finds the same
    plan (its own promises withdrawn, not planned around) and holds it once; another
    request's plan must go around it."""
    rate = cbd7.drone.recharge_rate_mah_per_s
    promised = pad_promised.PromisedStays(cbd7)
    ask = {"speed": 0.06, "recharge_rate": rate, "payload_g": 0.0, "promised": promised}
    first = pad_promised.plan(cbd7, "N1", "N6", owner=4, **ask)
    again = pad_promised.plan(cbd7, "N1", "N6", owner=4, **ask)
    assert (again.path, again.stops) == (first.path, first.stops)
    held = [(n, i.drone) for n, s in sorted(promised.nodes.items()) for line in s.status for i in line]
    assert held == [("N5", 4), ("N6", 4)]
    other = pad_promised.plan(cbd7, "N1", "N6", owner=5, **ask)
    assert other.stops[-1] != first.stops[-1]
    promised.withdraw(4)
    assert [i.drone for s in promised.nodes.values() for line in s.status for i in line] == [5, 5]


def test_stays_that_ended_before_the_clock_are_forgotten_and_no_later_plan_changes(cbd7):  # noqa: F811
    """Requests planned one after another, each departing later, with the ended promises
    forgotten at each departure: the plans are those made with every promise kept, and the
    promises left hold every one that had not ended (exactly those after a sweep), each still
    withdrawable."""
    rate = cbd7.drone.recharge_rate_mah_per_s
    ask = {"speed": 0.06, "recharge_rate": rate, "payload_g": 0.0}
    keeping, forgetting = pad_promised.PromisedStays(cbd7), pad_promised.PromisedStays(cbd7)
    rng = random.Random(3)
    requests = [(rng.choice(cbd7.nodes), rng.choice(cbd7.nodes), 40.0 * k) for k in range(60)]
    swept = False
    for owner, (src, dst, depart) in enumerate(requests):
        if src == dst:
            continue
        forgetting.forget_before(depart)
        every = {i for s in keeping.nodes.values() for line in s.status for i in line}
        remaining = {i for i in every if i.end_s is None or i.end_s >= depart}
        left = {i for s in forgetting.nodes.values() for line in s.status for i in line}
        assert remaining <= left <= every
        swept |= left == remaining != every
        kept = pad_promised.plan(cbd7, src, dst, depart_s=depart, promised=keeping, owner=owner, **ask)
        forgot = pad_promised.plan(cbd7, src, dst, depart_s=depart, promised=forgetting, owner=owner, **ask)
        assert (forgot.path, forgot.stops) == (kept.path, kept.stops)
    assert swept
    for owner in range(len(requests)):
        forgetting.withdraw(owner)
    assert not any(line for s in forgetting.nodes.values() for line in s.status)


@pytest.mark.parametrize("regime", ["landing-report", "oracle"])
def test_a_day_of_it_delivers_every_request(regime):
    summary = run_simulation(network="cbd7", drones=20, approach_name=f"pad-aware-promised/{regime}").summary
    assert summary["delivered"] == 20 and summary["failed"] == 0


def test_the_module_examples_run():
    result = doctest.testmod(pad_promised)
    assert result.attempted > 0 and result.failed == 0

"""``epds bench-planning`` times the timeline planners over a day in progress."""

from __future__ import annotations

import math

from test_pad_aware import assert_lands_only_in_gaps

from epds.planning import astar, pad_aware
from epds.planning.latency_bench import TIMELINE_TARGET_P99_MS, report_lines, run_planning_bench
from epds.simulation import load_run, load_settings
from epds.simulation.day_bench import DAY_S, day_in_progress


def test_the_day_in_progress_is_halfway_and_its_timelines_hold_reservations():
    settings, network = load_run("cbd7", load_settings())
    at_s, nodes = day_in_progress(network, settings, drones=10, requests=300)
    assert at_s == DAY_S / 2
    assert sum(len(line) for station in nodes.values() for line in station.status) > 0
    rate = settings.drone.recharge_rate_mah_per_s
    for src, dst in (("N1", "N6"), ("N3", "N7"), ("N7", "N1")):
        ours = pad_aware.plan(network, src, dst, speed=settings.speed_mps, recharge_rate=rate, payload_g=0.0,
                              depart_s=at_s, nodes=nodes)
        free = astar.plan(network, src, dst, speed=settings.speed_mps, recharge_rate=rate, payload_g=0.0)
        assert ours.total_s >= free.total_s - 1e-9
        assert math.isclose(ours.stops[-1].landing_s - at_s, ours.total_s, abs_tol=1e-6)
        assert_lands_only_in_gaps(ours, nodes)


def test_the_bench_times_the_timeline_planners_only_when_named():
    plain = run_planning_bench("cbd7", 5, 0, ("astar",))
    assert "timelines_at_s" not in plain
    timed = run_planning_bench("cbd7", 5, 0, ("astar", "pad-aware", "pad-aware-promised"), day_drones=10,
                               day_requests=100)
    assert timed["timelines_at_s"] == DAY_S / 2 and timed["timeline_target_p99_ms"] == TIMELINE_TARGET_P99_MS
    rows = {row["planner"]: row for row in timed["planners"]}
    assert rows["pad-aware"]["requests"] == rows["pad-aware-promised"]["requests"] == 5
    assert any("pad-aware-promised" in line for line in report_lines(timed))

"""The delivery simulation on replayed flights: its invariants, its fallbacks and its command."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hyp_settings
from hypothesis import strategies as st

from epds.backend import FlightBackend
from epds.replay import ReplayBackend
from epds.composition import APPROACHES, RecordedEnergyPredictor, Regime
from epds.core.errors import ConfigError
from epds.definitions import ER
from epds.network import build_network, load_measurements
from epds.cli import main as simulate_main
from epds.simulation.results import prediction_warning
from epds.simulation import (
    DELIVERED,
    FAILED,
    dispatch_requests,
    load_settings,
    mean_stop_recharge_s,
    simulate,
    with_stop_recharge,
)

DATASET = "data/sample_dataset"
REASONS = {"unreachable within battery range", "payload too heavy", "invalid request", "crash"}


@pytest.fixture(scope="module")
def settings():
    return load_settings()


@pytest.fixture(scope="module")
def measurements(settings):
    return load_measurements(DATASET, settings.drone)


@pytest.fixture(scope="module")
def networks(settings, measurements):
    return {name: build_network(name, settings.drone, measurements, settings.network) for name in ("cbd7", "cbd36")}


def check_invariants(result, requests, network, settings):
    outcomes = result.outcomes
    assert [o.request.id for o in outcomes] == [r.id for r in requests]
    for o in outcomes:
        assert o.status in (DELIVERED, FAILED)
        if o.status == FAILED:
            assert o.reason in REASONS and o.message
    stays: dict[tuple[str, int], list[tuple[float, float, int]]] = {}
    for o in outcomes:
        for leg in o.legs:
            assert leg.battery_at_takeoff_mah + 1e-9 >= leg.planned_energy_mah
            if math.isfinite(leg.landing_s):
                assert leg.battery_at_takeoff_mah + 1e-9 >= leg.energy_mah + leg.hover_energy_mah
                assert math.isclose(leg.arrival_s, leg.takeoff_s + leg.flight_s, abs_tol=1e-9)
                assert math.isclose(leg.landing_s, leg.arrival_s + leg.hover_s, abs_tol=1e-9)
                assert leg.takeoff_s >= leg.ready_s - 1e-9
                stays.setdefault((leg.dst, leg.pad), []).append((leg.landing_s, leg.leave_s, o.request.id))
        if o.status == DELIVERED:
            total = o.ground_wait_s + o.hover_s + o.flight_s + o.charging_s
            assert math.isclose(o.delivery_s, total, rel_tol=1e-9, abs_tol=1e-6)
            assert o.legs[-1].dst == o.request.destination and o.legs[0].src == o.request.source
    for node in network.nodes:
        edges = sorted((round(t, 9), +1 if kind == "in" else -1) for (n, _), items in stays.items() if n == node
                       for start, end, _ in items for t, kind in ((start, "in"), (end, "out")) if end > start)
        busy = peak = 0
        for _, step in sorted(edges, key=lambda e: (e[0], e[1])):
            busy += step
            peak = max(peak, busy)
        assert peak <= network.pad_count(node)
    for items in stays.values():
        items.sort()
        for (_, e1, _), (s2, _, _) in itertools.pairwise(items):
            assert e1 <= s2 + 1e-9
    grants: dict[str, list] = {}
    in_gaps = {(g.node, g.drone) for g in result.grants if g.gap}
    for grant in result.grants:
        if not grant.gap:
            grants.setdefault(grant.node, []).append(grant)
    for items in grants.values():
        arrivals = [g.priority_s for g in items]
        assert arrivals == sorted(arrivals)
    granted_order = {}
    for node, items in grants.items():
        for position, g in enumerate(items):
            granted_order[(node, g.drone)] = position
    for (node, pad), items in stays.items():
        landings = sorted((round(start, 9), granted_order[(node, drone)]) for start, _, drone in items
                          if (node, drone) not in in_gaps)
        assert [g for _, g in landings] == sorted(g for _, g in landings)
    for node in result.nodes.values():
        for timeline in node.status:
            for first, second in itertools.pairwise(timeline):
                assert first.end_s is not None and first.end_s <= second.start_s + 1e-9


@hyp_settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(["cbd7", "cbd36"]), drones=st.integers(1, 40), approach=st.sampled_from(sorted(APPROACHES)),
       seed=st.integers(0, 1000), time_scale=st.sampled_from([1.0, 20.0]), speed=st.sampled_from([0.02, 0.06, 0.1]),
       release=st.sampled_from([0.0, 4.0]), payload=st.sampled_from([0.0, 8.0]),
       at_destination=st.booleans())
def test_schedules_keep_every_invariant(settings, networks, name, drones, approach, seed, time_scale, speed, release,
                                        payload, at_destination):
    run_settings = replace(settings.with_values(seed=seed, charge_time_scale=time_scale, speed_mps=speed,
                                                release_interval_s=release, payload_max_g=payload),
                           recharge_at_destination=at_destination)
    network = networks[name]
    requests = dispatch_requests(network, drones, seed=seed, payload_max_g=payload, release_interval_s=release)
    result = simulate(network, requests, approach_name=approach, settings=run_settings)
    check_invariants(result, requests, network, run_settings)
    assert result.summary["delivered"] == drones


@pytest.mark.parametrize("name", ["cbd7", "cbd36"])
def test_one_drone_gets_the_no_congestion_delivery_time_with_every_approach(settings, networks, name):
    network = networks[name]
    for request in dispatch_requests(network, 6, seed=11):
        request = replace(request, id=0)
        times = {}
        for approach in sorted(APPROACHES):
            result = simulate(network, [request], approach_name=approach, settings=settings)
            (outcome,) = result.outcomes
            assert outcome.status == DELIVERED
            assert outcome.ground_wait_s == 0 and outcome.hover_s == 0
            expected = sum(leg.flight_s for leg in outcome.legs) + sum(leg.recharge_s for leg in outcome.legs[:-1])
            assert math.isclose(outcome.delivery_s, expected, rel_tol=1e-12)
            times.setdefault(outcome.path, set()).add(round(outcome.delivery_s, 9))
        assert all(len(values) == 1 for values in times.values())


def test_a_failed_prediction_falls_back_to_the_no_prediction_schedule(settings, networks):
    network = networks["cbd7"]
    requests = dispatch_requests(network, 30, seed=5)
    backend = ReplayBackend(network, speed_mps=settings.speed_mps, seed=settings.seed)
    failing = RecordedEnergyPredictor(backend, failure_rate=1.0)
    predicted = simulate(network, requests, approach_name="epds", settings=settings, backend=backend,
                         predictor=failing)
    plain = simulate(network, requests, approach_name="epds", settings=settings,
                     regime=Regime.LANDING_REPORT)
    assert predicted.summary["failed_predictions"] == predicted.summary["predictions"] > 0
    assert [o.delivery_s for o in predicted.outcomes] == [o.delivery_s for o in plain.outcomes]
    assert [o.legs for o in predicted.outcomes] == [o.legs for o in plain.outcomes]


def test_a_run_whose_every_prediction_failed_says_so(settings, networks):
    network = networks["cbd7"]
    requests = dispatch_requests(network, 6, seed=5)
    backend = ReplayBackend(network, speed_mps=settings.speed_mps, seed=settings.seed)
    failing = simulate(network, requests, approach_name="epds", settings=settings, backend=backend,
                       predictor=RecordedEnergyPredictor(backend, failure_rate=1.0))
    working = simulate(network, requests, approach_name="epds", settings=settings)
    assert failing.summary["all_predictions_failed"] and not working.summary["all_predictions_failed"]
    assert f"all {failing.summary['predictions']} energy predictions failed" in prediction_warning(failing.summary)
    assert prediction_warning(working.summary) is None


def test_prediction_shortens_waiting_only_where_a_recharge_is_shorter_than_a_flight(settings, networks):
    """A waiting drone told of a pad's free time during the occupant's flight, rather than at
    its landing, gains only where the occupant's recharge is shorter than the waiting drone's
    own flight: with the pads in real time (a stop recharges about ten times as long as it
    flew) the landing report always comes early enough, and prediction changes nothing."""
    network = networks["cbd7"]
    requests = dispatch_requests(network, 30, seed=2)
    with_prediction = simulate(network, requests, approach_name="epds", settings=settings)
    without = simulate(network, requests, approach_name="epds", settings=settings,
                     regime=Regime.LANDING_REPORT)
    assert with_prediction.summary["predictions"] > 0
    assert with_prediction.summary["average_ground_wait_s"] == pytest.approx(
        without.summary["average_ground_wait_s"], rel=1e-9)
    fast = settings.with_values(charge_time_scale=50.0)
    fast_network = build_network("cbd7", fast.drone, load_measurements(DATASET, fast.drone), fast.network)
    energies = [r.energy_mah for records in fast_network.measurements.by_segment.values() for r in records]
    assert fast.drone.recharge_s(max(energies)) < 15.0
    with_prediction = simulate(fast_network, requests, approach_name="epds", settings=fast)
    without = simulate(fast_network, requests, approach_name="epds", settings=fast,
                      regime=Regime.LANDING_REPORT)
    assert with_prediction.summary["average_ground_wait_s"] < without.summary["average_ground_wait_s"]


def test_early_arrivals_hover_until_their_pad_frees_and_pay_for_it(settings, networks):
    network = networks["cbd7"]
    requests = dispatch_requests(network, 40, seed=8)
    backend = ReplayBackend(network, speed_mps=settings.speed_mps, seed=settings.seed)
    optimistic = RecordedEnergyPredictor(backend, relative_error=0.4, seed=3)
    result = simulate(network, requests, approach_name="epds", settings=settings, backend=backend,
                      predictor=optimistic)
    check_invariants(result, requests, network, settings)
    leaves = {}
    for o in result.outcomes:
        for leg in o.legs:
            leaves.setdefault((leg.dst, leg.pad), []).append(leg)
    hovered = 0
    for o in result.outcomes:
        for leg in o.legs:
            if leg.hover_s <= 0:
                continue
            hovered += 1
            assert math.isclose(leg.hover_energy_mah, settings.drone.hover_energy_mah(o.request.payload_g, leg.hover_s))
            freed = [other.leave_s for other in leaves[(leg.dst, leg.pad)] if other is not leg]
            assert any(math.isclose(leg.landing_s, t, abs_tol=1e-9) for t in freed)
            if leg.dst != o.request.destination:
                used = leg.energy_mah + leg.hover_energy_mah
                assert math.isclose(leg.recharge_s, settings.drone.recharge_s(used))
    assert hovered > 0 and result.summary["hovers"] == hovered


def test_bad_requests_fail_clearly_and_the_rest_of_the_run_goes_on(settings, networks):
    network = networks["cbd7"]
    good = dispatch_requests(network, 8, seed=4)
    bad = [ER(100, "N9", "N1", 0.0), ER(101, "N2", "N2", 0.0), ER(102, "N1", "N6", 16.0)]
    requests = good[:4] + bad + good[4:]
    result = simulate(network, requests, approach_name="epds", settings=settings)
    by_id = {o.request.id: o for o in result.outcomes}
    assert by_id[100].reason == "invalid request" and "unknown node 'N9'" in by_id[100].message
    assert by_id[101].reason == "invalid request" and "both N2" in by_id[101].message
    assert by_id[102].reason == "payload too heavy"
    assert f"maximum of {settings.drone.max_payload_g:g} g" in by_id[102].message
    assert all(by_id[r.id].status == DELIVERED for r in good)
    assert result.summary["failures"] == {"invalid request": 2, "payload too heavy": 1}


def test_destinations_beyond_battery_range_fail_and_the_rest_goes_on(settings, networks):
    """A pack that holds the two cheapest direct segments but none out of N7: N7's requests fail
    as unreachable, the others are delivered."""
    full = build_network("cbd7", settings.drone, load_measurements(DATASET, settings.drone), settings.network)
    reachable = max(full.energy_mah("N1", "N2", 0.06), full.energy_mah("N5", "N6", 0.06))
    from_n7 = min(full.energy_mah("N7", v, 0.06) for v in full.neighbours("N7"))
    assert reachable < from_n7  # what the sample dataset's energies give; the test needs it
    capacity = round((reachable + from_n7) / 2, 1)
    small = replace(settings, drone=replace(settings.drone, capacity_mah=capacity))
    network = build_network("cbd7", small.drone, load_measurements(DATASET, small.drone), small.network)
    requests = [ER(0, "N7", "N1", 0.0), ER(1, "N1", "N2", 0.0), ER(2, "N5", "N6", 0.0), ER(3, "N7", "N3", 0.0)]
    result = simulate(network, requests, approach_name="astar", settings=small)
    check_invariants(result, requests, network, small)
    by_id = {o.request.id: o for o in result.outcomes}
    assert by_id[1].status == by_id[2].status == DELIVERED
    for rid in (0, 3):
        assert by_id[rid].reason == "unreachable within battery range"
        assert f"within one battery charge ({capacity:g} mAh" in by_id[rid].message


def test_a_flight_that_runs_out_of_battery_crashes_and_frees_its_pad(settings):
    measurements = load_measurements(DATASET, settings.drone)
    recorded = [r.energy_mah for r in measurements.by_segment[("N7", "N5")]]
    capacity = (sum(recorded) / len(recorded) + max(recorded)) / 2
    tight = replace(settings, drone=replace(settings.drone, capacity_mah=capacity))
    network = build_network("cbd7", tight.drone, load_measurements(DATASET, tight.drone), tight.network)
    requests = [ER(i, "N7", "N5", 0.0) for i in range(12)]
    result = simulate(network, requests, approach_name="dijkstra", settings=tight)
    check_invariants(result, requests, network, tight)
    crashed = [o for o in result.outcomes if o.reason == "crash"]
    delivered = [o for o in result.outcomes if o.status == DELIVERED]
    assert crashed and delivered
    for o in crashed:
        assert "battery ran out on N7-N5" in o.message and o.legs[0].energy_mah > capacity
    assert result.summary["requests"] == 12


def test_runs_are_deterministic(settings, networks):
    network = networks["cbd36"]
    requests = dispatch_requests(network, 25, seed=9)
    first = simulate(network, requests, approach_name="epds", settings=settings)
    second = simulate(network, requests, approach_name="epds", settings=settings)
    assert first.outcomes == second.outcomes
    assert dispatch_requests(network, 25, seed=9) == requests


def test_replay_serves_recorded_flights_scaled_to_the_segment(settings, networks, measurements):
    cbd7, cbd36 = networks["cbd7"], networks["cbd36"]
    assert isinstance(ReplayBackend(cbd7, speed_mps=0.06, seed=0), FlightBackend)
    backend = ReplayBackend(cbd7, speed_mps=measurements.speed_mps, seed=3)
    backend.start_segment(1, "N1", "N2", 0.0, 5.0)
    event = backend.advance(math.inf)
    recorded = [(r.flight_s, r.energy_mah) for r in measurements.by_segment[("N1", "N2")]]
    assert any(math.isclose(event.flight_s, f) and math.isclose(event.energy_mah, e) for f, e in recorded)
    table = backend.telemetry(1)
    assert math.isclose(float(table["current_a"].sum()) * 0.1 / 3.6, event.energy_mah, rel_tol=1e-9)
    assert table["time_ms"][0] == 5000
    far = next((u, v) for u, v, d in cbd36.graph.edges(data=True) if d["distance_ratio"] > 1.2)
    replay36 = ReplayBackend(cbd36, speed_mps=measurements.speed_mps, seed=3)
    replay36.start_segment(2, *far, 0.0, 0.0)
    served = replay36.advance(math.inf)
    key = cbd36.graph.edges[far]["draw_from"]
    ratio = cbd36.graph.edges[far]["distance_ratio"]
    assert any(math.isclose(served.energy_mah, r.energy_mah * ratio) for r in measurements.by_segment[key])
    replay36.start_segment(3, *far, 0.0, served.time_s)
    partial = replay36.advance(served.time_s + 2.0)
    assert partial is None and len(replay36.telemetry(3)["time_ms"]) == 21


def test_settings_are_validated_on_load(tmp_path, settings):
    text = Path(settings.source).read_text().replace("prediction_share = 0.2", "prediction_share = 1.5")
    bad = tmp_path / "simulation.toml"
    bad.write_text(text)
    with pytest.raises(ConfigError, match=r"prediction_share.*<= 0.95"):
        load_settings(bad)
    bad.write_text(Path(settings.source).read_text().replace("[drone]", "[drones]"))
    with pytest.raises(ConfigError, match="unknown section"):
        load_settings(bad)
    with pytest.raises(ConfigError, match="payload_max_g 20 g is over"):
        settings.with_values(payload_max_g=20.0)


def test_simulate_command_prints_a_summary_or_json(capsys):
    assert simulate_main(["simulate", "--network", "cbd7", "--drones", "12", "--approach", "astar"]) == 0
    text = capsys.readouterr().out
    assert "average delivery time" in text and "makespan" in text and "planning time" in text
    assert simulate_main(["simulate", "--network", "cbd36", "--drones", "10", "--approach", "epds", "--seed", "3",
                          "--speed", "0.05", "--charge-time-scale", "2", "--json"]) == 0
    printed = capsys.readouterr().out
    data = json.loads(printed)
    assert data["network"] == "cbd36" and data["requests"] == 10 and data["speed_mps"] == 0.05
    for key in ("average_delivery_s", "average_ground_wait_s", "average_hover_s", "average_flight_s",
                "average_charging_s", "makespan_s", "energy_mah", "hovers"):
        assert key in data
    assert "planning_s" not in data, "wall-clock timings only with --timings"
    same = ["simulate", "--network", "cbd36", "--drones", "10", "--approach", "epds", "--seed", "3",
            "--speed", "0.05", "--charge-time-scale", "2", "--json"]
    assert simulate_main(same) == 0 and capsys.readouterr().out == printed, "same seed, same bytes"
    assert simulate_main(same + ["--timings"]) == 0
    timed = json.loads(capsys.readouterr().out)
    assert timed["planning_s"] > 0 and timed["delivered"] == data["delivered"]


def test_simulate_command_rejects_bad_input_with_one_line(capsys):
    assert simulate_main(["simulate", "--network", "ring:5"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("epds simulate: error: network 'ring:5' is unknown")
    assert simulate_main(["simulate", "--speed", "-1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--speed: -1 m/s is too small" in err[0]
    assert simulate_main(["simulate", "--drones", "100000"]) == 2
    assert "is too large; it must be <= 10000" in capsys.readouterr().err


def test_simulate_registers_on_an_outside_parser():
    code = ("import argparse, sys; from epds.simulation.cli import register, run; "
            "p = argparse.ArgumentParser(prog='epds'); register(p.add_subparsers(dest='command')); "
            "a = p.parse_args(['simulate', '--drones', '5', '--approach', 'bellman-ford', '--json']); sys.exit(run(a))")
    proc = subprocess.run([sys.executable, "-c", code], check=False, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["approach"] == "bellman-ford"


@pytest.mark.parametrize("name", ["cbd7", "cbd36"])
def test_recharge_per_stop_averages_the_configured_value_in_proportion_to_energy(settings, networks, name):
    """The paper's "recharging time" is the average recharge of a stop over the network's
    segments; each stop still recharges in proportion to the energy it puts back."""
    network = networks[name]
    for target in (50.0, 150.0):
        paced = with_stop_recharge(settings, network, target)
        assert mean_stop_recharge_s(network, paced) == pytest.approx(target, rel=1e-9)
        u, v = next(iter(network.graph.edges))
        energy = network.energy_mah(u, v, paced.speed_mps)
        assert paced.drone.recharge_s(2 * energy) == pytest.approx(2 * paced.drone.recharge_s(energy), rel=1e-12)
    slower = with_stop_recharge(settings, network, 50.0).charge_time_scale
    assert slower == pytest.approx(3 * with_stop_recharge(settings, network, 150.0).charge_time_scale, rel=1e-9)


def test_simulate_command_sets_the_pads_from_the_recharge_per_stop(capsys):
    assert simulate_main(["simulate", "--network", "cbd7", "--drones", "10", "--stop-recharge-s", "100",
                          "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["mean_stop_recharge_s"] == pytest.approx(100.0, rel=1e-9)
    assert simulate_main(["simulate", "--stop-recharge-s", "100", "--charge-time-scale", "2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not both" in err[0]

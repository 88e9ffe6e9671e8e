"""The optimal schedule (``epds optimum``): instances solved by hand, and on cbd7 the checks
that make it a lower bound: the simulation flies every schedule as solved, no schedule breaks
a pad or the battery, and no approach beats the bound.

The hand-made networks keep one recorded flight per segment, so the replay flies each
segment in exactly its planned time ``f`` and the stay after it is exactly the ``s`` chosen
(its energy is ``s`` times the pads' recharge rate). Every node has one pad.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import networkx as nx
import pytest

from epds.cli import main as epds_main
from epds.composition import APPROACHES
from epds.definitions import ER
from epds.network import Measurements, RecordedSegment, SkywayNetwork
from epds.optimum import FCFS, FREE, build_instance, load_optimum_config, replay, solve_optimum
from epds.optimum.options import K_SHORTEST
from epds.simulation import DELIVERED, load_run, load_settings, run_requests, simulate

TIGHT = 1e-6
"""Hand values against true durations: only float rounding apart."""


@pytest.fixture(scope="module")
def settings():
    return load_settings().with_values(charge_time_scale=1.0)


@pytest.fixture(scope="module")
def config():
    return load_optimum_config().with_time_limit(20.0)


def tiny_network(settings, positions: dict[str, tuple[float, float]],
                 segments: dict[tuple[str, str], tuple[float, float]]) -> SkywayNetwork:
    """One-pad nodes at ``positions`` (metres) and directed segments ``(u, v): (f, s)``: a flight
    of ``f`` seconds whose energy takes ``s`` seconds to put back."""
    speed, rate = settings.speed_mps, settings.drone.recharge_rate_mah_per_s
    graph = nx.DiGraph(name="tiny")
    for node, (x, y) in positions.items():
        graph.add_node(node, position=(x, y, 0.3), pad_count=1)
    recorded = {}
    for number, ((u, v), (flight, stay)) in enumerate(segments.items()):
        (xu, yu), (xv, yv) = positions[u], positions[v]
        length = math.hypot(xu - xv, yu - yv)
        assert length / speed < flight
        graph.add_edge(u, v, length_m=length, path_m=length, fixed_s=flight - length / speed,
                       energy_ref_mah=stay * rate, flight_ref_s=flight, draw_from=(u, v))
        recorded[u, v] = (RecordedSegment(number, 0, u, v, flight, stay * rate, 0.0, "none", "ok"),)
    return SkywayNetwork("tiny", graph, settings.drone, Measurements("tiny", speed, recorded, {}))


def solved(network, settings, config, requests, order=FREE, k_paths=0):
    instance = build_instance(network, requests, settings, k_paths=k_paths)
    result = solve_optimum(instance, config, order=order)
    flown = replay(result, instance)
    return instance, result, flown


def test_two_drones_and_one_pad_the_optimum_lets_the_short_stay_land_first(settings, config):
    """A -> M -> C and B -> M -> D share M's one pad. Drone 0 flies 10 s to M and stays 30 s,
    drone 1 flies 20 s and stays 5 s; both go on 10 s to their destinations.

    Drone 0 first: 0 lands at 10, leaves 40, delivers at 50; 1 lands at 40, leaves 45,
    delivers at 55: 105 in all. Drone 1 first: 1 lands at 20, leaves 25, delivers at 35;
    0 waits on the ground 15 s, lands at 25, leaves 55, delivers at 65: 100 in all. The
    optimum is 100, an average of 50 s. First come, first served: both ask for M at 0 and
    drone 0 ranks first (its first landing is estimated at 10 s), so 0 lands first: 52.5 s.
    """
    network = tiny_network(settings, {"A": (0, 0), "B": (0.2, 0), "M": (0.1, 0.1), "C": (0, 0.2), "D": (0.2, 0.2)},
                           {("A", "M"): (10.0, 30.0), ("B", "M"): (20.0, 5.0), ("M", "C"): (10.0, 1.0),
                            ("M", "D"): (10.0, 1.0)})
    requests = [ER(0, "A", "C", 0.0), ER(1, "B", "D", 0.0)]
    _, free, flown = solved(network, settings, config, requests)
    assert free.optimal and free.average_delivery_s == pytest.approx(50.0, abs=TIGHT)
    assert [o.delivery_s for o in free.outcomes] == pytest.approx([65.0, 35.0], abs=TIGHT)
    assert free.outcomes[0].legs[0].takeoff_s == pytest.approx(15.0, abs=TIGHT)
    assert free.summary["average_ground_wait_s"] == pytest.approx(7.5, abs=TIGHT)
    assert flown.summary["average_delivery_s"] == pytest.approx(50.0, abs=TIGHT)
    assert free.lower_bound_s <= 50.0 <= free.cp_average_s
    _, fcfs, _ = solved(network, settings, config, requests, order=FCFS)
    assert fcfs.optimal and fcfs.average_delivery_s == pytest.approx(52.5, abs=TIGHT)
    assert fcfs.average_delivery_s >= free.lower_bound_s


def test_a_chain_the_second_drone_waits_on_the_ground_for_each_pad(settings, config):
    """Two drones fly A -> B -> C: 10 s to B, a 20 s stay, 10 s to C, and a 30 s stay there.

    The first lands at B at 10, leaves at 30, lands at C at 40 and holds C until 70. The
    second takes B at 30 (it waits 20 s at A), is ready at 50, and C is free only at 70: it
    waits 10 s more at B and lands at 70. Deliveries 40 and 70: an average of 55 s, 15 s of it
    waiting on the ground, 20 s flying and 20 s charging; nobody hovers.
    """
    network = tiny_network(settings, {"A": (0, 0), "B": (0.2, 0), "C": (0.4, 0)},
                           {("A", "B"): (10.0, 20.0), ("B", "C"): (10.0, 30.0)})
    requests = [ER(0, "A", "C", 0.0), ER(1, "A", "C", 0.0)]
    for order in (FREE, FCFS):
        _, result, flown = solved(network, settings, config, requests, order=order)
        assert result.optimal and result.average_delivery_s == pytest.approx(55.0, abs=TIGHT)
        assert sorted(o.delivery_s for o in result.outcomes) == pytest.approx([40.0, 70.0], abs=TIGHT)
        for name, value in (("ground_wait", 15.0), ("hover", 0.0), ("flight", 20.0), ("charging", 20.0)):
            assert flown.summary[f"average_{name}_s"] == pytest.approx(value, abs=TIGHT), name
            assert result.summary[f"average_{name}_s"] == pytest.approx(value, abs=TIGHT), name


def test_a_fork_the_optimum_takes_the_slower_branch_when_the_faster_is_held(settings, config):
    """Drone 0 flies A -> D by B (10 s, a 20 s stay, 10 s: 40 s, every planner's path) or by C
    (10 s, a 40 s stay, 10 s: 60 s). Drone 1 flies E -> B in 5 s and recharges 100 s on B.

    On the planners' paths only: drone 1 first holds B until 105 and drone 0 delivers at 135
    (140 in all); drone 0 first leaves B at 30 and drone 1 lands at 30 (40 + 30 = 70): 35 s.
    With the two fastest paths offered, drone 0 goes by C: 60 + 5 = 65, an average of 32.5 s.
    """
    positions = {"A": (0, 0), "B": (0.2, 0.1), "C": (0.2, -0.1), "D": (0.4, 0), "E": (0.3, 0.3)}
    network = tiny_network(settings, positions, {("A", "B"): (10.0, 20.0), ("B", "D"): (10.0, 1.0),
                                                 ("A", "C"): (10.0, 40.0), ("C", "D"): (10.0, 1.0),
                                                 ("E", "B"): (5.0, 100.0)})
    requests = [ER(0, "A", "D", 0.0), ER(1, "E", "B", 0.0)]
    instance, planners_only, _ = solved(network, settings, config, requests)
    assert [o.path for o in instance.options[0]] == [("A", "B", "D")]
    assert planners_only.optimal and planners_only.average_delivery_s == pytest.approx(35.0, abs=TIGHT)
    instance, forked, flown = solved(network, settings, config, requests, k_paths=2)
    assert {o.path: o.found_by for o in instance.options[0]} == {("A", "B", "D"): (*instance.planners, K_SHORTEST),
                                                                ("A", "C", "D"): (K_SHORTEST,)}
    assert forked.optimal and forked.average_delivery_s == pytest.approx(32.5, abs=TIGHT)
    assert forked.outcomes[0].path == ("A", "C", "D")
    assert flown.outcomes[0].path == ("A", "C", "D")


def test_a_stay_of_no_length_still_needs_the_pad_at_its_landing(settings, config):
    """Without a recharge at the destination, two drones fly 10 s to N's one pad. The integer
    model keeps one step between their landings (a stay of no length counts one step), so its
    objective is 10 s and half a step; the true schedule with that order lands both at 10 s,
    which the simulation allows (the first stay has ended when the second lands)."""
    network = tiny_network(settings, {"A": (0, 0), "B": (0.2, 0), "N": (0.1, 0.1)},
                           {("A", "N"): (10.0, 5.0), ("B", "N"): (10.0, 5.0)})
    plain = replace(settings, recharge_at_destination=False)
    _, result, _ = solved(network, plain, config, [ER(0, "A", "N", 0.0), ER(1, "B", "N", 0.0)])
    assert [leg.recharge_s for o in result.outcomes for leg in o.legs] == [0.0, 0.0]
    assert result.optimal and result.average_delivery_s == pytest.approx(10.0, abs=TIGHT)
    assert result.cp_average_s == pytest.approx(10.0 + result.resolution_s / 2, abs=TIGHT)
    assert result.lower_bound_s <= 10.0


# -- cbd7 ----------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def cbd7():
    return load_run("cbd7", load_settings())


INSTANCES = [(3, 0), (4, 3), (5, 0), (5, 7)]
"""(drones, seed) on cbd7."""


def assert_pads_and_batteries_kept(result, network, capacity):
    stays: dict[str, list[tuple[float, float, int]]] = {}
    for o in result.delivered:
        for leg in o.legs:
            assert leg.energy_mah <= capacity and leg.battery_at_takeoff_mah == capacity
            assert leg.hover_s == 0.0 and leg.landing_s == pytest.approx(leg.takeoff_s + leg.flight_s, abs=1e-9)
            stays.setdefault(leg.dst, []).append((leg.landing_s, leg.leave_s, leg.pad))
    for node, held in stays.items():
        pads = network.pad_count(node)
        assert all(0 <= pad < pads for _, _, pad in held)
        for instant, _, _ in held:
            present = sum(1 for start, end, _ in held if start <= instant + 1e-9 and (instant < end - 1e-9
                                                                                   or start == end == instant))
            assert present <= pads, f"{node} at {instant}"
        for pad in range(pads):
            on_pad = sorted((start, end) for start, end, p in held if p == pad)
            assert all(later[0] >= earlier[1] - 1e-9 for earlier, later in zip(on_pad, on_pad[1:])), (node, pad)


@pytest.mark.parametrize("drones, seed", INSTANCES)
def test_on_cbd7_no_approach_beats_the_bound_and_the_simulation_flies_each_schedule(cbd7, config, drones, seed):
    settings, network = cbd7
    settings = settings.with_values(seed=seed)
    requests = run_requests(network, settings, drones)
    instance = build_instance(network, requests, settings)
    free = solve_optimum(instance, config, order=FREE)
    fcfs = solve_optimum(instance, config, order=FCFS)
    for result in (free, fcfs):
        assert len(result.delivered) == drones
        assert result.lower_bound_s <= result.average_delivery_s <= result.cp_average_s + 1e-9
        assert_pads_and_batteries_kept(result, network, settings.drone.capacity_mah)
        flown = replay(result, instance)
        assert all(o.status == DELIVERED and o.hover_s == 0.0 for o in flown.outcomes)
        assert flown.summary["average_delivery_s"] == pytest.approx(result.average_delivery_s, abs=TIGHT)
    assert fcfs.average_delivery_s >= free.lower_bound_s
    for name in APPROACHES:
        flown = simulate(network, requests, approach_name=name, settings=settings)
        assert flown.summary["delivered"] == drones, name
        assert flown.summary["average_delivery_s"] >= free.lower_bound_s, name


def test_the_same_seed_gives_the_same_schedule(cbd7, config):
    settings, network = cbd7
    instance = build_instance(network, run_requests(network, settings, 5), settings, k_paths=2)
    first, again = (solve_optimum(instance, config).to_dict() for _ in range(2))
    for figures in (first, again):
        figures.pop("solve_s")
        figures["summary"] = {k: v for k, v in figures["summary"].items() if k not in ("scheduling_s", "wall_s")}
    assert first == again


def test_every_planner_path_is_an_option(cbd7):
    settings, network = cbd7
    requests = run_requests(network, settings, 10)
    instance = build_instance(network, requests, settings)
    for name in instance.planners:
        flown = simulate(network, requests, approach_name=f"{name}/oracle", settings=settings)
        for o in flown.outcomes:
            assert o.path in {option.path for option in instance.options[o.request.id]}, (name, o.request.id)


def test_the_command_line_prints_the_figures_and_json(capsys):
    assert epds_main(["optimum", "--network", "cbd7", "--drones", "3", "--seed", "1", "--time-limit", "20"]) == 0
    text = capsys.readouterr().out
    for line in ("status                 optimal", "proven lower bound", "gap", "solve time", "  ground wait",
                 "replay check           agrees"):
        assert line in text
    assert epds_main(["optimum", "--network", "cbd7", "--drones", "3", "--seed", "1", "--fcfs", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["order"] == "fcfs" and data["optimal"] and data["replay"]["agrees"]
    assert data["lower_bound_s"] <= data["average_delivery_s"] == pytest.approx(
        data["replay"]["summary"]["average_delivery_s"], abs=TIGHT)
    assert [len(r["legs"]) for r in data["requests"]] == [len(r["path"]) - 1 for r in data["requests"]]


@pytest.mark.parametrize("argv", [["--k-paths", "-1"], ["--time-limit", "0"], ["--drones", "100000"],
                                  ["--stop-recharge-s", "150", "--charge-time-scale", "2"],
                                  ["--solver-config", "/nonexistent/optimum.toml"]])
def test_bad_input_is_one_line_and_exit_2(argv, capsys):
    assert epds_main(["optimum", "--network", "cbd7", "--drones", "2", *argv]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1


def test_the_solver_config_is_checked(tmp_path, capsys):
    bad = tmp_path / "optimum.toml"
    bad.write_text("[optimum]\ntime_limit_s = 60.0\nresolution_s = 0.0\nworkers = 2\nrandom_seed = 0\n")
    assert epds_main(["optimum", "--drones", "2", "--solver-config", str(bad)]) == 2
    assert "resolution_s" in capsys.readouterr().err


def test_a_solve_stopped_by_its_work_limit_repeats_exactly(config):
    """Stopped by CP-SAT's deterministic work, not the clock, one worker gives the same schedule
    and bound every time, solved or not: what keeps experiment 9's units repeatable."""
    run_settings, network = load_run("cbd7", load_settings().with_values(seed=0), None)
    instance = build_instance(network, run_requests(network, run_settings, 12), run_settings)
    limited = replace(config, workers=1, work_limit=0.5, time_limit_s=120.0)
    first, second = (solve_optimum(instance, limited) for _ in range(2))
    assert first.work_limit == 0.5
    assert (first.status, first.average_delivery_s, first.lower_bound_s) == \
        (second.status, second.average_delivery_s, second.lower_bound_s)
    assert [o.legs for o in first.outcomes] == [o.legs for o in second.outcomes]
    assert first.lower_bound_s <= first.average_delivery_s

"""Node timelines, the augmented networks' energies, FCFS composition and the control center."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given
from hypothesis import settings as hyp_settings
from hypothesis import strategies as st

from epds.replay import ReplayBackend
from epds.composition import (
    ControlCenter,
    EcpSegmentPredictor,
    RecordedEnergyPredictor,
    SegmentInfo,
    SegmentMeanPredictor,
    fcfs_key,
    initial_composition,
    usable_energy,
)
from epds.core.errors import ConfigError
from epds.definitions import ER, OVERLAP_S, PRED_RECHARGING, RECHARGING, Interval, Node, ReservationError, soonest_free
from epds.network import (
    Reference,
    best_match,
    build_network,
    cosine_similarity,
    load_measurements,
)
from epds.simulation import dispatch_requests, load_settings

DATASET = "data/sample_dataset"


@pytest.fixture(scope="module")
def settings():
    return load_settings()


@pytest.fixture(scope="module")
def measurements(settings):
    return load_measurements(DATASET, settings.drone)


@pytest.fixture(scope="module")
def cbd7(settings, measurements):
    return build_network("cbd7", settings.drone, measurements, settings.network)


@pytest.fixture(scope="module")
def cbd36(settings, measurements):
    return build_network("cbd36", settings.drone, measurements, settings.network)


# -- Node timelines --------------------------------------------------------------------------

stays = st.lists(st.tuples(st.floats(0, 200), st.floats(0.5, 30), st.booleans()), min_size=1, max_size=25)


@hyp_settings(max_examples=60, deadline=None)
@given(pads=st.integers(1, 3), requests=stays)
def test_pads_in_use_never_exceed_the_pad_count(pads, requests):
    node = Node("X", pads)
    for drone, (after, length, use_gaps) in enumerate(requests):
        if use_gaps:
            pad, start = node.earliest_slot(after, length)
            node, _ = node.reserve(drone, start, start + length, PRED_RECHARGING, pad)
        else:
            available = node.available_s()
            start = max(after, available)
            node, _ = node.reserve(drone, start, start + length, PRED_RECHARGING)
    # Two times within OVERLAP_S are one instant (a stay may end that little after the next
    # on its pad starts), so a stay counts as held up to OVERLAP_S before its end.
    intervals = [i for t in node.status for i in t]
    held = [sum(1 for i in intervals if i.start_s <= t < i.end_s - OVERLAP_S) for t in {i.start_s for i in intervals}]
    assert max(held) <= pads
    for timeline in node.status:
        for first, second in itertools.pairwise(timeline):
            assert first.end_s <= second.start_s + 1e-9


@hyp_settings(max_examples=60, deadline=None)
@given(pads=st.integers(1, 3), held=stays, queue=stays)
def test_a_queue_granted_in_one_go_is_the_queue_reserved_one_by_one(pads, held, queue):
    """Stays granted in turn on the pad free first after all it holds: built at once
    (:meth:`Node.appended` over :func:`soonest_free`) or reserved one after the other, the same
    node; a stay that starts before its pad is free is refused."""
    node = Node("X", pads)
    for drone, (after, length, _) in enumerate(held):
        pad, start = node.earliest_slot(after, length)
        node, _ = node.reserve(drone, start, start + length, PRED_RECHARGING, pad)
    one_by_one, free, granted = node, node.free_after_all(), []
    for drone, (after, length, _) in enumerate(queue, start=len(held)):
        pad, available = one_by_one.first_free_pad()
        assert soonest_free(free) == (pad, available)
        start = max(after, available)
        one_by_one, _ = one_by_one.reserve(drone, start, start + length, PRED_RECHARGING, pad=pad, fresh=True)
        granted.append((pad, Interval(drone, start, start + length, PRED_RECHARGING)))
        free[pad] = start + length
    assert node.appended(granted) == one_by_one
    pad, last = granted[-1]
    with pytest.raises(ReservationError, match="cannot start"):
        one_by_one.appended([(pad, Interval(-1, last.end_s - 0.5, last.end_s + 1.0, PRED_RECHARGING))])


def test_a_late_stay_pushes_back_the_stays_after_it():
    node = Node("X", 1)
    node, _ = node.reserve(1, 10.0, 20.0)
    node, _ = node.reserve(2, 20.0, 25.0)
    node, _ = node.reserve(3, 30.0, 35.0)
    node, pushed = node.update(1, start_s=14.0, end_s=24.0, status=RECHARGING)
    assert pushed == (2,)
    assert node.interval(2).start_s == 24.0 and node.interval(2).end_s == 29.0
    assert node.interval(3).start_s == 30.0
    node, pushed = node.update(2, end_s=33.0)
    assert pushed == (3,)
    assert node.interval(3).start_s == 33.0 and node.interval(3).end_s == 38.0


def test_a_stay_landing_one_rounding_step_before_a_zero_length_stay_ends_follows_it():
    # A drone with no recharge at its destination holds the pad for no time; the next landing,
    # computed as (available - flight) + flight, can fall one float step before that instant.
    arrival = 118.45149352729341
    node = Node("X", 1)
    node, _ = node.reserve(1, 58.4, 58.4)
    node, _ = node.reserve(2, arrival, arrival)
    landing = math.nextafter(arrival, 0.0)
    node, pad = node.reserve(3, landing, None)
    assert pad == 0 and [i.drone for i in node.status[0]] == [1, 2, 3]
    with pytest.raises(ReservationError, match="no pad is free"):
        node.reserve(4, arrival - 1e-6, arrival + 5.0)


def test_an_unknown_end_blocks_its_pad_until_it_is_known():
    node = Node("X", 1)
    node, _ = node.reserve(1, 10.0, None)
    assert node.available_s() is None
    with pytest.raises(ReservationError, match="no pad is free"):
        node.reserve(2, 50.0, 60.0)
    node, _ = node.update(1, end_s=18.0)
    assert node.available_s() == 18.0
    two = Node("Y", 2)
    two, _ = two.reserve(1, 10.0, None)
    assert two.available_s() == -math.inf


def test_node_rejects_bad_reservations():
    node = Node("X", 1)
    node, _ = node.reserve(1, 10.0, 20.0)
    with pytest.raises(ReservationError, match="already holds"):
        node.reserve(1, 30.0, 40.0)
    with pytest.raises(ReservationError, match="holds no reservation"):
        node.update(9, end_s=3.0)
    with pytest.raises(ReservationError, match="ends at"):
        node.reserve(2, 30.0, 25.0)
    with pytest.raises(ReservationError, match="status"):
        node.reserve(2, 30.0, 40.0, "charging")
    assert node.release(1).status == ((),)


# -- the augmented network's energies -------------------------------------------------------

def test_cbd36_energies_come_from_cosine_matched_cbd7_segments_scaled_by_distance(cbd7, cbd36, measurements):
    graph = cbd36.graph
    references = {}
    for (u, v) in measurements.by_segment:
        data = cbd7.graph.edges[u, v]
        references[(u, v)] = (data["vector"], data["path_m"], measurements.mean_energy_mah((u, v)))
    matched = 0
    for u, v, data in graph.edges(data=True):
        if (u, v) in measurements.by_segment:
            assert data["source"].startswith("measured")
            assert math.isclose(data["energy_ref_mah"], cbd7.graph.edges[u, v]["energy_ref_mah"])
            continue
        matched += 1
        scores = {key: cosine_similarity(data["vector"], ref[0]) for key, ref in references.items()}
        best = max(scores.values())
        key = data["draw_from"]
        assert math.isclose(scores[key], best, abs_tol=1e-12)
        ratio = data["path_m"] / references[key][1]
        assert math.isclose(data["distance_ratio"], ratio)
        assert math.isclose(data["energy_ref_mah"], references[key][2] * ratio)
        assert f"cosine-matched to {key[0]}-{key[1]}" in data["source"]
    assert matched > 100
    assert len(cbd36.nodes) == 36 and cbd36.nodes[:7] == cbd7.nodes


def test_cosine_matching_prefers_the_same_direction_then_the_closest_length(cbd7, measurements):
    vector = cbd7.graph.edges["N7", "N1"]["vector"]
    doubled = tuple(2 * c for c in vector)
    refs = [Reference(("A", "B"), vector, 2.0, 30.0, 16.0), Reference(("C", "D"), doubled, 4.0, 60.0, 32.0),
            Reference(("E", "F"), (0.0, 1.0, 0.0), 2.0, 30.0, 16.0)]
    match, similarity = best_match(tuple(3 * c for c in vector), 3.9, refs)
    assert match.key == ("C", "D") and math.isclose(similarity, 1.0)


def test_networks_by_name_and_their_bad_names(settings, measurements):
    full = build_network("full:8", settings.drone, measurements, settings.network)
    assert full.graph.number_of_edges() == 8 * 7
    with pytest.raises(ConfigError, match="full:40"):
        build_network("full:40", settings.drone, measurements, settings.network)
    with pytest.raises(ConfigError, match="unknown; use cbd7"):
        build_network("mesh:9", settings.drone, measurements, settings.network)
    a = build_network("random:25:4", settings.drone, measurements, settings.network)
    b = build_network("random:25:4", settings.drone, measurements, settings.network)
    assert [a.position(n) for n in a.nodes] == [b.position(n) for n in b.nodes]


# -- initial composition ---------------------------------------------------------------------

@pytest.mark.parametrize("planner_name", ["epds", "astar"])
def test_initial_composition_is_fcfs_with_takeoff_at_availability_minus_flight(settings, cbd36, planner_name):
    requests = dispatch_requests(cbd36, 40, seed=3)
    composition = initial_composition(requests, cbd36, planner_name, speed=0.06, drone=settings.drone)
    keys = [fcfs_key(e.request, composition.plans[e.request.id], cbd36, 0.06) for e in composition.compositions]
    assert keys == sorted(keys)
    stays: dict[str, list[tuple[float, float]]] = {}
    for ecs in composition.compositions:
        ready = ecs.request.release_s
        assert tuple(s.source for s in ecs.services) + (ecs.services[-1].destination,) == ecs.path
        for service in ecs.services:
            assert math.isclose(service.takeoff_s, service.landing_s - service.flight_s)
            assert service.takeoff_s >= ready - 1e-9
            stay = settings.drone.recharge_s(service.energy_mah)
            stays.setdefault(service.destination, []).append((service.landing_s, service.landing_s + stay))
            ready = service.landing_s + stay
    for node, intervals in stays.items():
        for t, _ in intervals:
            assert sum(1 for a, b in intervals if a <= t < b) <= cbd36.pad_count(node)
    shared = {r.node for r in composition.congestion}
    assert shared and all(len(r.requests) > 1 for r in composition.congestion)


def test_bad_requests_become_failures_in_the_composition(settings, cbd7):
    requests = [ER(0, "N1", "N6", 0.0), ER(1, "N1", "N1", 0.0), ER(2, "N9", "N1", 0.0), ER(3, "N2", "N3", 99.0)]
    composition = initial_composition(requests, cbd7, "astar", speed=0.06, drone=settings.drone)
    assert [e.request.id for e in composition.compositions] == [0]
    reasons = {f.request.id: f.reason for f in composition.failures}
    assert reasons == {1: "invalid request", 2: "invalid request", 3: "payload too heavy"}


# -- the control center ----------------------------------------------------------------------

def one_pad_center(cbd7):
    center = ControlCenter(cbd7)
    assert cbd7.pad_count("N1") == 1
    return center


@pytest.mark.parametrize("predictive", [False, True])
def test_a_waiting_drone_learns_the_pad_at_landing_or_at_the_prediction(cbd7, predictive):
    center = one_pad_center(cbd7)
    first = center.request(1, "N1", ready_s=0.0, priority_s=0.0, rank=0, flight_s=20.0, now_s=0.0)
    assert first.takeoffs == {1: 0.0}
    center.took_off(1)
    second = center.request(2, "N1", ready_s=0.0, priority_s=0.0, rank=1, flight_s=10.0, now_s=0.0)
    assert second.takeoffs == {}
    if predictive:
        changes = center.predicted(1, 8.0, now_s=4.0)
        assert changes.takeoffs == {2: 18.0}
        assert center.nodes["N1"].interval(1).status == PRED_RECHARGING
        assert center.nodes["N1"].interval(2).start_s == 28.0
    else:
        changes = center.landed(1, "N1", now_s=20.0, recharge_s=8.0)
        assert changes.takeoffs == {2: 20.0}
        assert center.nodes["N1"].interval(1).status == RECHARGING
    assert [g.drone for g in center.grants] == [1, 2]


def test_requests_are_granted_first_come_first_served(cbd7):
    center = one_pad_center(cbd7)
    center.request(5, "N1", ready_s=0.0, priority_s=0.0, rank=0, flight_s=20.0, now_s=0.0)
    center.took_off(5)
    center.request(7, "N1", ready_s=3.0, priority_s=3.0, rank=0, flight_s=5.0, now_s=3.0)
    center.request(6, "N1", ready_s=2.0, priority_s=2.0, rank=9, flight_s=30.0, now_s=3.0)
    changes = center.landed(5, "N1", now_s=20.0, recharge_s=5.0)
    assert list(changes.takeoffs) == [6]
    assert center.nodes["N1"].available_s() is None
    assert [g.drone for g in center.grants] == [5, 6]


def test_a_late_landing_delays_the_grounded_drone_after_it(cbd7):
    center = one_pad_center(cbd7)
    center.request(1, "N1", ready_s=0.0, priority_s=0.0, rank=0, flight_s=20.0, now_s=0.0)
    center.took_off(1)
    center.request(2, "N1", ready_s=0.0, priority_s=0.0, rank=1, flight_s=3.0, now_s=0.0)
    center.predicted(1, 8.0, now_s=4.0)
    assert center.booking_takeoff_s(2) == 25.0
    changes = center.landed(1, "N1", now_s=23.0, recharge_s=9.0)
    assert changes.takeoffs == {2: 29.0}
    assert center.nodes["N1"].interval(2).start_s == 32.0


def test_a_cancelled_flight_frees_its_pad(cbd7):
    center = one_pad_center(cbd7)
    center.request(1, "N1", ready_s=0.0, priority_s=0.0, rank=0, flight_s=20.0, now_s=0.0)
    center.took_off(1)
    center.request(2, "N1", ready_s=0.0, priority_s=0.0, rank=1, flight_s=10.0, now_s=0.0)
    changes = center.cancel(1, now_s=12.0)
    assert changes.takeoffs == {2: 12.0}


# -- predictors ------------------------------------------------------------------------------

def test_predictors_answer_or_fail_cleanly(settings, cbd7):
    backend = ReplayBackend(cbd7, speed_mps=0.06, seed=1)
    backend.start_segment(3, "N1", "N2", 0.0, 0.0)
    info = SegmentInfo(3, "N1", "N2", 0.0, 0.0, cbd7.flight_s("N1", "N2", 0.06),
                       cbd7.energy_mah("N1", "N2", 0.06), backend.period_s)
    assert SegmentMeanPredictor().predict_arrival_energy({}, info) == info.planned_energy_mah
    assert RecordedEnergyPredictor(backend).predict_arrival_energy({}, info) == backend.segment_energy_mah(3)
    assert RecordedEnergyPredictor(backend, failure_rate=1.0).predict_arrival_energy({}, info) is None
    noisy = RecordedEnergyPredictor(backend, relative_error=0.2, seed=4).predict_arrival_energy({}, info)
    assert noisy != backend.segment_energy_mah(3) and noisy > 0
    assert usable_energy(float("nan")) is None and usable_energy(-1) is None and usable_energy("x") is None
    with pytest.raises(ConfigError):
        RecordedEnergyPredictor(backend, failure_rate=2.0)


def test_an_ecp_predictor_is_used_through_the_scheduler_interface(settings, cbd7):
    predict = pytest.importorskip("epds.ecp.predict")
    from epds.ecp.baselines import NominalCurrent, PhysicsEstimate
    from epds.ecp.data import load_config
    from epds.ecp.energy import energy_model_from_config

    config = load_config()
    energy = energy_model_from_config(config)
    nominal = NominalCurrent(2.0, 0.0, "Bitcraze hover figure")
    physics = predict.EnergyPredictor(PhysicsEstimate(energy, nominal), energy, nominal, config)
    scheduler_side = EcpSegmentPredictor(physics)
    backend = ReplayBackend(cbd7, speed_mps=0.06, seed=2)
    backend.start_segment(0, "N7", "N5", 0.0, 0.0)
    flight = cbd7.flight_s("N7", "N5", 0.06)
    backend.advance(0.2 * flight)
    window = backend.telemetry(0)
    info = SegmentInfo(0, "N7", "N5", 0.0, 0.0, flight, cbd7.energy_mah("N7", "N5", 0.06), backend.period_s)
    predicted = scheduler_side.predict_arrival_energy(window, info)
    truth = backend.segment_energy_mah(0)
    assert predicted is not None and abs(predicted - truth) / truth < 0.5
    one_row = {k: v[:1] for k, v in window.items()}
    assert scheduler_side.predict_arrival_energy(one_row, info) is None

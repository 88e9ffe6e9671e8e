"""The information regimes on instances with known answers.

The network is cbd7 from the sample dataset with one recorded flight kept per direction, so
every flight takes exactly the time and energy the planner expects and each regime's
take-off times can be worked out by hand: an occupant lands on the one-pad N1, recharges
for ``stay``, and a drone waiting for that pad with a flight of ``fB`` takes off at

- ``pad-free``: the occupant's leave;
- ``landing-report``: the occupant's landing, or ``leave - fB`` if that is later;
- ``predicted`` (with the recorded energy): the prediction, or ``leave - fB`` if later;
- ``oracle``: ``leave - fB`` (or its own release, if later).
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from hypothesis import HealthCheck, given
from hypothesis import settings as hyp_settings
from hypothesis import strategies as st

from epds.composition import APPROACHES, RecordedEnergyPredictor, Regime, approach
from epds.core.errors import ConfigError
from epds.definitions import ER
from epds.network import build_network, load_measurements
from epds.replay import ReplayBackend
from epds.simulation import DELIVERED, dispatch_requests, load_run, load_settings, mean_stop_recharge_s, simulate

DATASET = "data/sample_dataset"


@pytest.fixture(scope="module")
def base_settings():
    return load_settings()


def exact_network(settings):
    """cbd7 whose every direction keeps one recorded flight, and no crash."""
    measured = load_measurements(DATASET, settings.drone)
    exact = replace(measured, by_segment={k: v[:1] for k, v in measured.by_segment.items()}, crashes={})
    return build_network("cbd7", settings.drone, exact, settings.network)


def paced(base, time_scale):
    settings = base.with_values(charge_time_scale=time_scale)
    return settings, exact_network(settings)


def fly(network, settings, name, requests):
    backend = ReplayBackend(network, speed_mps=settings.speed_mps, seed=settings.seed)
    predictor = RecordedEnergyPredictor(backend) if approach(name).regime.predictive else None
    result = simulate(network, requests, approach_name=name, settings=settings, backend=backend, predictor=predictor)
    assert all(o.status == DELIVERED for o in result.outcomes)
    return result


OCCUPANT = ER(0, "N2", "N1", 0.0, 0.0)
WAITING = ER(1, "N4", "N1", 0.0, 1.0)


def takeoffs(network, settings, regime, requests=(OCCUPANT, WAITING)):
    result = fly(network, settings, f"astar/{regime}", list(requests))
    first, second = (o.legs[0] for o in result.outcomes)
    return first, second, result


@pytest.mark.parametrize("time_scale", [1.0, 100.0])
def test_each_regime_takes_off_when_its_information_allows(base_settings, time_scale):
    settings, network = paced(base_settings, time_scale)
    first, _, _ = takeoffs(network, settings, Regime.PAD_FREE)
    leave, flight_b = first.leave_s, network.flight_s("N4", "N1", settings.speed_mps)
    prediction_s = settings.prediction_share * first.flight_s
    expected = {
        Regime.PAD_FREE: leave,
        Regime.LANDING_REPORT: max(first.landing_s, leave - flight_b),
        Regime.PREDICTED: max(prediction_s, leave - flight_b),
        Regime.ORACLE: max(WAITING.release_s, leave - flight_b),
    }
    for regime, takeoff in expected.items():
        occupant, waiting, _ = takeoffs(network, settings, regime)
        assert occupant.leave_s == pytest.approx(leave, abs=1e-9), regime
        assert waiting.takeoff_s == pytest.approx(takeoff, abs=1e-9), regime
        assert waiting.hover_s == pytest.approx(0.0, abs=1e-9), regime


def test_with_a_long_recharge_the_landing_report_is_as_good_as_the_oracle(base_settings):
    settings, network = paced(base_settings, 1.0)
    _, report, _ = takeoffs(network, settings, Regime.LANDING_REPORT)
    _, oracle, _ = takeoffs(network, settings, Regime.ORACLE)
    _, pad_free, _ = takeoffs(network, settings, Regime.PAD_FREE)
    assert report.landing_s == pytest.approx(oracle.landing_s, abs=1e-9)
    assert pad_free.landing_s - oracle.landing_s == pytest.approx(oracle.flight_s, abs=1e-9)


def test_with_a_short_recharge_the_landing_report_loses_the_flight_less_the_recharge(base_settings):
    settings, network = paced(base_settings, 100.0)
    long_first = (ER(0, "N7", "N1", 0.0, 0.0), ER(1, "N2", "N1", 0.0, 1.0))
    occupant, report, _ = takeoffs(network, settings, Regime.LANDING_REPORT, long_first)
    _, oracle, _ = takeoffs(network, settings, Regime.ORACLE, long_first)
    assert occupant.recharge_s < report.flight_s and oracle.takeoff_s > 1.0
    assert report.landing_s - oracle.landing_s == pytest.approx(report.flight_s - occupant.recharge_s, abs=1e-9)


def test_without_a_recharge_at_the_destination_pad_free_does_not_block_the_pad(base_settings):
    settings, network = paced(base_settings, 1.0)
    settings = replace(settings, recharge_at_destination=False)
    result = fly(network, settings, "astar/pad-free", [OCCUPANT, WAITING])
    first, second = (o.legs[0] for o in result.outcomes)
    assert first.recharge_s == 0.0
    assert second.takeoff_s == pytest.approx(first.landing_s, abs=1e-9)


def test_the_oracle_needs_a_backend_that_knows_its_flights(base_settings):
    settings, network = paced(base_settings, 1.0)

    class Blind(ReplayBackend):
        foresee = None

    with pytest.raises(ConfigError, match="oracle regime needs a backend"):
        simulate(network, [OCCUPANT], approach_name="astar/oracle", settings=settings,
                 backend=Blind(network, speed_mps=settings.speed_mps, seed=0))


def test_aliases_name_the_papers_approaches():
    assert approach("epds").regime is Regime.PREDICTED and approach("epds").planner == "epds"
    for name in ("astar", "dijkstra", "bellman-ford", "brute-force"):
        assert approach(name).regime is Regime.LANDING_REPORT and approach(name).planner == name
    assert len(APPROACHES) == 7 + 7 * len(Regime)
    with pytest.raises(ConfigError, match="planner/regime"):
        approach("astar/clairvoyant")


def test_the_default_recharge_per_stop_averages_150_s_on_each_network(base_settings):
    for name in ("cbd7", "cbd36"):
        settings, network = load_run(name, base_settings)
        assert settings.stop_recharge_s == 150.0
        assert mean_stop_recharge_s(network, settings) == pytest.approx(150.0, rel=1e-12)
        assert network.drone == settings.drone


def pad_assignments(result):
    """Per node, the drones in the order their pads were granted, each with its pad."""
    orders: dict[str, list[tuple[int, int]]] = {}
    for grant in result.grants:
        orders.setdefault(grant.node, []).append((grant.drone, grant.pad))
    return orders


@hyp_settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(drones=st.integers(2, 25), seed=st.integers(0, 10_000), time_scale=st.sampled_from([1.0, 10.0, 100.0]),
       one_hop=st.booleans())
def test_more_information_helps_unless_it_changes_the_pad_assignment(base_settings, drones, seed, time_scale, one_hop):
    """Knowing a stay earlier never delays a drone while every node grants the same pads in
    the same order. Where a regime with more information does worse, the assignment
    changed: greedy FCFS gives the first drone in line the pad that frees first, which with
    less information it could not see, and the drone behind it gets the later one (the
    experiments count such instances)."""
    settings, network = paced(base_settings.with_values(seed=seed), time_scale)
    requests = dispatch_requests(network, drones, seed=seed)
    if one_hop:
        requests = [replace(r, destination=network.neighbours(r.source)[r.id % len(network.neighbours(r.source))])
                    for r in requests]
    runs = {regime: fly(network, settings, f"astar/{regime}", requests) for regime in
            (Regime.PAD_FREE, Regime.LANDING_REPORT, Regime.ORACLE)}
    for less, more in ((Regime.PAD_FREE, Regime.LANDING_REPORT), (Regime.LANDING_REPORT, Regime.ORACLE),
                       (Regime.PAD_FREE, Regime.ORACLE)):
        same = pad_assignments(runs[less]) == pad_assignments(runs[more])
        later = [fast.request.id for slow, fast in zip(runs[less].outcomes, runs[more].outcomes)
                 if fast.delivery_s > slow.delivery_s + 1e-6]
        assert not (same and later), (less, more, later)


def test_a_drone_can_lose_to_more_information_when_its_pad_changes(base_settings):
    """The instance the property test explains: on two-pad N5, the oracle gives drone 16 the
    pad that frees first, so drone 0 behind it gets the other and lands later than with
    the landing report, where drone 16 had been granted before that pad's stay was known."""
    settings, network = paced(base_settings.with_values(seed=3), 1.0)
    requests = dispatch_requests(network, 19, seed=3)
    report = fly(network, settings, "astar/landing-report", requests)
    oracle = fly(network, settings, "astar/oracle", requests)
    assert pad_assignments(report)["N5"][2:4] == [(16, 0), (0, 1)]
    assert pad_assignments(oracle)["N5"][2:4] == [(16, 1), (0, 0)]
    assert oracle.outcomes[16].delivery_s < report.outcomes[16].delivery_s
    assert oracle.outcomes[0].delivery_s > report.outcomes[0].delivery_s


@pytest.mark.parametrize("speed", [0.06, 0.10])
def test_a_long_input_window_makes_predictions_late_not_failed(base_settings, speed):
    """The paper's longest input, 12.5 s, is more than a fifth of every segment: the
    prediction waits for a full window (late) instead of failing; a segment that lands
    before its window fills is counted as missed."""
    predict = pytest.importorskip("epds.ecp.predict")
    from epds.composition import EcpSegmentPredictor
    from epds.ecp.baselines import LinearExtrapolation, NominalCurrent
    from epds.ecp.data import load_config
    from epds.ecp.energy import energy_model_from_config

    config = load_config()
    energy = energy_model_from_config(config)
    nominal = NominalCurrent(2.0, 0.0, "Bitcraze hover figure")
    linear = EcpSegmentPredictor(predict.EnergyPredictor(LinearExtrapolation(125), energy, nominal, config))
    assert linear.window_samples == 125
    settings, network = paced(base_settings.with_values(speed_mps=speed), 100.0)
    requests = dispatch_requests(network, 12, seed=4)
    backend = ReplayBackend(network, speed_mps=speed, seed=0)
    result = simulate(network, requests, approach_name="epds", settings=settings, backend=backend, predictor=linear)
    summary = result.summary
    flights = [leg.flight_s for o in result.outcomes for leg in o.legs]
    too_short = sum(f <= 12.5 for f in flights)
    assert summary["predictions"] + summary["missed_predictions"] == len(flights)
    assert summary["missed_predictions"] == too_short
    assert summary["failed_predictions"] == 0
    assert summary["late_predictions"] == summary["predictions"] > 0
    assert all(0.2 * f < 12.5 for f in flights)
    made = [e for e in result.log if e.kind.value == "prediction"]
    assert len(made) == summary["predictions"]


def test_a_time_scale_replaces_the_recharge_per_stop(base_settings, tmp_path):
    fixed = base_settings.with_values(charge_time_scale=3.0)
    assert fixed.stop_recharge_s is None
    settings, network = load_run("cbd7", fixed)
    assert settings.charge_time_scale == 3.0 and network.drone == settings.drone
    again, _ = load_run("cbd7", load_run("cbd7", base_settings)[0])
    assert again.charge_time_scale == pytest.approx(load_run("cbd7", base_settings)[0].charge_time_scale, rel=1e-12)
    text = open(base_settings.source).read().replace("stop_recharge_s = 150.0",
                                                      "stop_recharge_s = 150.0\ncharge_time_scale = 2.0")
    both = tmp_path / "simulation.toml"
    both.write_text(text)
    with pytest.raises(ConfigError, match="not both"):
        load_settings(both)

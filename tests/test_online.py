"""The online re-optimiser (epds.optimum.online): the offline optimum when everything is known at
once, never a held pad, and the schedule flown by the delivery simulation exactly."""

from __future__ import annotations

from dataclasses import replace

import pytest

from epds.composition import Regime, approach
from epds.composition.approaches import PLANNERS, approach_names
from epds.core.errors import ConfigError
from epds.optimum import build_instance, load_optimum_config, solve_optimum
from epds.optimum.online import online_config, reoptimise
from epds.simulation import DELIVERED, load_network, load_settings, run_requests, simulate

WORK_LIMIT = 0.5
"""Small enough to keep the tests fast; the tiny instances below are proven optimal well within it."""


@pytest.fixture(scope="module")
def city():
    settings = load_settings()
    return settings, load_network("cbd7", settings)


@pytest.fixture(scope="module")
def config():
    return online_config(replace(load_optimum_config(), online_work_limit=WORK_LIMIT))


def staggered(network, settings, drones: int, interval_s: float):
    """Requests released ``interval_s`` apart: several events under either regime."""
    return [replace(r, release_s=n * interval_s) for n, r in enumerate(run_requests(network, settings, drones))]


def disjoint_per_pad(outcomes, hold_s: float) -> bool:
    spans: dict[tuple[str, int], list[tuple[float, float]]] = {}
    for o in outcomes:
        for leg in o.legs:
            end = leg.landing_s + max(leg.recharge_s, hold_s)
            spans.setdefault((leg.dst, leg.pad), []).append((leg.landing_s, end))
    for intervals in spans.values():
        intervals.sort()
        if any(later[0] < earlier[1] - 1e-9 for earlier, later in zip(intervals, intervals[1:])):
            return False
    return True


def test_oracle_with_every_release_at_once_is_the_offline_optimum(city, config):
    settings, network = city
    instance = build_instance(network, run_requests(network, settings, 4), settings)
    offline = solve_optimum(instance, config)
    assert offline.optimal
    online = reoptimise(instance, config, Regime.ORACLE)
    assert len(online.solve_s) == 1
    average = sum(o.delivery_s for o in online.delivered) / len(online.delivered)
    assert [o.path for o in online.delivered] == [o.path for o in offline.delivered]
    assert offline.average_delivery_s - 1e-9 <= average <= offline.average_delivery_s \
        + 2 * config.resolution_s * instance.most_legs


@pytest.mark.parametrize("regime", [Regime.ORACLE, Regime.LANDING_REPORT])
def test_online_never_lands_on_a_held_pad_and_flies_as_scheduled(city, regime):
    """With the shipped solver settings, as ``simulate`` runs it."""
    settings, network = city
    config = online_config(load_optimum_config())
    requests = staggered(network, settings, 5, 20.0)
    instance = build_instance(network, requests, settings)
    schedule = reoptimise(instance, config, regime)
    assert len(schedule.solve_s) >= len({r.release_s for r in requests})
    assert all(o.status == DELIVERED for o in schedule.outcomes)
    assert disjoint_per_pad(schedule.outcomes, config.resolution_s)
    result = simulate(network, requests, approach_name=f"online/{regime}", settings=settings)
    flown = {o.request.id: o for o in result.outcomes}
    for planned in schedule.outcomes:
        real = flown[planned.request.id]
        assert real.status == DELIVERED and real.hover_s == 0.0
        assert real.delivery_s == pytest.approx(planned.delivery_s, abs=1e-6)
    assert disjoint_per_pad(result.outcomes, config.resolution_s)
    assert result.summary["solves"] == len(schedule.solve_s)


def test_landing_report_solves_at_landings_and_repeats_exactly(city, config):
    settings, network = city
    instance = build_instance(network, run_requests(network, settings, 4), settings)
    oracle = reoptimise(instance, config, Regime.ORACLE)
    report = reoptimise(instance, config, Regime.LANDING_REPORT)
    landings = {leg.landing_s for o in report.outcomes for leg in o.legs[:-1]}
    assert len(oracle.solve_s) == 1 and len(report.solve_s) > 1
    assert len(report.solve_s) <= 1 + len(landings) + len(instance.requests)
    assert reoptimise(instance, config, Regime.LANDING_REPORT).outcomes == report.outcomes


def test_online_names_parse_and_stay_apart_from_the_planners():
    assert approach_names("online/oracle, online/landing-report, astar") == (
        "online/oracle", "online/landing-report", "astar")
    assert approach("online/landing-report").regime is Regime.LANDING_REPORT
    assert "online" not in PLANNERS
    assert approach("online/oracle").replay_only and not approach("epds").replay_only
    with pytest.raises(ConfigError):
        approach("online/predicted")


def test_a_backend_other_than_the_replay_is_refused(city):
    settings, network = city

    class Elsewhere:
        name = "physics"

    with pytest.raises(ConfigError, match="replay only"):
        simulate(network, run_requests(network, settings, 3), approach_name="online/landing-report",
                 settings=settings, backend=Elsewhere())

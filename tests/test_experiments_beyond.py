"""The experiments' rows beyond the paper (issue 33): gap rows, the never-worse check, the load sweep.

Hand-built records with answers worked out by hand; the whole chain runs in tests/test_experiments.py.
"""

from __future__ import annotations

import math

import pytest

from epds.core.errors import ConfigError
from epds.experiments import delivery, gap, load
from epds.experiments.config import load_config
from epds.experiments.units import plan_units
from epds.core.paths import shipped


def _record(seed: int, runs: dict[str, float], params: dict | None = None, **result) -> dict:
    return {"family": "x", "params": params or {"network": "cbd7", "drones": 5}, "seed": seed,
            "result": {"runs": {name: {"delivery_s": value, "delivered": 5, "requests": 5}
                                for name, value in runs.items()},
                       **result}, "timing": {"optimum": {"solve_s": 1.0}}}


def test_gap_rows_hold_the_new_approaches_with_their_exact_ratios():
    optimum = {"status": "OPTIMAL", "optimal": True, "average_delivery_s": 100.0, "lower_bound_s": 100.0,
               "delivered": 5, "replayed": True}
    base = {name: 120.0 for name in gap.GAP_VARIANTS}
    records = [_record(0, {**base, "pad-aware/oracle": 102.0, "astar/oracle/shortest-stay": 110.0}, optimum=optimum),
               _record(1, {**base, "pad-aware/oracle": 104.0, "astar/oracle/shortest-stay": 101.0}, optimum=optimum)]
    variants = gap.gap_variants({"new_approaches": ["pad-aware/oracle", "astar/oracle/shortest-stay"]})
    rows = gap.gap_rows(records, variants)
    assert [r["approach"] for r in rows] == list(variants)
    new = {r["approach"]: r["ratio"] for r in rows[len(gap.GAP_VARIANTS):]}
    assert new == pytest.approx({"pad-aware/oracle": 1.03, "astar/oracle/shortest-stay": 1.055})
    best = gap.best_of(rows, ("pad-aware/oracle", "astar/oracle/shortest-stay"))
    assert list(best) == [("cbd7", 5)] and best[("cbd7", 5)]["approach"] == "pad-aware/oracle"


def test_never_worse_counts_the_runs_where_the_oracle_is_later():
    params = [{"network": "cbd7", "drones": 10, "speed_mps": 0.06, "stop_recharge_s": s} for s in (50.0, 150.0)]
    records = [
        _record(0, {"astar/oracle": 100.0, "astar/landing-report": 103.0, "epds/oracle": 90.0,
                    "epds/landing-report": 90.0}, params[0]),
        _record(1, {"astar/oracle": 105.0, "astar/landing-report": 104.0, "epds/oracle": 80.0,
                    "epds/landing-report": 81.0}, params[0]),
        _record(0, {"astar/oracle": 50.0, "astar/landing-report": 52.0, "epds/oracle": 71.0,
                    "epds/landing-report": 70.0 + 1e-9}, params[1]),
    ]
    rows = delivery.never_worse(records, (("astar", "fcfs"), ("epds", "fcfs")))
    by = {(r["planner"], r["discipline"]): r for r in rows}
    assert [(r["planner"], r["discipline"]) for r in rows] == [("astar", "fcfs"), ("epds", "fcfs"), ("all", "fcfs")]
    assert by[("astar", "fcfs")]["paired_runs"] == 3 and by[("astar", "fcfs")]["exceptions"] == 1  # +1 s in seed 1
    assert by[("astar", "fcfs")]["oracle_minus_landing_report_s"] == pytest.approx((-3.0 + 1.0 - 2.0) / 3)
    assert by[("epds", "fcfs")]["exceptions"] == 1  # 90 = 90 is no exception; 71 against 70 is
    assert by[("all", "fcfs")]["paired_runs"] == 6 and by[("all", "fcfs")]["exceptions"] == 2


def test_never_worse_pairs_only_runs_with_both_regimes_of_a_discipline():
    records = [_record(0, {"astar/oracle/shortest-stay": 10.0, "astar/landing-report/shortest-stay": 9.0,
                           "astar/oracle": 1.0})]
    rows = delivery.never_worse(records, (("astar", "fcfs"), ("astar", "shortest-stay")))
    assert [(r["planner"], r["discipline"], r["paired_runs"], r["exceptions"]) for r in rows] == [
        ("astar", "fcfs", 0, 0), ("astar", "shortest-stay", 1, 1), ("all", "fcfs", 0, 0),
        ("all", "shortest-stay", 1, 1)]
    assert math.isnan(rows[0]["oracle_minus_landing_report_s"])


def test_the_regime_rows_beyond_the_paper_follow_the_configuration():
    grid = {"disciplines": ["bounded-wait"], "new_planners": ["pad-aware"]}
    new = delivery.new_regime_variants(grid)
    assert new == tuple(f"{p}/{r}/bounded-wait" for p in ("astar", "epds") for r in delivery.REGIME_ORDER) + tuple(
        f"pad-aware/{r}" for r in delivery.REGIME_ORDER)
    assert delivery.regime_variants(grid)[:8] == delivery.REGIME_VARIANTS


def test_the_load_units_span_networks_loads_and_seeds():
    config = load_config(shipped("configs", "experiments.toml"), quick=True)
    units = plan_units(config, ("load",))
    grid = config["load"]
    loads = [u for u in units if u.family == "load"]
    assert len(loads) == len(grid["networks"]) * len(grid["drones_per_pad"]) * len(config.seeds)
    assert {u.key for u in loads} >= {"load/network=cbd7,drones_per_pad=4,seed=0"}
    assert units[0].family == "scheduler"


def test_load_rows_reduce_against_astar_and_epds_paired_by_seed():
    grid = {"new_approaches": ["pad-aware/oracle"]}
    records = [_record(seed, {"astar": 100.0, "epds": 80.0, "pad-aware/oracle": value},
                       {"network": "cbd7", "drones_per_pad": 2.0}, drones=20, lower_bound_s=10.0)
               for seed, value in ((0, 60.0), (1, 70.0))]
    rows = load.load_rows(records, grid)
    mine = next(r for r in rows if r["variant"] == "pad-aware/oracle")
    assert mine["drones"] == 20 and mine["seeds"] == 2
    assert mine["reduction_vs_astar_pct"] == pytest.approx(35.0)  # (40 + 30) / 2
    assert mine["reduction_vs_epds_pct"] == pytest.approx((25.0 + 12.5) / 2)


def test_the_advantage_starts_at_the_first_significant_load_and_ends_where_the_run_breaks():
    def rows(lows):
        return [{"network": "n", "variant": "v", "drones_per_pad": x, "reduction_vs_epds_pct_low": low}
                for x, low in zip((0.5, 1.0, 2.0, 4.0, 8.0), lows)]

    assert load.advantage_span(rows((-1.0, 0.1, 0.2, 0.3, 0.4)), "n", "v", "epds") == (1.0, 8.0)
    assert load.advantage_span(rows((1.0, -1.0, 2.0, 3.0, -1.0)), "n", "v", "epds") == (0.5, 0.5)
    assert load.advantage_span(rows((0.0, -1.0, math.nan, None, -0.5)), "n", "v", "epds") is None
    assert load.drones_for(53, 0.5) == 27 and load.drones_for(10, 8.0) == 80


@pytest.mark.parametrize("section, bad", [("gap", "pad-aware/sometimes"), ("load", "astra/oracle"),
                                          ("gap", "astar/oracle"), ("load", "epds")])
def test_a_bad_or_paper_name_in_new_approaches_is_a_config_error_naming_it(tmp_path, section, bad):
    text = shipped("configs", "experiments.toml").read_text()
    start = text.index(f"[{section}]")
    at = text.index("new_approaches = [", start)
    edited = text[:at] + f'new_approaches = ["{bad}", ' + text[at + len("new_approaches = ["):]
    path = tmp_path / "bad.toml"
    path.write_text(edited)
    with pytest.raises(ConfigError, match=f"\\[{section}\\] new_approaches.*'{bad}'"):
        load_config(path)


def test_an_unknown_new_planner_of_the_regimes_is_a_config_error(tmp_path):
    text = shipped("configs", "experiments.toml").read_text().replace('new_planners = ["pad-aware", "pad-aware-promised"]',
                                                                      'new_planners = ["astar"]')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match="new_planners: 'astar'"):
        load_config(path)


def test_an_online_row_is_flown_and_timed_by_its_own_run():
    """``online/...`` has no planner's composition to time: its execution time is its run's own
    planning and solves, and its row is the run ``epds simulate`` gives."""
    from epds.experiments import delivery
    from epds.optimum import load_optimum_config
    from epds.simulation import simulate

    context = {"dataset": None}
    prepared = delivery.point(context, "cbd7", 3, 0)
    result, timing = delivery.compare(context, "cbd7", 3, 0, ("astar", "online/oracle"), predictor=None,
                                      prepared=prepared)
    net, run_settings, requests = prepared
    flown = simulate(net, requests, approach_name="online/oracle", settings=run_settings)
    alone, alone_outcomes = flown.summary, flown.outcomes
    assert result["runs"]["online/oracle"]["delivery_s"] == alone["average_delivery_s"]
    rounding = 2 * load_optimum_config().resolution_s * sum(len(o.path) - 1 for o in alone_outcomes)
    assert result["runs"]["online/oracle"]["delivery_s"] <= result["runs"]["astar"]["delivery_s"] + rounding
    assert timing["runs"]["online/oracle"]["execution_s"] > 0.0

"""``epds bench --approaches``: added approaches' rows, their paired reductions, and refusals."""

import math

import pytest

from epds.core.stats import interval95
from epds.simulation import load_settings
from epds.simulation.delivery_bench import _run, bench_runs, delivery_comparison, delivery_lines

ADDED = ("pad-aware/oracle", "astar/pad-free/shortest-stay")
DEFAULT_VARIANTS = ["epds", "epds[recorded]", "astar", "dijkstra", "astar/pad-free", "astar/oracle"]


def _compare(seeds: int, approaches=ADDED) -> dict[str, dict]:
    rows = delivery_comparison(load_settings(), None, networks=("cbd7",), drones=(4,), seeds=seeds,
                               approaches=approaches)
    return {row["variant"]: row for row in rows}


def test_one_seed_reductions_follow_from_the_rows_own_delivery_times():
    rows = _compare(1)
    assert list(rows) == [*DEFAULT_VARIANTS, *ADDED]
    for name in ADDED:
        row = rows[name]
        for reference in ("astar", "epds"):
            expected = 100.0 * (1.0 - row["average_delivery_s"] / rows[reference]["average_delivery_s"])
            assert row[f"reduction_vs_{reference}_pct"] == pytest.approx(expected, rel=1e-12, abs=1e-12)
            assert math.isnan(row[f"reduction_vs_{reference}_pct_ci95"])
        assert "reduction_vs_dijkstra_pct" not in row
    assert "reduction_vs_epds_pct" not in rows["epds"]


def test_reductions_are_paired_by_the_same_seeds_as_the_other_rows():
    from epds.simulation import load_run

    rows = _compare(2, ADDED[:1])
    settings, network = load_run("cbd7", load_settings(), None)
    per_seed = {name: [_run(network, settings, 4, seed, name)["average_delivery_s"] for seed in range(2)]
                for name in ("astar", "epds", ADDED[0])}
    added = rows[ADDED[0]]
    assert (added["average_delivery_s"], added["average_delivery_s_ci95"]) == interval95(per_seed[ADDED[0]])
    for reference in ("astar", "epds"):
        assert rows[reference]["average_delivery_s"] == interval95(per_seed[reference])[0]
        paired = [100.0 * (1.0 - a / r) for a, r in zip(per_seed[ADDED[0]], per_seed[reference])]
        assert (added[f"reduction_vs_{reference}_pct"], added[f"reduction_vs_{reference}_pct_ci95"]) == \
            interval95(paired)
    lines = delivery_lines(list(rows.values()), 2)
    assert "vs EPDS %" in lines[2] and lines[-1].split()[2] == ADDED[0]


def test_without_approaches_the_comparison_has_only_its_own_rows():
    rows = delivery_comparison(load_settings(), None, networks=("cbd7",), drones=(4,), seeds=1)
    assert [row["variant"] for row in rows] == DEFAULT_VARIANTS
    assert not any("reduction_vs_epds_pct" in row for row in rows)
    assert "vs EPDS" not in "\n".join(delivery_lines(rows, 1))


def test_the_progress_total_counts_each_added_approach_on_every_network_drone_count_and_seed():
    assert bench_runs(3, with_model=False, approaches=ADDED) - bench_runs(3, with_model=False) == 2 * 3 * 2 * 3


@pytest.mark.parametrize("names", ["astar/bogus", "pad-aware/oracle,pad-aware/oracle", "astar/oracle", ""])
def test_a_bad_approach_is_refused_before_any_run(names, capsys):
    from epds.cli import main

    assert main(["bench", "--approaches", names, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--approaches" in err


def test_an_unknown_approach_is_answered_with_the_approach_forms(capsys):
    from epds.cli import main
    from epds.composition.approaches import describe_approaches

    assert main(["bench", "--approaches", "astar/bogus"]) == 2
    assert describe_approaches() in capsys.readouterr().err


def test_the_docstring_examples_run():
    import doctest

    from epds.composition import approaches
    from epds.simulation import delivery_bench

    for module in (approaches, delivery_bench):
        result = doctest.testmod(module, raise_on_error=False)
        assert result.attempted > 0 and result.failed == 0


def test_a_faster_pace_shortens_every_stop_and_so_every_delivery():
    """``--stop-recharge-s`` sets the pads' pace the comparison runs at: 50 s a stop recharges a
    third as long as 150 s, so the same requests and flights are delivered sooner."""
    settings = load_settings()
    slow, fast = (delivery_comparison(settings.with_values(stop_recharge_s=pace), None, networks=("cbd7",),
                                      drones=(4,), seeds=1) for pace in (150.0, 50.0))
    for before, after in zip(slow, fast):
        assert before["variant"] == after["variant"]
        assert after["average_delivery_s"] < before["average_delivery_s"]
        assert after["average_charging_s"] < before["average_charging_s"]

"""Experiment 9, the gap to the optimum: every approach's average delivery time over the best any
scheduler could reach.

A unit dispatches one seed's requests on one network and flies every planner under every
information regime on them (the same requests and replayed flights, as in experiment 8).
Then it solves, for the same requests, the paths of every planner, the same replayed flights
and their stays known exactly, the joint take-off and pad schedule of least average delivery
time with CP-SAT (:mod:`epds.optimum`, free order, stopped by its deterministic work limit so
that a unit repeats exactly). A ratio is an approach's average delivery
time over that schedule's, paired by seed; where the solver stopped at its limit, the
schedule found is the best known, not a proven optimum, and the ratio to the proven lower
bound is given as well. No approach can do better than the bound: a run below it would be a
fault of the model or of the simulation, and is counted (``below_bound``). Every schedule is
also flown by the delivery simulation itself (:func:`epds.optimum.replay`), and the report
counts those it flew exactly as solved (``replayed``).

Seeds whose requests an approach and the optimum do not deliver alike (a recorded crash
drawn for one path and not another) are left out of that approach's ratio and counted.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import replace

from epds.experiments import delivery
from epds.experiments.stats import flatten, interval

GAP_PLANNERS = ("astar", "dijkstra", "bellman-ford", "epds")
GAP_VARIANTS = tuple(f"{planner}/{regime}" for planner in GAP_PLANNERS for regime in delivery.REGIME_ORDER)
GAP_NAMES = ("network", "drones")
CLOSED_MIN_EXCESS = 0.01
"""A baseline within 1 % of the optimum has no gap worth sharing out."""
BOUND_TOLERANCE_S = 1e-6
"""A run counts as below the bound only when it is lower by more than float noise."""


def gap_variants(grid: dict) -> tuple[str, ...]:
    """Every row of experiment 9: each planner under each regime, then ``[gap] new_approaches``
    (beyond the paper)."""
    return GAP_VARIANTS + tuple(grid["new_approaches"])


def gap_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    """Every approach flown, then the optimum of the same instance solved."""
    from epds.optimum import OptimumError, ReplayMismatch, build_instance, load_optimum_config, replay, solve_optimum

    p, grid = unit["params"], context["config"]["gap"]
    prepared = delivery.point(context, p["network"], p["drones"], unit["seed"])
    net, run_settings, requests = prepared
    result, timing = delivery.compare(context, p["network"], p["drones"], unit["seed"], gap_variants(grid),
                                      predictor=delivery.scheduler_predictor(context), prepared=prepared)
    solver = replace(load_optimum_config(), time_limit_s=float(grid["time_limit_s"]),
                     work_limit=float(grid["work_limit"]), workers=int(grid["workers"]))
    instance = build_instance(net, requests, run_settings)
    try:
        found = solve_optimum(instance, solver)
    except OptimumError as error:
        result["optimum"] = {"status": "none", "message": str(error)}
        timing["optimum"] = {"solve_s": None}
        return result, timing
    try:
        replay(found, instance)
        replayed = True
    except ReplayMismatch:
        replayed = False
    result["optimum"] = {"status": found.status, "optimal": found.optimal,
                         "average_delivery_s": found.average_delivery_s, "lower_bound_s": found.lower_bound_s,
                         "delivered": len(found.delivered), "options": found.options, "replayed": replayed}
    timing["optimum"] = {"solve_s": found.solve_s}
    return result, timing


def _optimum(record: dict) -> dict | None:
    found = record["result"].get("optimum", {})
    return found if found.get("status") not in (None, "none") else None


def gap_rows(records: list[dict], variants: tuple[str, ...] = GAP_VARIANTS) -> list[dict]:
    """Per point and approach of ``variants``: the ratio to the optimum found and to the proven bound (mean and
    95 % interval over seeds), how many seeds were solved to proven optimality, the median
    solve time, and how many runs fell below the bound (none may)."""
    rows = []
    for point, cell in delivery.group(records, GAP_NAMES).items():
        solved = [_optimum(r) for r in cell]
        solve_times = [r["timing"]["optimum"]["solve_s"] for r in cell
                       if r["timing"].get("optimum", {}).get("solve_s") is not None]
        common = {**dict(zip(GAP_NAMES, point)), "seeds": len(cell),
                  "solved": sum(o is not None for o in solved),
                  "optimal": sum(bool(o and o["optimal"]) for o in solved),
                  "optimal_share": sum(bool(o and o["optimal"]) for o in solved) / len(cell),
                  "replayed": sum(bool(o and o["replayed"]) for o in solved),
                  "median_solve_s": statistics.median(solve_times) if solve_times else math.nan}
        common.update(flatten("optimum_s", interval([o["average_delivery_s"] for o in solved if o])))
        common.update(flatten("lower_bound_s", interval([o["lower_bound_s"] for o in solved if o])))
        for variant in variants:
            ratios, bound_ratios, below, unmatched = [], [], 0, 0
            for record, found in zip(cell, solved):
                run = record["result"]["runs"].get(variant)
                if run is None or found is None:
                    continue
                if run["delivered"] != found["delivered"]:
                    unmatched += 1
                    continue
                ratios.append(run["delivery_s"] / found["average_delivery_s"])
                bound_ratios.append(run["delivery_s"] / found["lower_bound_s"])
                below += run["delivery_s"] < found["lower_bound_s"] - BOUND_TOLERANCE_S
            row = {**common, "approach": variant}
            row.update(flatten("ratio", interval(ratios)))
            row.update(flatten("ratio_to_bound", interval(bound_ratios)))
            row["below_bound"] = below
            row["unmatched_seeds"] = unmatched
            rows.append(row)
    return rows


def best_of(rows: list[dict], approaches: tuple[str, ...]) -> dict[tuple, dict]:
    """Per point, the row of ``approaches`` with the least mean ratio to the optimum (the first
    of them on a tie; points where none has a finite ratio are left out)."""
    best: dict[tuple, dict] = {}
    for row in rows:
        if row["approach"] not in approaches or not math.isfinite(row["ratio"]):
            continue
        key = tuple(row[n] for n in GAP_NAMES)
        if key not in best or row["ratio"] < best[key]["ratio"]:
            best[key] = row
    return dict(sorted(best.items()))


def closed_share(rows: list[dict], ours: str, baseline: str) -> dict[tuple, float]:
    """Per point, the share of ``baseline``'s excess over the optimum that ``ours`` removes:
    (baseline ratio - our ratio) / (baseline ratio - 1), on the mean ratios; negative where ours
    is farther from the optimum than the baseline; NaN where the baseline is within
    ``CLOSED_MIN_EXCESS`` of the optimum, which leaves too little to share out."""
    shares = {}
    for row in rows:
        if row["approach"] != baseline:
            continue
        key = tuple(row[n] for n in GAP_NAMES)
        mine = next(r for r in rows if r["approach"] == ours and tuple(r[n] for n in GAP_NAMES) == key)
        excess = row["ratio"] - 1.0
        shares[key] = (row["ratio"] - mine["ratio"]) / excess if excess > CLOSED_MIN_EXCESS else math.nan
    return shares


def paired_excess(records: list[dict], ours: str, baseline: str) -> dict:
    """How much closer to the optimum ``ours`` is than ``baseline``: per seed, the mean over the
    points of (baseline's ratio - ours), then the interval over seeds."""
    by_seed: dict[int, list[float]] = {}
    for record in records:
        found = _optimum(record)
        runs = record["result"].get("runs", {})
        if found is None or ours not in runs or baseline not in runs:
            continue
        if runs[ours]["delivered"] != found["delivered"] or runs[baseline]["delivered"] != found["delivered"]:
            continue
        optimum = found["average_delivery_s"]
        by_seed.setdefault(record["seed"], []).append(
            (runs[baseline]["delivery_s"] - runs[ours]["delivery_s"]) / optimum)
    return interval([statistics.fmean(v) for v in by_seed.values()])

"""Experiment 9: every approach's average delivery time against the exact schedule of its requests."""

from __future__ import annotations

import math

from epds.composition import approach
from epds.experiments.claims import Claim, Estimate, finite
from epds.experiments.gap import GAP_VARIANTS
from epds.experiments.report.markdown import column_cell, find_row, mean_cell, table
from epds.experiments.report.section import against_paper, figure_lines, reasons
from epds.planning import TIMELINE_PLANNERS

TITLE = "9. Gap to the optimum"


def _beyond_the_paper(built: dict, grid: dict) -> list[str]:
    """Per point, the best of the approaches beyond the paper against the issue's target ratio."""
    rows, target = built["rows"], grid["target_ratio"]
    claims = [Claim(f"Beyond the paper: the best new approach at {network} with {drones} drones ({row['approach']}) "
                    f"is within {target:g} of the optimum (issue 33's target)",
                    Estimate.column("its ratio to the optimum", row, "ratio", "", 3), "<",
                    Estimate.exact("the target", target, "", 2))
              for (network, drones), row in built["best_new"].items()]
    return ["", (f"**Beyond the paper** (issue 33; not the paper's approaches, which are the rows above them): "
                 f"{', '.join(built['new_approaches'])}, flown on the same requests and flights as rows of the "
                 "table above. Per point, the best of them (the least mean ratio) against the target "
                 f"{target:g}, beside A* with the landing report, EPDS and A* with the oracle:"), "",
            *table(("network", "drones", "best new approach", "its ratio", "A*, landing report", "EPDS (predicted)",
                    "A*, oracle"),
                   [[network, drones, row["approach"], column_cell(row, "ratio", 3),
                     *[column_cell(find_row(rows, network=network, drones=drones, approach=name), "ratio", 3)
                       for name in ("astar/landing-report", "epds/predicted", "astar/oracle")]]
                    for (network, drones), row in built["best_new"].items()]),
            "", *[c.line() for c in claims]]


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, grid = built["rows"], config["gap"]
    lines = figure_lines(built, "gap", "Gap to the optimum", (
        "For the same requests, the paths of every planner, the same replayed flights and every stay known "
        "exactly, CP-SAT solves the joint take-off and pad schedule of least average delivery time (`epds "
        f"optimum`, free order, at most {grid['work_limit']:g} units of CP-SAT's deterministic work and "
        f"{grid['workers']} worker per instance, so that every instance repeats exactly). "
        "Each approach's average delivery time is divided by that schedule's, seed by seed (mean ± 95 % over "
        "seeds); `to bound` divides by the proven lower bound instead, which is what the ratio would be if the "
        "solver had closed its gap. Where every instance of a point is solved to proven optimality the two "
        "agree up to the rounding of the integer model."))
    points = sorted({(r["network"], r["drones"]) for r in rows}, key=lambda p: (p[0] != "cbd7", p[0], p[1]))
    body = []
    for network, drones in points:
        for r in (r for r in rows if (r["network"], r["drones"]) == (network, drones)):
            name = r["approach"] if r["approach"] in GAP_VARIANTS else f"{r['approach']} (beyond the paper)"
            body.append([network, drones, name, column_cell(r, "ratio", 3),
                         column_cell(r, "ratio_to_bound", 3), f"{r['optimal']}/{r['seeds']}",
                         mean_cell(r["median_solve_s"], None, 2, "s"), r["below_bound"]])
    lines += table(("network", "drones", "approach", "ratio to optimum", "to bound", "proven optimal",
                    "median solve", "runs below bound"), body)
    below = sum(r["below_bound"] for r in rows if not _flies_other_paths(r["approach"]))
    detours = sum(r["below_bound"] for r in rows if _flies_other_paths(r["approach"]))
    unmatched = sum(r["unmatched_seeds"] for r in rows)
    solved = [r for r in rows if r["approach"] == rows[0]["approach"]]
    replayed, schedules = sum(r["replayed"] for r in solved), sum(r["solved"] for r in solved)
    lines += ["", (f"Runs below the proven bound: {below} (none may be) of the approaches whose paths are the "
                   f"options; {detours} of the pad-aware planners, which plan again over the pads' timelines as "
                   "they fly and may take paths no option holds, so the bound is not theirs. Seeds left out of a ratio because the "
                   f"approach and the optimum delivered different requests: {unmatched}. Schedules the delivery "
                   f"simulation flew exactly as solved (no hover, no failure, every take-off, landing and pad "
                   f"as scheduled): {replayed} of {schedules}."), ""]
    stand = []
    for network, drones in points:
        def ratio(name: str) -> str:
            return column_cell(find_row(rows, network=network, drones=drones, approach=name), "ratio", 3)
        shares = [built["closed"][b].get((network, drones), math.nan) for b in ("astar/pad-free",
                                                                                 "astar/landing-report")]
        stand.append([network, drones, ratio("astar/pad-free"), ratio("astar/landing-report"),
                      ratio("epds/predicted"), ratio("astar/oracle"),
                      *("n/a" if not finite(v) else f"{100 * v:.0f} %" for v in shares)])
    lines += ["Where EPDS stands between the no-prediction approaches and the optimum (ratios to the optimum; "
              "`closed`: the share of the baseline's excess over the optimum that EPDS removes, negative where "
              "EPDS is farther from the optimum than the baseline, n/a where the baseline is within 1 % of it):",
              "",
              *table(("network", "drones", "A*, pad-free", "A*, landing report", "EPDS (predicted)", "A*, oracle",
                      "closed vs pad-free", "closed vs landing report"), stand)]
    closer = {b: Estimate.of(f"the mean over the points of A*'s ratio ({b.split('/')[1]}) less EPDS's",
                             built["closer"][b], "", 3) for b in ("astar/pad-free", "astar/landing-report")}
    claims = [Claim("No approach delivers below the optimum's proven lower bound",
                    Estimate.exact("the number of runs below it", below), "=", Estimate.exact("", 0)),
              Claim("EPDS is closer to the optimum than A* with the pad-free rule", closer["astar/pad-free"], ">",
                    Estimate.exact("", 0.0)),
              Claim("EPDS is closer to the optimum than A* with the landing report", closer["astar/landing-report"],
                    ">", Estimate.exact("", 0.0))]
    oracle = [find_row(rows, network=n, drones=d, approach="astar/oracle") for n, d in points]
    worst = max((r for r in oracle if r), key=lambda r: r.get("ratio", 0.0), default={})

    def oracle_ratio(network: str, drones: int, approach: str) -> str:
        return column_cell(find_row(rows, network=network, drones=drones, approach=approach), "ratio", 3)

    lines += against_paper(
        "The paper compares EPDS with Dijkstra and A* only and gives no optimum: it does not say how far any of "
        "them is from the best schedule of its requests.",
        [f"over the {len(points)} points, EPDS's ratio to the optimum is "
         f"{closer['astar/pad-free'].value} below A*'s with the pad-free rule and "
         f"{closer['astar/landing-report'].value} below A*'s with the landing report; "
         f"{sum(r['optimal'] for r in rows if r['approach'] == 'astar/oracle')} of "
         f"{sum(r['seeds'] for r in rows if r['approach'] == 'astar/oracle')} instances were solved to proven "
         "optimality."], claims)
    return lines + _beyond_the_paper(built, grid) + reasons(
        "The optimum knows every flight and stay before anything flies, chooses among every planner's paths, and "
        "may hold a drone back or let a later one go first; the approaches keep first come, first served at "
        "every pad. So even with every stay known (`oracle`) an approach stays above it: "
        f"A* with the oracle is at {column_cell(worst, 'ratio', 3)} of the optimum at "
        f"{worst.get('network', 'n/a')} with {worst.get('drones', 'n/a')} drones, its widest point. What is left "
        "between the oracle and the optimum is the cost of the FCFS order and of the paths, not of the "
        "information. The paths matter most where few drones compete: with every stay known, the EPDS "
        "heuristic's paths are at "
        + "; ".join(f"{oracle_ratio(n, d, 'epds/oracle')} against A*'s {oracle_ratio(n, d, 'astar/oracle')} "
                    f"({n}, {d} drones)" for n, d in points[:2]) + ".",
        "Where the solver reached its limit the schedule found is the best known, not a proven optimum; "
        "the true ratio then lies between the ratio to the schedule found and the ratio to the bound.")


def _flies_other_paths(name: str) -> bool:
    """The approach plans its paths again as it flies (a planner of timelines), so its paths may
    lie outside the optimum's options and the bound does not hold for it."""
    return approach(name).planner in TIMELINE_PLANNERS

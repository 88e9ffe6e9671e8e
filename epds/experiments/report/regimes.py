"""Experiment 8: every approach taken apart by when a waiting drone learns of its pad."""

from __future__ import annotations

import math

from epds.experiments.claims import Claim, Estimate, finite
from epds.experiments.delivery import (BEYOND_BASELINES, REGIME_ORDER, REGIME_PLANNERS, REGIME_VARIANTS,
                                       family_variant, regime_families)
from epds.experiments.report.markdown import column_cell, find_row, percent, stats_cell, table
from epds.experiments.report.section import ZERO_PCT, against_paper, figure_lines, gain_claims, mean_of, reasons

TITLE = "8. Information regimes: when a waiting drone learns of its pad"
REGIME_LABELS = {"astar": "A*", "epds": "EPDS heuristic"}
PAIR_LABELS = {
    ("epds/predicted", "astar/pad-free"): "EPDS (heuristic, predicted) against A* with the pad-free rule",
    ("epds/predicted", "astar/landing-report"): "EPDS (heuristic, predicted) against A* with the landing report",
    ("astar/predicted", "astar/landing-report"): "prediction alone: A* predicted against A* with the landing report",
    ("epds/landing-report", "astar/landing-report"): "paths alone: the EPDS heuristic against A*, both landing report",
    ("astar/oracle", "astar/landing-report"): "perfect information: A* oracle against A* with the landing report",
    ("astar/landing-report", "astar/pad-free"): "the landing report against the pad-free rule, both A*",
}


def _variant_label(variant: str) -> str:
    planner, regime = variant.split("/")
    return f"{REGIME_LABELS[planner]}, {regime}"


BEYOND_LABELS = {"astar/landing-report": "A*, landing report", "epds/predicted": "EPDS"}


def _beyond_the_paper(built: dict, grid: dict) -> list[str]:
    """The rows beyond the paper (disciplines, new planners) against A* and EPDS, and the check that
    with the same planner and discipline the oracle is never later than the landing report."""
    new = regime_families(grid)[len(REGIME_PLANNERS):]
    lines = ["", ("**Beyond the paper** (issue 33; not the paper's approaches): each planner and pad discipline "
                  "under every regime, reduction of the average delivery time, % (per seed the mean over the "
                  "points, then mean ± 95 % over seeds), against A* with the landing report and against EPDS:"), ""]
    body = [[planner, discipline, *[stats_cell(built["beyond"][family_variant(planner, regime, discipline)][base])
                                    for base in BEYOND_BASELINES for regime in REGIME_ORDER]]
            for planner, discipline in new]
    lines += table(("planner", "discipline", *[f"{regime} vs {BEYOND_LABELS[base]}" for base in BEYOND_BASELINES
                                               for regime in REGIME_ORDER]), body)
    lines += ["", ("Never worse with more information: with the same planner and discipline, the oracle's average "
                   "delivery time less the landing report's over every paired run (points × seeds; s, mean ± 95 %; "
                   "negative: the oracle is sooner), and the exceptions, runs where the oracle is later "
                   "(`regimes_never_worse.csv`):"), ""]
    lines += table(("planner", "discipline", "paired runs", "oracle − landing report (s)", "exceptions"),
                   [[r["planner"], r["discipline"], r["paired_runs"],
                     column_cell(r, "oracle_minus_landing_report_s"), r["exceptions"]] for r in built["never_worse"]])
    return lines


def headline(built: dict, config: dict) -> list[str]:
    """The table under the report's headline: each comparison over every point and at the slow, fast-recharge corner."""
    speed, recharge = built["corner"]
    body = [[PAIR_LABELS[pair], f"{stats_cell(built['overall'][f'{pair[0]} vs {pair[1]}'])} %",
             f"{stats_cell(built['at_corner'][f'{pair[0]} vs {pair[1]}'])} %"] for pair in PAIR_LABELS]
    return [("Experiment 8 takes the approaches apart by information regime (reduction of the average delivery "
             "time, %, paired by seed; per seed the mean over the points):"), "",
            *table(("comparison", "every point", f"{100 * speed:g} cm/s, {recharge:g} s recharge per stop"), body),
            ""]


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, effects = built["rows"], built["effects"]
    paper, paper_long = (config["paper"]["delivery_reduction_pct"],
                         config["paper"]["long_distance_fast_recharge_reduction_pct"])
    lines = figure_lines(built, "regimes", "Information regimes", (
        "When a waiting drone learns how long the drone ahead will hold its pad: `pad-free` when that drone has "
        "recharged to 4.15 V and left (the paper's testbed), `landing-report` when it lands (the paper's "
        "reactive baseline), `predicted` from the Bi-LSTM's prediction during its flight (Algorithm 2), "
        "`oracle` exactly, when the plan is made. Each with A* and with the EPDS heuristic, on the same "
        "requests and replayed flights. Average delivery time, s (mean ± 95 % over seeds):"),
        data_note="; the effects below: `regime_effects.csv`")
    points = sorted({(r["network"], r["drones"], r["speed_mps"], r["stop_recharge_s"]) for r in rows},
                    key=lambda p: (p[0] != "cbd7", p[0], p[1], -p[2], -p[3]))

    def at(variant: str, point: tuple) -> dict:
        return find_row(rows, network=point[0], drones=point[1], speed_mps=point[2], stop_recharge_s=point[3],
                     variant=variant)

    def effect(point: tuple) -> dict:
        return find_row(effects, network=point[0], drones=point[1], speed_mps=point[2], stop_recharge_s=point[3])

    def point_cells(point: tuple) -> list[str]:
        return [point[0], str(point[1]), f"{100 * point[2]:g}", f"{point[3]:g}"]

    lines += table(("network", "drones", "cm/s", "recharge (s)", *[_variant_label(v) for v in REGIME_VARIANTS]),
                   [[*point_cells(p), *[column_cell(at(v, p), "delivery_s") for v in REGIME_VARIANTS]]
                    for p in points])

    def share(value: float) -> str:
        return "n/a" if not finite(value) else f"{100 * value:.0f} %"

    lines += ["", ("Effects, % reduction of the average delivery time paired by seed: EPDS (heuristic with "
                   "prediction) against A* under each no-prediction regime; prediction alone (A*, predicted against "
                   "landing report); the EPDS heuristic's paths alone (against A*, landing report); and the share "
                   "of the oracle's gain over the landing report that prediction achieves, with each planner (a "
                   "ratio of two small differences where the oracle gains well under 1 %, so noise there):"), ""]
    lines += table(("network", "drones", "cm/s", "recharge (s)", "EPDS vs A* pad-free", "EPDS vs A* landing report",
                    "prediction (A*)", "paths (landing report)", "oracle share (A*)", "oracle share (EPDS)"),
                   [[*point_cells(p), column_cell(effect(p), "epds_vs_astar_pad-free_pct"),
                     column_cell(effect(p), "epds_vs_astar_landing-report_pct"),
                     column_cell(effect(p), "prediction_astar_vs_landing-report_pct"),
                     column_cell(effect(p), "paths_landing-report_pct"),
                     share(effect(p).get("oracle_share_astar_vs_landing-report", math.nan)),
                     share(effect(p).get("oracle_share_epds_vs_landing-report", math.nan))] for p in points])
    overall, corner = built["overall"], built["at_corner"]
    speed, recharge = built["corner"]

    def over(pair: tuple, at_corner: bool = False) -> Estimate:
        stats = (corner if at_corner else overall)[f"{pair[0]} vs {pair[1]}"]
        where = f"at {100 * speed:g} cm/s and {recharge:g} s" if at_corner else "over every point"
        return Estimate.of(f"the reduction {where}", stats, "%")

    claims = [
        *gain_claims("EPDS is below A* with the pad-free rule", over(("epds/predicted", "astar/pad-free")), paper),
        *gain_claims("EPDS is below A* with the landing report", over(("epds/predicted", "astar/landing-report")),
                     paper),
        *gain_claims(f"At {100 * speed:g} cm/s with a {recharge:g} s recharge per stop EPDS is below A* with the "
                     "landing report", over(("epds/predicted", "astar/landing-report"), True), paper_long),
        Claim("Prediction alone lowers the delivery time (A*, predicted against landing report)",
              over(("astar/predicted", "astar/landing-report")), ">", ZERO_PCT),
        Claim("The EPDS heuristic's paths alone lower the delivery time (against A*, landing report)",
              over(("epds/landing-report", "astar/landing-report")), ">", ZERO_PCT),
    ]
    worse = {pair: sum(e[f"worse_{pair[1]}_than_{pair[0]}"] for e in effects) for pair in
             (("pad-free", "landing-report"), ("landing-report", "oracle"), ("pad-free", "oracle"),
              ("landing-report", "predicted"))}
    runs = sum(e["runs_per_pair"] for e in effects)
    lines += against_paper(
        f"EPDS reduces the average delivery time by about {paper:g} % against shortest-path planners, and by "
        f"about {paper_long:g} % for long-distance flights with fast recharging; the baselines learn of a free "
        "pad reactively (the paper does not separate the path from the timing, nor say which no-prediction "
        "rule its baselines follow beyond \"reactive\").",
        [f"over the {len(points)} points, EPDS is {over(('epds/predicted', 'astar/pad-free')).value} below A* with the "
         f"pad-free rule and {over(('epds/predicted', 'astar/landing-report')).value} below A* with the landing "
         f"report. Prediction alone gives {over(('astar/predicted', 'astar/landing-report')).value}, the EPDS "
         f"heuristic's paths alone {over(('epds/landing-report', 'astar/landing-report')).value}, perfect "
         f"information {over(('astar/oracle', 'astar/landing-report')).value}, and the landing report over the "
         f"pad-free rule {over(('astar/landing-report', 'astar/pad-free')).value}."], claims)
    by_operating_point = []
    for speed_mps, stop_s in sorted({(r["speed_mps"], r["stop_recharge_s"]) for r in rows}, reverse=True):
        oracle_gain = mean_of(effects, "oracle_astar_vs_landing-report_pct", speed_mps=speed_mps,
                               stop_recharge_s=stop_s)
        report_gain = mean_of(rows, "reduction_vs_astar/pad-free_pct", variant="astar/landing-report",
                               speed_mps=speed_mps, stop_recharge_s=stop_s)
        flight = mean_of(rows, "flight_s", variant="astar/landing-report", speed_mps=speed_mps,
                          stop_recharge_s=stop_s)
        by_operating_point.append(f"at {100 * speed_mps:g} cm/s with {stop_s:g} s a stop (deliveries flying "
                                  f"{flight:.0f} s on average), the oracle gains {percent(oracle_gain)} over the "
                                  f"landing report and the landing report {percent(report_gain)} over the pad-free "
                                  "rule (A*, mean over the networks and drone counts)")
    return lines + _beyond_the_paper(built, config["regimes"]) + reasons(
        "A drone waiting for a pad gains from knowing the stay ahead early only where that stay is shorter than "
        "its own flight: the landing report comes one stay before the pad frees, and the waiting drone needs one "
        "flight to get there, so with stays longer than flights the landing report is as good as knowing "
        "everything, and what separates the regimes is the pad-free rule, which leaves each freed pad idle for "
        "one flight. The paper's testbed recharges about 7 s per second flown; its experiments' 150 s a stop "
        "against segments of 15-35 s at 6 cm/s is about that ratio on cbd7 (`epds simulate` prints it). "
        "Measured: " + "; ".join(by_operating_point) + ".",
        f"More information did worse in {worse[('pad-free', 'landing-report')]} of {runs} paired runs for the "
        f"landing report against the pad-free rule, {worse[('landing-report', 'oracle')]} for the oracle against "
        f"the landing report, {worse[('pad-free', 'oracle')]} for the oracle against the pad-free rule, and "
        f"{worse[('landing-report', 'predicted')]} for prediction against the landing report, where a wrong "
        "prediction costs time besides. Single drones can lose to more information even where the average does "
        "not, as FCFS is greedy: a drone that learns of a pad earlier is granted the pad that "
        "frees first, and the drone behind it gets a later one, or lands earlier elsewhere and asks earlier, which "
        "reorders the queue (tests/test_regimes.py holds such an instance on cbd7's two-pad N5 and checks that "
        "with the same pads granted in the same order more information is never worse).",
        f"Regimes in order of information: {', '.join(REGIME_ORDER)}.")

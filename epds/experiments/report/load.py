"""Load, beyond the paper: each new approach's reduction against A* and EPDS as drones per pad grow."""

from __future__ import annotations

from epds.experiments.claims import Claim, Estimate
from epds.experiments.load import LOAD_BASELINES
from epds.experiments.report.markdown import column_cell, find_row, table
from epds.experiments.report.section import ZERO_PCT, against_paper, figure_lines, reasons

TITLE = "10. Load, beyond the paper: where each new approach's advantage starts and ends"
BASELINE_LABELS = {"astar": "A* (landing report)", "epds": "EPDS"}
TARGET_PCT = 5.0
"""Issue 33's target: the best new approach at least 5 % below both A* and EPDS under heavy load."""


def _load(value) -> str:
    return "none" if value is None else f"{value:g}"


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, grid = built["rows"], config["load"]
    new = grid["new_approaches"]
    lines = figure_lines(built, "load", "Load beyond the paper", (
        "Approaches beyond the paper (issue 33; not the paper's, which are A* and EPDS) on the same requests and "
        "replayed flights as A* (landing report) and EPDS, at loads of drones per pad (a point's drones: the "
        "network's pads times the load, rounded half up; one request each). Reduction of the average delivery "
        "time, %, paired by seed (mean ± 95 % over seeds):"))
    points = sorted({(r["network"], r["drones_per_pad"], r["drones"]) for r in rows},
                    key=lambda p: (p[0] != "cbd7", p[0], p[1]))
    body = [[network, f"{per_pad:g}", drones,
             *[column_cell(find_row(rows, network=network, drones_per_pad=per_pad, variant=v),
                           f"reduction_vs_{b}_pct") for v in new for b in LOAD_BASELINES]]
            for network, per_pad, drones in points]
    lines += table(("network", "drones per pad", "drones",
                    *[f"{v} vs {BASELINE_LABELS[b]}" for v in new for b in LOAD_BASELINES]), body)
    lines += ["", ("Where each advantage starts (the lightest load whose interval lies wholly above zero) and "
                   "ends (the last load of the unbroken run from there; `none`: no load has one):"), ""]
    lines += table(("network", "approach", "against", "starts (drones per pad)", "ends (drones per pad)"),
                   [[s["network"], s["variant"], BASELINE_LABELS[s["baseline"]], _load(s["starts"]), _load(s["ends"])]
                    for s in built["spans"]])
    claims = []
    for network in dict.fromkeys(p[0] for p in points):
        heaviest = max(p[1] for p in points if p[0] == network)
        at = [r for r in rows if r["network"] == network and r["drones_per_pad"] == heaviest]
        claims.append(Claim(f"EPDS is below A* at {network}'s heaviest load ({heaviest:g} drones per pad)",
                            Estimate.column("the reduction", find_row(at, variant="epds"), "reduction_vs_astar_pct",
                                            "%"), ">", ZERO_PCT))
        best = max((r for r in at if r["variant"] in new), key=lambda r: min(r["reduction_vs_astar_pct"],
                                                                              r["reduction_vs_epds_pct"]))
        for baseline in LOAD_BASELINES:
            claims.append(Claim(
                f"Beyond the paper: the best new approach there ({best['variant']}) is at least {TARGET_PCT:g} % "
                f"below {BASELINE_LABELS[baseline]} (issue 33's target)",
                Estimate.column("the reduction", best, f"reduction_vs_{baseline}_pct", "%"), ">",
                Estimate.exact("the target", TARGET_PCT, "%")))
    lines += against_paper(
        "The paper sweeps 10-50 drones on 7-36 nodes and does not relate the load to the pads, nor fly any "
        "approach but EPDS, Dijkstra and A*.",
        [f"over {len(points)} points, the approaches beyond the paper ({', '.join(new)}) against A* and EPDS; "
         "the figure draws each reduction with its 95 % band."], claims)
    found = [f"{s['variant']} against {BASELINE_LABELS[s['baseline']]} on {s['network']} from {_load(s['starts'])} "
             f"to {_load(s['ends'])} drones per pad" for s in built["spans"] if s["starts"] is not None]
    return lines + reasons(
        "The paper has no load sweep, so there is no figure of its to differ from. Measured here, an advantage "
        "whose interval lies wholly above zero: " + ("; ".join(found) if found else "none at any load") + ".")

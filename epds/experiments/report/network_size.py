"""Experiment 7: delivery and execution time on fully connected networks of growing size."""

from __future__ import annotations

import statistics

from epds.experiments.claims import HOLDS, Claim, Estimate, finite
from epds.experiments.report.markdown import column_cell, find_row, table
from epds.experiments.report.section import (LABELS, against_paper, figure_lines, gain_claims, mean_reduction, reasons,
                                             reduction_estimate)

TITLE = "7. Network size"
DIRECT_CHARGING_S = 1.0
"""Deliveries charging less than this between nodes on average are direct flights."""
DIRECT_EXPANSIONS = 2
"""A search expanding fewer nodes than this a request goes straight down the direct segment."""


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    size = config["network_size"]
    nodes = sorted(size["nodes"])
    approaches = ("epds", "astar", "dijkstra", "bellman-ford")
    lines = figure_lines(built, "network_size", "Network size", (
        f"Fully connected networks of the first N nodes of cbd36, {size['drones']} drones. Average delivery "
        "time (s) and execution time (ms), mean ± 95 %:"))

    def at(n: int, approach: str) -> dict:
        return find_row(rows, nodes=n, variant=approach)

    body = [[str(n), *[column_cell(at(n, a), "delivery_s") for a in approaches],
             column_cell(at(n, "epds"), "lower_bound_s"), column_cell(at(n, "epds"), "reduction_vs_astar_pct") + " %",
             *[column_cell(at(n, a), "execution_ms", 2) for a in approaches]] for n in nodes]
    lines += table(("nodes", *[f"{LABELS[a]} delivery" for a in approaches], "lower bound", "EPDS vs A*",
                    *[f"{LABELS[a]} execution" for a in approaches]), body)
    first, last = at(nodes[0], "epds"), at(nodes[-1], "epds")
    astar_first, astar_last = at(nodes[0], "astar"), at(nodes[-1], "astar")
    faster = [n for n in nodes if at(n, "epds")["execution_ms"] < at(n, "astar")["execution_ms"]]
    grows = Claim("EPDS's gain in delivery time grows with the network",
                  reduction_estimate(f"the reduction against A* on {nodes[-1]} nodes", last), ">",
                  reduction_estimate(f"that on {nodes[0]}", first))
    claims = []
    for metric, key in (("delivery time", "headline"), ("execution time", "execution_headline")):
        claims += gain_claims(f"EPDS's {metric} is lower than A*'s",
                              mean_reduction(built[key], "astar", "network sizes"))
    claims += [grows, Claim(f"EPDS's execution time is lower than A*'s on the largest network ({nodes[-1]} nodes)",
                            Estimate.column("EPDS's", last, "execution_ms", "ms", 2), "<",
                            Estimate.column("A*'s", astar_last, "execution_ms", "ms", 2))]
    lines += against_paper(
        "EPDS does better in both delivery and execution time on small and large networks, and its superiority "
        "becomes more evident as the network grows.",
        [f"EPDS is {column_cell(first, 'reduction_vs_astar_pct')} % below A* in delivery time on {nodes[0]} nodes "
         f"and {column_cell(last, 'reduction_vs_astar_pct')} % on {nodes[-1]}; its execution time is below A*'s on "
         f"{len(faster)} of {len(nodes)} network sizes."], claims)
    waits = (f"A*'s drones wait {astar_first['ground_wait_s']:.1f} s on the ground on {nodes[0]} nodes and "
             f"{astar_last['ground_wait_s']:.1f} s on {nodes[-1]}; EPDS's {first['ground_wait_s']:.1f} s and "
             f"{last['ground_wait_s']:.1f} s")
    if grows.verdict == HOLDS:
        why = f"The gain grows with the network ({waits})."
    elif astar_last["ground_wait_s"] < astar_first["ground_wait_s"]:
        why = (f"With {size['drones']} drones spread over more nodes, A*'s drones wait less on the larger network, so "
               f"less waiting is left for the predictions to remove ({waits}).")
    else:
        why = f"A*'s drones do not wait less on the larger network ({waits})."
    charging = statistics.fmean(r["charging_s"] for r in rows if finite(r.get("charging_s")))
    if charging < DIRECT_CHARGING_S:
        why += (" Every pair of nodes is joined directly, so the deliveries are direct flights (intermediate "
                f"charging {charging:.1f} s on average).")
    growth = {a: at(nodes[-1], a)["execution_ms"] / at(nodes[0], a)["execution_ms"] for a in approaches}
    expanded = built["expanded"]
    direct = expanded["astar"] < DIRECT_EXPANSIONS and expanded["epds"] < DIRECT_EXPANSIONS
    return lines + reasons(why, (
        f"From {nodes[0]} to {nodes[-1]} nodes the execution time grows "
        + ", ".join(f"×{growth[a]:.1f} ({LABELS[a]})" for a in approaches)
        + f"; the steepest is {LABELS[max(growth, key=growth.get)]}. A fully connected network of N nodes has "
        f"N(N−1) segments. On the largest network, A* and EPDS expand {expanded['astar']:.1f} and "
        f"{expanded['epds']:.1f} nodes a request on average"
        + (" (the direct segment is usually the fastest path, and their heuristics lead to it)" if direct else "")
        + f", Dijkstra {expanded['dijkstra']:.1f} (it settles every node reached sooner than the destination, each "
        "time scanning all its segments), and Bellman-Ford relaxes all the segments in each of its "
        f"{expanded['bellman-ford']:.1f} passes."))

"""Experiment 4: each approach's average delivery time, and how much of EPDS's gain is waiting removed."""

from __future__ import annotations

from collections.abc import Sequence

from epds.experiments.claims import HOLDS, Claim, Estimate
from epds.experiments.report.markdown import column_cell, find_row, percent, stats_cell, table
from epds.experiments.report.section import (LABELS, against_paper, figure_lines, gain_claims, mean_reduction, reasons,
                                             reduction_estimate)

TITLE = "4. Average delivery time per approach"
SAME_AS_RECORDED = 0.03
"""Delivery times within this share of those flown with the recorded energies count as the same."""


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    networks = config["drones"]["networks"]
    drones = sorted(config["drones"]["drones"])
    variants = ("epds", "epds[segment-mean]", "epds[recorded]", "astar", "dijkstra")
    paper = config["paper"]["delivery_reduction_pct"]
    lines = figure_lines(built, "delivery_time", "Delivery time",
                         data_note=" (with the parts of the delivery time: ground wait, hover, flight, charging)")
    for network in networks:
        body = []
        for n in drones:
            epds = find_row(rows, network=network, drones=n, variant="epds")
            body.append([str(n), *[column_cell(find_row(rows, network=network, drones=n, variant=v), "delivery_s")
                                   for v in variants],
                         column_cell(epds, "lower_bound_s"), column_cell(epds, "reduction_vs_astar_pct") + " %",
                         column_cell(epds, "reduction_vs_dijkstra_pct") + " %"])
        lines += [f"Average delivery time on {network}, s (mean ± 95 %):", ""]
        lines += table(("drones", *[LABELS[v] for v in variants], "lower bound", "EPDS vs A*", "EPDS vs Dijkstra"),
                       body)
        lines.append("")
    ours, claims = [], []
    for network, head in built["headlines"].items():
        low, high = head["reduction_vs_astar_range"]
        ours.append(f"on {network} EPDS is {stats_cell(head['reduction_vs_astar_pct'])} % below A* on average over "
                    f"the drone counts ({low:.1f} % to {high:.1f} % from point to point) and "
                    f"{stats_cell(head['reduction_vs_dijkstra_pct'])} % below Dijkstra")
        for b in ("astar", "dijkstra"):
            claims += gain_claims(f"EPDS's average delivery time is lower than {LABELS[b]}'s on {network}",
                                  mean_reduction(head, b, "drone counts"), paper)
    same_bf, runs = built["bellman_ford_same_paths"]
    same_astar, _ = built["astar_same_paths"]
    claims.append(Claim("Dijkstra and Bellman-Ford produce identical composition plans",
                        Estimate.exact(f"the number of runs (of {runs}) in which their paths differ", runs - same_bf),
                        "=", Estimate.exact("", 0)))
    lines += against_paper(f"EPDS's average delivery time is about {paper:g} % lower than Dijkstra's and A*'s; "
                           "Dijkstra and Bellman-Ford produce identical composition plans.",
                           ["; ".join(ours) + f". Bellman-Ford chose the same paths as Dijkstra in {same_bf} of "
                            f"{runs} runs, and A* in {same_astar} of {runs} (all three search for the fastest path)."],
                           claims)
    return lines + reasons(
        f"The paper does not say for which network and number of drones its {paper:g} % holds. Without prediction "
        "a drone waiting for a pad is given its take-off time only when the drone on that pad lands and reports "
        "its battery, and then flies its whole segment while the pad stands free; with the prediction made during "
        "the flight ahead, EPDS lets it take off early enough to land as the pad frees. What this run shows of "
        "that:", *_waiting_removed(rows, networks, drones), _recorded_gap(rows))


def _waiting_removed(rows: Sequence[dict], networks: Sequence[str], drones: Sequence[int]) -> list[str]:
    """Per network: the gain at the fewest and most drones, whether it grows, and how much of it is waiting."""
    lines, grows, mostly_waiting = [], [], []
    for network in networks:
        first, last = (find_row(rows, network=network, drones=n, variant="epds") for n in (drones[0], drones[-1]))
        astar = find_row(rows, network=network, drones=drones[-1], variant="astar")
        if not (first and last and astar):
            continue
        claim = Claim(f"On {network} the gain grows with the number of drones",
                      reduction_estimate(f"the reduction against A* at {drones[-1]} drones", last), ">",
                      reduction_estimate(f"that at {drones[0]}", first))
        gain = astar["delivery_s"] - last["delivery_s"]
        waiting = astar["ground_wait_s"] + astar["hover_s"] - last["ground_wait_s"] - last["hover_s"]
        grows.append(claim.verdict == HOLDS)
        mostly_waiting.append(gain > 0 and waiting > gain / 2)
        lines += [f"- {network}: {percent(first['reduction_vs_astar_pct'])} at {drones[0]} drones, "
                  f"{percent(last['reduction_vs_astar_pct'])} at {drones[-1]}; at {drones[-1]} drones A*'s drones "
                  f"wait {astar['ground_wait_s']:.1f} s on the ground on average, EPDS's {last['ground_wait_s']:.1f} s "
                  f"on the ground and {last['hover_s']:.1f} s hovering: of a delivery {gain:.1f} s shorter with EPDS, "
                  f"{waiting:.1f} s is waiting removed.", claim.line()]
    if grows:
        lines.append(f"- At {drones[-1]} drones, " + (
            "most of EPDS's gain is waiting removed on every network" if all(mostly_waiting) else
            "waiting removed is not most of EPDS's gain on every network") + (
            "; the gain grows with how many drones share each pad." if all(grows) else
            "; that the gain grows with the number of drones is not shown on every network."))
    return lines


def _recorded_gap(rows: Sequence[dict]) -> str:
    """How far the Bi-LSTM's delivery times are from those of the recorded energies themselves."""
    gaps = [(a["delivery_s"] - b["delivery_s"], b["delivery_s"]) for a in rows if a["variant"] == "epds"
            for b in rows if b["variant"] == "epds[recorded]" and b["network"] == a["network"]
            and b["drones"] == a["drones"]]
    if not gaps:
        return ""
    gap, recorded = max(gaps, key=lambda g: abs(g[0]) / g[1])
    if abs(gap) / recorded < SAME_AS_RECORDED:
        return (f"- The Bi-LSTM's predictions give the same delivery times as the recorded energies themselves "
                f"within {max(abs(g) for g, _ in gaps):.1f} s at every point (under {100 * SAME_AS_RECORDED:g} %): "
                "what EPDS gains comes from when the estimate is used, not from its accuracy.")
    return (f"- With the Bi-LSTM's predictions the delivery time is up to {abs(gap):.1f} s "
            f"({100 * abs(gap) / recorded:.0f} %) {'above' if gap > 0 else 'below'} what the recorded energies give"
            + (": here the model's errors cost delivery time." if gap > 0 else "."))

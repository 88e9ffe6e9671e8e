"""Experiment 3: each planner's execution time against the number of drones."""

from __future__ import annotations

from epds.experiments.claims import Claim, Estimate, difference, finite
from epds.experiments.report.markdown import column_cell, find_row, stats_cell, table
from epds.experiments.report.section import LABELS, against_paper, figure_lines, gain_claims, mean_reduction, reasons

TITLE = "3. Average execution time against the number of drones"
PROPORTIONAL = 1.5
"""A time "grows about in proportion" to the drones while its growth is within this factor of theirs."""


def _names(by_point: dict) -> str:
    """The approach each drone count picked, as the report names it."""
    chosen = sorted(set(by_point.values()))
    if len(chosen) == 1:
        return f"{LABELS[chosen[0]]} at every count"
    return "; ".join(f"{LABELS[a]} at {', '.join(str(n) for n, v in by_point.items() if v == a)}" for a in chosen)


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, network, head = built["rows"], built["network"], built["headline"]
    drones = sorted(config["drones"]["drones"])
    approaches = ("bellman-ford", "dijkstra", "astar", "epds")
    lines = figure_lines(built, "execution_time", "Execution time", (
        f"Execution time on {network}: every request's path plus the initial FCFS time plan, the work the "
        "paper's planners do, in ms (for each seed the median of 5 repetitions; mean ± 95 % over seeds). "
        "EPDS's rescheduling while the drones fly and its Bi-LSTM inference are measured apart (last columns)."),
        " (every network)")

    def at(n: int, approach: str) -> dict:
        return find_row(rows, network=network, drones=n, approach=approach)

    def time_at(n: int, approach: str, label: str = "") -> Estimate:
        return Estimate.column(label or f"{LABELS[approach]}'s at {n} drones", at(n, approach), "execution_ms", "ms", 2)

    body = [[str(n), *[column_cell(at(n, a), "execution_ms", 2) for a in approaches],
             column_cell(at(n, "epds"), "scheduling_ms", 2), column_cell(at(n, "epds"), "prediction_ms", 0)]
            for n in drones]
    lines += table(("drones", *[LABELS[a] for a in approaches], "EPDS rescheduling", "EPDS inference"), body)
    fastest = {n: min(approaches, key=lambda a: at(n, a)["execution_ms"]) for n in drones}
    slowest = {n: max(approaches, key=lambda a: at(n, a)["execution_ms"]) for n in drones}
    growth = {a: at(drones[-1], a)["execution_ms"] / at(drones[0], a)["execution_ms"] for a in approaches}
    rise = {a: difference(f"{LABELS[a]}'s rise from {drones[0]} to {drones[-1]} drones", time_at(drones[-1], a),
                          time_at(drones[0], a)) for a in ("bellman-ford", "dijkstra")}
    runner_up = max(approaches[1:], key=lambda a: at(drones[-1], a)["execution_ms"])
    claims = [Claim(f"Bellman-Ford is the slowest (at {drones[-1]} drones)",
                    time_at(drones[-1], "bellman-ford", f"Bellman-Ford's time at {drones[-1]} drones"), ">",
                    time_at(drones[-1], runner_up, f"the next slowest, {LABELS[runner_up]}'s"))]
    if len(drones) > 1:
        claims.append(Claim("Bellman-Ford's time rises with the number of drones faster than Dijkstra's",
                            rise["bellman-ford"], ">", rise["dijkstra"]))
    for b in ("astar", "dijkstra"):
        claims += gain_claims(f"EPDS is faster than {LABELS[b]}", mean_reduction(head, b, "drone counts"))
    lines += against_paper(
        "Bellman-Ford is the slowest and its time rises rapidly with the number of drones (more possible "
        "composition plans); Dijkstra's rises much more slowly; EPDS computes its solutions significantly faster "
        "than all the others.",
        [f"the fastest is {_names(fastest)}; the slowest is {_names(slowest)}. From {drones[0]} to {drones[-1]} "
         "drones the time grows " + ", ".join(f"×{growth[a]:.1f} ({LABELS[a]})" for a in approaches)
         + f". EPDS's execution time is {stats_cell(head['reduction_vs_astar_pct'])} % lower than A*'s and "
         f"{stats_cell(head['reduction_vs_dijkstra_pct'])} % lower than Dijkstra's (negative: higher)."], claims)
    more = drones[-1] / drones[0]
    low, high = min(growth.values()), max(growth.values())
    faster = [LABELS[a] for a in approaches if growth[a] > PROPORTIONAL * more]
    epds_fastest = sum(v == "epds" for v in fastest.values())
    last = at(drones[-1], "epds")
    return lines + reasons(
        "Every request's path is searched on its own (waiting is left to the schedule), and no planner here "
        "searches over combinations of plans; "
        + (f"accordingly no planner's time grows more than about in proportion to the number of drones "
           f"(×{low:.1f} to ×{high:.1f} for ×{more:g} the drones)." if not faster else
           f"still, the time grows ×{low:.1f} to ×{high:.1f} for ×{more:g} the drones, more than {PROPORTIONAL:g} "
           f"times the drones' growth for {', '.join(faster)}.")
        + f" By the means, Bellman-Ford is the slowest at {sum(v == 'bellman-ford' for v in slowest.values())} of "
        f"{len(drones)} drone counts. EPDS runs A*'s search with the paper's eq. 1 heuristic (remaining distance "
        f"over speed plus the energy to recharge for it), expanding {built['expanded']['epds']:.1f} nodes a request "
        f"on average against A*'s {built['expanded']['astar']:.1f}; it is the fastest at {epds_fastest} of "
        f"{len(drones)} counts.",
        (f"At {drones[-1]} drones EPDS's rescheduling in flight takes {last['scheduling_ms']:.1f} ms and its Bi-LSTM "
         f"inference {last['prediction_ms']:.0f} ms, {last['prediction_ms'] / last['execution_ms']:.0f} times its "
         "execution time: work the no-prediction approaches do not do, which the paper's comparison does not "
         "show.") if finite(last.get("prediction_ms")) else "",
        "The timings come from worker processes sharing the machine's cores with each other (and with whatever "
        "else ran), so they carry that noise; the intervals include it.")

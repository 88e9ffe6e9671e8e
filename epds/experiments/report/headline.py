"""The report's headline: each delivery experiment's EPDS, A* and Dijkstra, and the reductions.

``summary.json`` holds the same rows (:func:`headline_rows`).
"""

from __future__ import annotations

from epds.experiments.claims import finite
from epds.experiments.report.markdown import stats_cell, table

VERDICTS_EXPLAINED = (
    "Each section judges the paper's claims on such intervals: a claim **holds** where the 95 % interval of "
    "what it is judged on lies wholly on the claimed side of the threshold (or of the other interval), "
    "**does not hold** where it lies wholly on the other side, and is **not settled** where the interval "
    "includes the threshold or the two intervals overlap. A difference of two independent means has the root "
    "sum of squares of their half-widths.")


def headline_rows(sections: dict) -> list[dict]:
    """One row per experiment (two where a figure has two parts): EPDS, A*, Dijkstra, reductions."""
    rows = []

    def add(label: str, metric: str, unit: str, scale: float, head: dict, paper: str) -> None:
        row = {"experiment": label, "metric": metric, "unit": unit, "points": head["points"],
               "seeds": head["seeds"], "paper": paper}
        for variant in ("epds", "astar", "dijkstra"):
            stats = head[variant]
            row[variant] = {k: (v * scale if k != "n" and finite(v) else v) for k, v in stats.items()}
        for baseline in ("astar", "dijkstra"):
            row[f"reduction_vs_{baseline}_pct"] = head[f"reduction_vs_{baseline}_pct"]
            row[f"reduction_vs_{baseline}_range"] = head[f"reduction_vs_{baseline}_range"]
        rows.append(row)

    if "execution_time" in sections:
        built = sections["execution_time"]
        add(f"3. execution time, {built['network']}", "execution time", "ms", 1000.0, built["headline"],
            "EPDS fastest of all approaches")
    if "delivery_time" in sections:
        for network, head in sections["delivery_time"]["headlines"].items():
            add(f"4. delivery time, {network}", "average delivery time", "s", 1.0, head,
                "about 14 % lower than Dijkstra and A*")
    if "length_delivery" in sections:
        add("5. sequence lengths", "average delivery time", "s", 1.0, sections["length_delivery"]["headline"],
            "high at short lengths, stable for long predictions")
    if "speed_recharge" in sections:
        built = sections["speed_recharge"]
        add("6. speed and recharge, whole grid", "average delivery time", "s", 1.0, built["headline"],
            "EPDS better at slow speed and fast recharge")
        speed, recharge = built["corner"]
        add(f"6. slowest speed ({100 * speed:g} cm/s), fastest recharge ({recharge:g} s)", "average delivery time",
            "s", 1.0, built["corner_headline"], "about 16 % lower than A*")
    if "network_size" in sections:
        built = sections["network_size"]
        add("7. network size, delivery", "average delivery time", "s", 1.0, built["headline"],
            "EPDS better, more so on larger networks")
        add("7. network size, execution", "execution time", "ms", 1000.0, built["execution_headline"],
            "EPDS faster, more so on larger networks")
    return rows


def _table_of(rows: list[dict]) -> list[str]:
    body = []
    for r in rows:
        digits = 2 if r["unit"] == "ms" else 1
        cells = [r["experiment"], f"{r['metric']} ({r['unit']})"]
        cells += [stats_cell(r[v], digits) for v in ("epds", "astar", "dijkstra")]
        for baseline in ("astar", "dijkstra"):
            stats, (low, high) = r[f"reduction_vs_{baseline}_pct"], r[f"reduction_vs_{baseline}_range"]
            span = f" [{low:.1f} to {high:.1f}]" if r["points"] > 1 and finite(low) else ""
            cells.append(f"{stats_cell(stats)} %{span}")
        cells += [f"{r['points']} × {r['seeds']}", r["paper"]]
        body.append(cells)
    return table(("experiment", "metric", "EPDS", "A*", "Dijkstra", "EPDS lower than A*", "EPDS lower than Dijkstra",
                  "points × seeds", "paper"), body)



def section(sections: dict) -> list[str]:
    """The headline table with how its numbers are made and judged, or why there is none yet."""
    lines = ["## Headline", ""]
    heads = headline_rows(sections)
    if not heads:
        return lines + ["No delivery experiment has been run into this folder yet.", ""]
    return lines + [*_table_of(heads), "", (
        "Means with 95 % Student-t intervals over seeds. For an experiment of several points, a seed's value is its "
        "mean over the points, and a reduction is a seed's mean over the points of 100 × (1 − EPDS / baseline), "
        "paired by seed (same requests, same replayed flights); the brackets give the lowest and highest per-point "
        "mean reduction."), "", VERDICTS_EXPLAINED, ""]

"""What every section is made of: its figure, the paper beside this run, the reasons, the claims of a gain."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

from epds.experiments.claims import Claim, Estimate, finite

LABELS = {"epds": "EPDS", "epds[segment-mean]": "EPDS (segment means)", "epds[recorded]": "EPDS (recorded, ideal)",
          "astar": "A*", "dijkstra": "Dijkstra", "bellman-ford": "Bellman-Ford"}
"""The approaches' names as the report writes them."""
ZERO_PCT = Estimate.exact("", 0.0, "%")


def figure_lines(built: dict, name: str, alt: str, description: str = "", data_note: str = "") -> list[str]:
    """A section's figure (the file type this run wrote), its data file and what its table shows."""
    lines = [f"![{alt}]({built.get('figure', name + '.png')})", "", f"Data: `{name}.csv`{data_note}.", ""]
    return lines + [description, ""] if description else lines


def against_paper(paper: str, ours: Sequence[str], claims: Sequence[Claim]) -> list[str]:
    """The paper's claims, what this run measured, and each claim's verdict on the data."""
    lines = ["", f"**Paper:** {paper}", "", f"**Ours:** {ours[0]}", *ours[1:]]
    if claims:
        lines += ["", "**Against the paper:**", *[c.line() for c in claims]]
    return lines


def reasons(first: str, *more: str) -> list[str]:
    """Where and why this run differs from the paper; empty paragraphs are left out."""
    return ["", f"**Where and why it differs.** {first}", *[m for m in more if m]]


def reduction_estimate(label: str, row: dict, baseline: str = "astar") -> Estimate:
    """A row's reduction of EPDS against a baseline, as a claim weighs it."""
    return Estimate.column(label, row, f"reduction_vs_{baseline}_pct", "%")


def mean_reduction(head: dict, baseline: str, over: str) -> Estimate:
    """A headline's reduction against a baseline: per seed the mean over the points, over seeds."""
    return Estimate.of(f"the mean over the {over} of EPDS's reduction against {LABELS[baseline]}",
                       head[f"reduction_vs_{baseline}_pct"], "%")


def gain_claims(statement: str, reduction: Estimate, paper: float | None = None) -> list[Claim]:
    """EPDS below a baseline (its reduction against 0 %) and, where the paper gives its figure, by about that."""
    claims = [Claim(statement, reduction, ">", ZERO_PCT)]
    if paper is not None:
        claims.append(Claim(f"{statement}, by about {paper:g} %", reduction, "~",
                            Estimate.exact("the paper's", paper, "%")))
    return claims


def mean_of(rows: Sequence[dict], column: str, **match) -> float:
    """The mean of a column's finite values over the rows with these values (NaN where none)."""
    values = [r[column] for r in rows if all(r[k] == v for k, v in match.items()) and finite(r[column])]
    return statistics.fmean(values) if values else math.nan


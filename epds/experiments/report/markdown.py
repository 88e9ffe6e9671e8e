"""The cells and tables of ``report.md``: numbers with their 95 % intervals, rows looked up, grids."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from epds.experiments.claims import finite


def mean_cell(mean, half, digits: int = 1, unit: str = "") -> str:
    """``12.3 ± 0.4 s``; the mean alone where there is no interval, ``n/a`` where nothing was measured."""
    if not finite(mean):
        return "n/a"
    suffix = f" {unit}" if unit else ""
    if not finite(half):
        return f"{mean:.{digits}f}{suffix}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}{suffix}"


def stats_cell(stats: dict, digits: int = 1, unit: str = "") -> str:
    """An interval as :func:`epds.experiments.stats.interval` gives it, as a cell."""
    return mean_cell(stats["mean"], stats["ci95"], digits, unit)


def column_cell(row: dict, prefix: str, digits: int = 1, unit: str = "") -> str:
    """A table row's ``prefix`` and ``prefix_ci95`` columns as a cell."""
    return mean_cell(row.get(prefix), row.get(f"{prefix}_ci95"), digits, unit)


def percent(value, digits: int = 1) -> str:
    return "n/a" if not finite(value) else f"{value:.{digits}f} %"


def find_row(rows: Sequence[dict], **match) -> dict:
    """The first row with these values, or an empty one (whose cells read "n/a")."""
    return next((r for r in rows if all(r.get(k) == v for k, v in match.items())), {})


def table(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    """A Markdown table's lines."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *["| " + " | ".join(str(c) for c in row) + " |" for row in body]]


def seconds(samples: int) -> str:
    """A length in telemetry samples (100 ms each) as seconds."""
    return f"{samples / 10:g} s"


def grid_table(corner: str, row_keys: Sequence, column_keys: Sequence, row_name: Callable,
               column_name: Callable, cell: Callable) -> list[str]:
    """A table of one value per (row key, column key), such as input × prediction length."""
    body = [[row_name(r), *[cell(r, c) for c in column_keys]] for r in row_keys]
    return table((corner, *[column_name(c) for c in column_keys]), body)


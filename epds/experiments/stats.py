"""Means with 95 % Student-t intervals over seeds, and reductions paired by seed."""

from __future__ import annotations

import math
from collections.abc import Sequence

from epds.core.stats import interval95


def interval(values: Sequence[float | None]) -> dict:
    """Mean, half-width, bounds and count of the finite values (NaN where undefined)."""
    finite = [float(v) for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return {"mean": math.nan, "ci95": math.nan, "low": math.nan, "high": math.nan, "n": 0}
    mean, half = interval95(finite)
    return {"mean": mean, "ci95": half, "low": mean - half, "high": mean + half, "n": len(finite)}


def reduction_pct(ours: float | None, baseline: float | None) -> float | None:
    """How much lower ``ours`` is than ``baseline``, in percent of the baseline."""
    if ours is None or baseline is None or not baseline or not math.isfinite(ours) or not math.isfinite(baseline):
        return None
    return 100.0 * (1.0 - ours / baseline)


def flatten(prefix: str, stats: dict) -> dict:
    """``{"x": 1, "x_ci95": ..., "x_low": ..., "x_high": ...}`` columns of one interval."""
    return {prefix: stats["mean"], f"{prefix}_ci95": stats["ci95"], f"{prefix}_low": stats["low"],
            f"{prefix}_high": stats["high"]}

"""The 95 % confidence interval of a mean (Student t): the one home of that rule.

The benches and the experiments (over seeds) and the energy reports (over folds) all report a
mean with this interval; each keeps only how it shows it.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence


def half_width95(stdev: float, n: int) -> float:
    """Half-width of the 95 % Student-t interval of the mean of ``n`` values (n >= 2) whose
    sample standard deviation is ``stdev``."""
    from scipy import stats

    return float(stats.t.ppf(0.975, n - 1) * stdev / math.sqrt(n))


def interval95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval; the half-width is NaN for fewer
    than two values, which have no spread."""
    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, math.nan
    return mean, half_width95(statistics.stdev(values), len(values))

"""The paper's claims judged on this run's measurements: holds, does not hold, not settled.

A claim compares a measured quantity, with its 95 % interval, against a threshold or
another measured quantity. It holds when the interval lies wholly on the claimed side and
does not hold when it lies wholly on the other side; it is not settled when the interval
includes the threshold or the two intervals overlap, as the data then allow either.
An equality (``=``) holds only for exact quantities, such as counts, that are equal; an
"about" claim (``~``) holds when the interval includes the paper's figure and does not hold
when it excludes it.
The report states every comparison with the paper this way, with the numbers that decide.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

HOLDS = "holds"
FAILS = "does not hold"
UNSETTLED = "not settled"

_VERDICTS = {
    ">": {"above": HOLDS, "below": FAILS, "equal": FAILS},
    "<": {"below": HOLDS, "above": FAILS, "equal": FAILS},
    "=": {"equal": HOLDS, "above": FAILS, "below": FAILS},
    "~": {"overlap": HOLDS, "equal": HOLDS, "above": FAILS, "below": FAILS},
}
"""Relation -> where the measured interval lies against the other -> verdict (else not settled)."""


def finite(value) -> bool:
    """Whether a value is a measured number (not None, NaN or infinite): what a claim or a table
    cell can hold."""
    return isinstance(value, (int, float)) and math.isfinite(value)


@dataclass(frozen=True)
class Estimate:
    """A measured quantity: its mean and 95 % interval (equal bounds for an exact value)."""

    label: str
    mean: float
    low: float
    high: float
    unit: str = ""
    digits: int = 1

    @classmethod
    def of(cls, label: str, stats: dict | None, unit: str = "", digits: int = 1) -> Estimate:
        """From an interval as :func:`epds.experiments.stats.interval` gives it."""
        stats = stats or {}
        return cls(label, *(stats.get(k, math.nan) for k in ("mean", "low", "high")), unit, digits)

    @classmethod
    def column(cls, label: str, row: dict | None, prefix: str, unit: str = "", digits: int = 1) -> Estimate:
        """From a table row's ``prefix``, ``prefix_low`` and ``prefix_high`` columns."""
        row = row or {}
        return cls(label, *(row.get(f"{prefix}{k}", math.nan) for k in ("", "_low", "_high")), unit, digits)

    @classmethod
    def exact(cls, label: str, value: float, unit: str = "", digits: int = 0) -> Estimate:
        return cls(label, value, value, value, unit, digits)

    @property
    def is_exact(self) -> bool:
        return finite(self.mean) and self.low == self.high == self.mean

    def _number(self, value: float) -> str:
        return f"{value:.{self.digits}f}{f' {self.unit}' if self.unit else ''}"

    @property
    def value(self) -> str:
        """The mean and, unless exact, its interval."""
        if not finite(self.mean):
            return "not measured"
        if self.is_exact:
            return self._number(self.mean)
        if not (finite(self.low) and finite(self.high)):
            return f"{self._number(self.mean)} (no interval)"
        return f"{self._number(self.mean)} (95 %: {self.low:.{self.digits}f} to {self._number(self.high)})"

    def __str__(self) -> str:
        if not self.label:
            return self.value
        return f"{self.label} {self.value}" if self.is_exact else f"{self.label}, {self.value}"


def difference(label: str, minuend: Estimate, subtrahend: Estimate) -> Estimate:
    """``minuend - subtrahend`` of two independent estimates (half-widths added in quadrature)."""
    mean = minuend.mean - subtrahend.mean
    half = math.hypot((minuend.high - minuend.low) / 2, (subtrahend.high - subtrahend.low) / 2)
    return Estimate(label, mean, mean - half, mean + half, minuend.unit, minuend.digits)


def _position(measured: Estimate, against: Estimate) -> str:
    bounds = (measured.low, measured.high, against.low, against.high)
    if not all(finite(b) for b in bounds):
        return "unknown"
    if measured.low > against.high:
        return "above"
    if measured.high < against.low:
        return "below"
    if measured.is_exact and against.is_exact:
        return "equal"
    return "overlap"


@dataclass(frozen=True)
class Claim:
    """One claim, and the measured quantity, relation and threshold it is judged on."""

    statement: str
    measured: Estimate
    relation: str
    against: Estimate

    @property
    def verdict(self) -> str:
        return _VERDICTS[self.relation].get(_position(self.measured, self.against), UNSETTLED)

    @property
    def reason(self) -> str:
        """The numbers that decide the verdict, in words."""
        measured = f"{self.measured.label} is {self.measured.value}"
        position = _position(self.measured, self.against)
        if position == "unknown":
            return f"{measured}, without the intervals to decide on (against {self.against})"
        words = {"above": "lies above", "below": "lies below", "equal": "equals",
                 "overlap": "includes" if self.against.is_exact else
                 "lies within" if self.measured.is_exact else "overlaps"}[position]
        return f"{measured}, which {words} {self.against}"

    def line(self) -> str:
        """The claim as one bullet of the report."""
        return f"- {self.statement}: **{self.verdict}**; {self.reason}."

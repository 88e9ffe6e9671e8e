"""Prediction intervals for vbat, calibrated on held-out flights (split conformal, per horizon).

A model's error grows with how far ahead it predicts, so the interval is one half-width per
horizon sample: on calibration flights the model predicts from every window (as the window
RMSE is scored), and the half-width at horizon k is the conformal quantile of the absolute
errors at k, at the stated coverage (the ``ceil((n + 1) c) / n`` order statistic, which holds
the coverage for flights exchangeable with the calibration ones). Half-widths are made
non-decreasing with the horizon. Beyond the longest horizon calibrated (Algorithm 1 chaining
further), the last half-width grows as the square root of the horizon, a random walk's spread.

The energy interval follows from the vbat one: a lower voltage means more current, so the
band's lower edge, converted like the prediction, gives the upper end of the energy.
Calibration should come from the domain the model is used in: a model trained in simulation
is calibrated on simulated validation flights, and recalibrated when fine-tuned on real logs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from epds.core.errors import ConfigError
from epds.ecp.data import Segment, window_positions


@dataclass(frozen=True)
class VbatInterval:
    """Half-widths (V) of the ``coverage`` interval at horizons 1..len(half_width_v)."""

    coverage: float
    half_width_v: np.ndarray
    windows: int
    flights: int
    source: str

    def widths(self, steps: int) -> np.ndarray:
        """Half-widths of the first ``steps`` predicted samples."""
        calibrated = len(self.half_width_v)
        if steps <= calibrated:
            return self.half_width_v[:steps]
        beyond = self.half_width_v[-1] * np.sqrt(np.arange(calibrated + 1, steps + 1) / calibrated)
        return np.concatenate([self.half_width_v, beyond])

    def to_dict(self) -> dict:
        return {"coverage": self.coverage, "half_width_v": [round(float(w), 6) for w in self.half_width_v],
                "windows": self.windows, "flights": self.flights, "source": self.source}

    @classmethod
    def from_dict(cls, data: dict) -> VbatInterval:
        try:
            widths = np.asarray(data["half_width_v"], dtype=float)
            out = cls(float(data["coverage"]), widths, int(data["windows"]), int(data["flights"]),
                      str(data["source"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"the prediction interval in a model file is malformed ({exc}); retrain the model") from exc
        if not (0 < out.coverage < 1 and widths.ndim == 1 and len(widths) and np.all(np.isfinite(widths))
                and np.all(widths >= 0)):
            raise ConfigError("the prediction interval in a model file is malformed (coverage within 0-1 and "
                              "finite, non-negative half-widths expected); retrain the model")
        return out


def horizon_errors(forecaster, segments: Sequence[Segment], len_pred: int, stride: int
                   ) -> list[np.ndarray]:
    """Absolute errors at each horizon 1..len_pred over every window of ``segments``."""
    positions = window_positions(segments, forecaster.len_in, stride)
    if not positions:
        raise ConfigError(f"no window of {forecaster.len_in} samples fits these flights; "
                          "the interval cannot be calibrated or scored on them")
    histories = [segments[i].slice(0, end) for i, end in positions]
    targets = [segments[i].vbat[end:end + len_pred] for i, end in positions]
    predicted = forecaster.forecast(histories, [len(t) for t in targets])
    errors = np.full((len(targets), len_pred), np.nan)
    for row, (p, t) in enumerate(zip(predicted, targets)):
        errors[row, :len(t)] = np.abs(np.asarray(p) - t)
    return [column[np.isfinite(column)] for column in errors.T]


def calibrate(forecaster, segments: Sequence[Segment], len_pred: int, stride: int, coverage: float,
              source: str) -> VbatInterval:
    """The conformal interval of ``forecaster`` on calibration ``segments`` (see the module)."""
    errors = horizon_errors(forecaster, segments, len_pred, stride)
    widths = []
    for e in errors:
        if len(e) == 0:
            break
        rank = min(1.0, math.ceil((len(e) + 1) * coverage) / len(e))
        widths.append(float(np.quantile(e, rank, method="higher")))
    return VbatInterval(coverage, np.maximum.accumulate(np.asarray(widths)), len(errors[0]),
                        len({s.flight_id for s in segments}), source)


def coverage(forecaster, interval: VbatInterval, segments: Sequence[Segment], len_pred: int,
             stride: int) -> dict:
    """Share of held-out samples inside the interval, pooled and by thirds of the horizon."""
    errors = horizon_errors(forecaster, segments, len_pred, stride)
    widths = interval.widths(len_pred)
    inside = [e <= w for e, w in zip(errors, widths)]
    pooled = np.concatenate(inside)
    thirds = [np.concatenate([inside[k] for k in part]) if len(part) else np.zeros(0, dtype=bool)
              for part in np.array_split(np.arange(len_pred), 3)]
    return {"nominal": interval.coverage, "coverage": float(pooled.mean()), "samples": int(len(pooled)),
            "windows": int(len(errors[0])), "flights": len({s.flight_id for s in segments}),
            "by_horizon_third": [float(third.mean()) if third.size else None for third in thirds],
            "mean_half_width_v": float(np.mean(widths))}

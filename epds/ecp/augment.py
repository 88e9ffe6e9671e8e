"""Randomisations of simulated training windows, so that a model trained in simulation holds
on real Crazyflie logs.

Two differences between the simulator's vbat and a real log dominate what a model sees:

- **fluctuation**: a real drone flying waypoints changes its thrust all the time, and its vbat
  wanders by tens of millivolts around the slow discharge (Crazyflie 2.0 flights: about 28 mV
  around a 5 s mean, strongly correlated from one 100 ms sample to the next). A model trained
  on the smoother simulated vbat trusts its last samples; on a real log that costs more than
  holding the last value. Each training window gets its own first-order autoregressive path
  (standard deviation and lag-one correlation measured from real logs, :func:`measure`) added
  to its input and its target alike, so the model learns the conditional mean of a noisy future.
- **level**: real flights run from 4.1 V down to below 3.3 V, the simulated campaign stays
  near a charged cell. A random offset of each window's input level (the targets are offsets
  from the last input, so they keep their shape) makes the model read the shape of the window
  rather than its level.

Each is switched by ``[augment]`` in ``configs/ecp.toml``; the draws come from the training's
seeded generator, fresh for every epoch.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from epds.core.atomic import write_json
from epds.core.config import Field, check_section, read_json_object, setting, spec_of
from epds.core.errors import ConfigError
from epds.core.paths import resolve

FLUCTUATION_FORMAT = "epds-vbat-fluctuation/1"
_FORMAT_FIELD = {"format": Field(str, choices=(FLUCTUATION_FORMAT,))}
"""What a fluctuation file says it is, checked before its values."""


@dataclass(frozen=True)
class Fluctuation:
    """vbat's wander around its slow trend: an AR(1) process of this spread and correlation."""

    std_v: float = setting(float, minimum=0.0, maximum=0.5)
    lag1: float = setting(float, minimum=0.0, maximum=0.999)
    period_s: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=10.0)
    smooth_s: float = setting(float, minimum=0.0, exclusive_minimum=True)
    source: str = setting(str)
    flights: int = setting(int, minimum=1)
    samples: int = setting(int, minimum=1)

    def paths(self, rng: np.random.Generator, rows: int, length: int) -> np.ndarray:
        """``rows`` independent stationary AR(1) paths of ``length`` samples (volts)."""
        from scipy.signal import lfilter

        innovation = math.sqrt(1.0 - self.lag1 ** 2)
        shocks = rng.standard_normal((rows, length))
        shocks[:, 0] /= innovation
        out = lfilter([innovation], [1.0, -self.lag1], shocks, axis=1)
        return self.std_v * out

    def to_dict(self) -> dict:
        return {"format": FLUCTUATION_FORMAT, **asdict(self)}


def measure(segments: Sequence, period_s: float, smooth_s: float, source: str) -> Fluctuation:
    """The fluctuation of cleaned real segments: vbat less its centred ``smooth_s`` moving mean.

    The spread is the standard deviation of that residual; the correlation is its lag-one
    autocorrelation, pooled over segments (a segment shorter than the smoothing span adds nothing).
    """
    span = max(3, int(round(smooth_s / period_s)) | 1)
    residuals, pairs = [], []
    for s in segments:
        v = np.asarray(s.vbat, dtype=float)
        if len(v) < span + 2:
            continue
        mean = np.convolve(v, np.ones(span) / span, mode="valid")
        r = v[span // 2: span // 2 + len(mean)] - mean
        residuals.append(r)
        pairs.append(np.stack([r[:-1], r[1:]]))
    if not residuals:
        raise ConfigError(f"no segment is longer than {span + 2} samples ({smooth_s:g} s smoothing); "
                          "the fluctuation cannot be measured from these logs")
    r = np.concatenate(residuals)
    pair = np.concatenate(pairs, axis=1)
    lag1 = float(np.clip(np.corrcoef(pair)[0, 1], 0.0, 0.999))
    return Fluctuation(std_v=float(r.std()), lag1=lag1, period_s=period_s, smooth_s=smooth_s, source=source,
                       flights=len({s.flight_id for s in segments}), samples=int(len(r)))


def save_fluctuation(fluctuation: Fluctuation, path: str | Path) -> Path:
    return write_json(Path(path), fluctuation.to_dict(), indent=1)


def load_fluctuation(path: str | Path) -> Fluctuation:
    """Read a fluctuation file written by :func:`save_fluctuation` (``epds fluctuation``)."""
    path = resolve(path)
    raw = read_json_object(path, "vbat fluctuation")
    values = check_section(raw, _FORMAT_FIELD | spec_of(Fluctuation), str(path))
    del values["format"]
    return Fluctuation(**values)


@dataclass(frozen=True)
class Augmentation:
    """The randomisations applied to every training batch (normalised units)."""

    fluctuation: Fluctuation | None
    level_shift_v: float
    vbat_index: int
    vbat_std: float
    target: str

    @property
    def active(self) -> bool:
        return self.fluctuation is not None or self.level_shift_v > 0

    def describe(self) -> dict:
        return {"fluctuation": None if self.fluctuation is None else self.fluctuation.to_dict(),
                "level_shift_v": self.level_shift_v}

    def apply(self, x: np.ndarray, y: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """Randomised copies of input windows (B, len_in, F) and their targets (B, len_pred)."""
        x, y = x.copy(), y.copy()
        rows, len_in = x.shape[0], x.shape[1]
        vi, scale = self.vbat_index, self.vbat_std
        if self.fluctuation is not None:
            noise = self.fluctuation.paths(rng, rows, len_in + y.shape[1]) / scale
            x[:, :, vi] += noise[:, :len_in]
            base = noise[:, len_in - 1:len_in] if self.target == "delta" else 0.0
            y += noise[:, len_in:] - base
        if self.level_shift_v > 0:
            shift = rng.uniform(-self.level_shift_v, self.level_shift_v, size=(rows, 1)) / scale
            x[:, :, vi] += shift
            if self.target != "delta":
                y += shift
        return x.astype(np.float32), y.astype(np.float32)


def augmentation_from_config(config, pipeline, target: str, fluctuation: Fluctuation | None = None
                             ) -> Augmentation | None:
    """The configured randomisation for a model with this pipeline, or None when it is off.

    ``fluctuation`` replaces the file named in ``[augment] fluctuation`` (a report measures it
    on its own training flights; it then names no file, only not "none"). Randomising vbat
    needs vbat as an input of its own: with PCA the components mix it with the other features,
    so a PCA model trains without randomisation (its metadata says so).
    """
    a = config.augment
    use_noise = a["fluctuation"] != "none"
    if (not use_noise and a["level_shift_v"] == 0) or pipeline.components is not None:
        return None
    if use_noise and fluctuation is None:
        fluctuation = load_fluctuation(a["fluctuation"])
    return Augmentation(fluctuation if use_noise else None, a["level_shift_v"], pipeline.vbat_index,
                        pipeline.vbat_std, target)

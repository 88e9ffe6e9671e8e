"""Feature selection: the encoded features of a selection, normalisation and PCA.

A selection is ``vbat`` only, ``all`` of the paper's feature set (:mod:`~epds.ecp.data.encoders`),
or ``pca`` of the whole set. Normalisation and PCA are fitted on training flights only, so
nothing about the test flights leaks into the inputs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from epds.core.errors import ConfigError
from epds.ecp.data.cleaning import Segment
from epds.ecp.data.encoders import ENCODERS

if TYPE_CHECKING:
    from epds.ecp.data.config import EcpConfig


STD_FLOOR = 1e-6
"""A feature (nearly) constant on the training flights is scaled by 1 instead of by ~0."""


@dataclass
class FeaturePipeline:
    """Encoding, normalisation and optional PCA, fitted on training flights only."""

    selection: str
    features: tuple[str, ...]
    mean: np.ndarray
    std: np.ndarray
    components: np.ndarray | None = None

    @property
    def vbat_index(self) -> int:
        return self.features.index("vbat")

    @property
    def vbat_mean(self) -> float:
        return float(self.mean[self.vbat_index])

    @property
    def vbat_std(self) -> float:
        return float(self.std[self.vbat_index])

    @property
    def n_inputs(self) -> int:
        return len(self.features) if self.components is None else int(self.components.shape[0])

    def raw_columns(self) -> list[str]:
        cols: list[str] = []
        for name in self.features:
            for c in ENCODERS[name][0]:
                if c not in cols:
                    cols.append(c)
        return cols

    def check(self, segment: Segment) -> None:
        """ConfigError naming the columns this pipeline needs and the segment lacks."""
        missing = [c for c in self.raw_columns() if not segment.has(c)]
        if missing:
            reasons = "; ".join(f"{c}: {segment.unusable.get(c, 'not in the data')}" for c in missing)
            raise ConfigError(f"{segment.where}: features '{self.selection}' need column(s) {missing} "
                              f"({reasons}); use data that has them or a model trained on other features")

    def encode(self, segment: Segment) -> np.ndarray:
        """Normalised encoded features (T, F), before PCA."""
        self.check(segment)
        raw = np.stack([ENCODERS[n][1](segment) for n in self.features], axis=1)
        return (raw - self.mean) / self.std

    def project(self, z: np.ndarray) -> np.ndarray:
        """Model inputs from normalised features: PCA scores, or the features themselves."""
        return z if self.components is None else z @ self.components.T

    def to_dict(self) -> dict:
        return {"selection": self.selection, "features": list(self.features),
                "mean": self.mean.tolist(), "std": self.std.tolist(),
                "components": None if self.components is None else self.components.tolist()}

    @classmethod
    def from_dict(cls, data: dict) -> FeaturePipeline:
        try:
            components = data["components"]
            return cls(selection=data["selection"], features=tuple(data["features"]),
                       mean=np.asarray(data["mean"], dtype=float), std=np.asarray(data["std"], dtype=float),
                       components=None if components is None else np.asarray(components, dtype=float))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"feature pipeline in a model file is malformed ({exc})") from exc

    @classmethod
    def fit(cls, segments: Sequence[Segment], selection: str, config: EcpConfig) -> FeaturePipeline:
        """Fit normalisation (and PCA) on the given (training) segments."""
        features = config.feature_list(selection)
        if not segments:
            raise ConfigError("no training segments to fit the features on")
        probe = cls(selection, features, np.zeros(len(features)), np.ones(len(features)))
        raw = np.concatenate([probe.encode(s) for s in segments])
        mean = raw.mean(axis=0)
        std = raw.std(axis=0)
        std = np.where(std < STD_FLOOR, 1.0, std)
        pipe = cls(selection, features, mean, std)
        if selection == "pca":
            z = (raw - mean) / std
            _, sing, vt = np.linalg.svd(z - z.mean(axis=0), full_matrices=False)
            share = np.cumsum(sing ** 2) / np.sum(sing ** 2)
            k = int(np.searchsorted(share, config.features["pca_variance"] - 1e-12) + 1)
            comps = vt[:k]
            signs = np.sign(comps[np.arange(k), np.argmax(np.abs(comps), axis=1)])
            pipe.components = comps * signs[:, None]
        return pipe

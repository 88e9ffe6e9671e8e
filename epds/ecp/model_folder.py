"""A model folder's metadata, checked without torch: what ``epds train`` wrote beside the weights.

:func:`read_model_folder` checks everything a model folder says about itself (its format, the
weights file it names and their checksum, the model's shape, the features and their
normalisation, the interval), so that a scenario naming a model learns it is broken on load,
whatever its approaches, and :func:`epds.ecp.checkpoint.load_checkpoint` loads only weights
the metadata vouches for.
"""

from __future__ import annotations

import stat
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epds.core.file_io import sha256_file
from epds.core.config import Field, check_value, read_json_object
from epds.core.errors import ConfigError
from epds.core.paths import path_kind
from epds.ecp.data.config import MODEL_KINDS, PERIOD_FIELD, SELECTIONS, TARGETS
from epds.ecp.data.encoders import ENCODERS
from epds.ecp.data.features import FeaturePipeline

FORMAT = "epds-ecp-model/1"
WEIGHTS_FILE = "weights.pt"
META_FILE = "model.json"

_META_SPEC = {
    "kind": Field(str, choices=MODEL_KINDS),
    "len_in": Field(int, minimum=1, maximum=10_000),
    "len_pred": Field(int, minimum=1, maximum=10_000),
    "hidden": Field(int, minimum=1, maximum=4096),
    "layers": Field(int, minimum=1, maximum=16),
    "selection": Field(str, choices=SELECTIONS),
    "target": Field(str, choices=TARGETS),
    "period_s": PERIOD_FIELD,
}



@dataclass(frozen=True)
class ModelFolder:
    """A model folder whose metadata holds together: its shape, pipeline and weights file."""

    path: Path
    meta: dict
    shape: dict
    pipeline: FeaturePipeline
    weights: Path


def read_model_folder(path: str | Path) -> ModelFolder:
    """The checked metadata of the model folder ``path``; a ConfigError names what is wrong."""
    path = Path(path)
    meta_path = path / META_FILE
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise ConfigError(f"model folder {path} does not exist; name a folder `epds train` wrote") from None
    except OSError as exc:
        raise ConfigError(f"model folder {path} cannot be read ({exc.strerror}); name a folder `epds train` "
                          "wrote") from None
    if not stat.S_ISDIR(mode):
        raise ConfigError(f"model {path} is {path_kind(mode) or 'a file'}, not a model folder; name the folder `epds train` "
                          "wrote (it holds model.json and weights.pt)")
    if not meta_path.is_file():
        raise ConfigError(f"{path} is not a model folder: {META_FILE} is missing (train one with `epds train`)")
    meta = read_json_object(meta_path, "model metadata")
    if meta.get("format") != FORMAT:
        raise ConfigError(f"{meta_path} is not an {FORMAT} model file")
    described = meta.get("weights")
    name = described.get("file", WEIGHTS_FILE) if isinstance(described, dict) else None
    if not isinstance(name, str) or Path(name).name != name or name in ("", ".", ".."):
        raise ConfigError(f"{meta_path}: the weights must be a file in the model folder, got {name!r}")
    weights = path / name
    if not weights.is_file():
        raise ConfigError(f"{path}: weights file {name} is missing")
    if sha256_file(weights) != described.get("sha256"):
        raise ConfigError(f"{path}: {name} does not match {META_FILE} (checksum differs); "
                          "the folder mixes two saves, retrain or restore it")
    shape = {key: check_value(meta.get(key), spec, f"{meta_path}: field '{key}'") for key, spec in _META_SPEC.items()}
    pipeline = FeaturePipeline.from_dict(meta.get("pipeline") if isinstance(meta.get("pipeline"), dict) else {})
    _check_features(meta, pipeline, meta_path)
    if not (np.all(np.isfinite(pipeline.mean)) and np.all(np.isfinite(pipeline.std)) and np.all(pipeline.std > 0)):
        raise ConfigError(f"{meta_path}: the feature normalisation must be finite with positive spreads; "
                          "the model file is damaged, retrain it")
    _check_interval(meta, shape["len_pred"], meta_path)
    return ModelFolder(path, meta, shape, pipeline, weights)


def _check_features(meta: dict, pipeline: FeaturePipeline, meta_path: Path) -> None:
    """The features the metadata names are the pipeline's, each one this project encodes, with
    one mean and spread each (and PCA components over them, for the pca selection alone)."""
    features = list(pipeline.features)
    unknown = [f for f in features if f not in ENCODERS]
    if not features or unknown or len(set(features)) != len(features) or "vbat" not in features:
        raise ConfigError(f"{meta_path}: the pipeline's features {features} must be distinct names from "
                          f"{sorted(ENCODERS)}, vbat among them; the model file is damaged, retrain it")
    if meta.get("features") != features:
        raise ConfigError(f"{meta_path}: features {meta.get('features')!r} disagree with the {features} its "
                          "normalisation and weights were fitted on; restore the model file or retrain it")
    if pipeline.selection != meta.get("selection"):
        raise ConfigError(f"{meta_path}: the pipeline's selection {pipeline.selection!r} is not the model's "
                          f"{meta.get('selection')!r}; restore the model file or retrain it")
    if "raw_columns" in meta and meta["raw_columns"] != pipeline.raw_columns():
        raise ConfigError(f"{meta_path}: raw_columns {meta['raw_columns']!r} are not the columns features "
                          f"{features} read ({pipeline.raw_columns()}); restore the model file or retrain it")
    if pipeline.mean.shape != (len(features),) or pipeline.std.shape != (len(features),):
        raise ConfigError(f"{meta_path}: the normalisation has {pipeline.mean.size} means and {pipeline.std.size} "
                          f"spreads for {len(features)} features; restore the model file or retrain it")
    components = pipeline.components
    if (components is None) != (pipeline.selection != "pca") or (components is not None and not (
            components.ndim == 2 and components.shape[1] == len(features) and np.all(np.isfinite(components)))):
        raise ConfigError(f"{meta_path}: PCA components must be given for the pca selection alone, finite, "
                          f"one column per feature ({len(features)}); restore the model file or retrain it")


def _check_interval(meta: dict, len_pred: int, meta_path: Path) -> None:
    """A calibrated interval gives one half-width per predicted sample: calibration measures
    every horizon up to ``len_pred``, so another length is not this model's."""
    if meta.get("interval") is None:
        return
    from epds.ecp.intervals import VbatInterval

    widths = len(VbatInterval.from_dict(meta["interval"]).half_width_v)
    if widths != len_pred:
        raise ConfigError(f"{meta_path}: the interval gives {widths} half-widths but the model predicts "
                          f"len_pred = {len_pred} samples; restore the model file or recalibrate it (retrain)")

"""Trained models on disk: a weights file and a metadata JSON beside it, in one folder.

The metadata holds everything needed to use the weights on new data and to know where they
came from: the feature selection and names, the normalisation and PCA fitted on the training
flights, len_in and len_pred, model kind and size, the target form, the nominal current the
baselines and the energy conversion use, the training flights with a checksum of their
cleaned data, and the metrics. Both files are written atomically (temporary file, then
rename), the weights first; the metadata names the weights' SHA-256, so a folder caught
between two saves is detected on load instead of silently mixing models.
"""

from __future__ import annotations

import copy
import pickle
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from epds import __version__
from epds.core.atomic import write_json, write_with
from epds.core.file_io import sha256_file
from epds.ecp.augment import augmentation_from_config
from epds.ecp.baselines import NominalCurrent, fit_nominal_current
from epds.ecp.data import (Dataset, EcpConfig, FeaturePipeline, Segment, Split, data_checksum,
                           flight_fingerprints, load_config, require_windows, training_arrays, window_positions)
from epds.ecp.energy import energy_model_from_config
from epds.ecp.intervals import VbatInterval, calibrate
from epds.ecp.model_folder import FORMAT, META_FILE, WEIGHTS_FILE, read_model_folder
from epds.ecp.models import SequenceModel, TrainResult, build_model, configure_torch, train_model
from epds.ecp.predict import EnergyPredictor, ModelForecaster
from epds.core.errors import ConfigError

@dataclass
class Checkpoint:
    model: SequenceModel
    pipeline: FeaturePipeline
    meta: dict

    @property
    def kind(self) -> str:
        return self.meta["kind"]

    @property
    def selection(self) -> str:
        return self.pipeline.selection

    @property
    def len_in(self) -> int:
        return int(self.meta["len_in"])

    @property
    def len_pred(self) -> int:
        return int(self.meta["len_pred"])

    @property
    def target(self) -> str:
        return self.meta["target"]

    @property
    def nominal(self) -> NominalCurrent:
        return NominalCurrent.from_dict(self.meta["nominal_current"])

    @property
    def name(self) -> str:
        return f"{self.kind}-{self.selection}"

    @property
    def interval(self):
        """The calibrated :class:`~epds.ecp.intervals.VbatInterval`, or None (a model saved before
        intervals existed)."""
        data = self.meta.get("interval")
        return None if data is None else VbatInterval.from_dict(data)

    def forecaster(self):
        """This model as a :class:`~epds.ecp.predict.ModelForecaster`, its interval attached."""
        return ModelForecaster(self.model, self.pipeline, self.target, self.name, interval=self.interval)

    def check_data(self, segments: Sequence[Segment], period_s: float) -> None:
        """ConfigError unless every segment has the columns this model was trained on."""
        if abs(float(self.meta["period_s"]) - period_s) > 1e-9:
            raise ConfigError(f"the model was trained on {self.meta['period_s']} s samples, the data is "
                              f"resampled to {period_s} s; use the same [data] period_s")
        for s in segments:
            self.pipeline.check(s)


def _save_state(state: dict, path: Path) -> None:
    """torch.save through an open file: given a path, torch names the archive inside after the
    (temporary, random) file name, and equal weights would not give equal bytes."""
    with open(path, "wb") as fh:
        torch.save(state, fh)


def save_checkpoint(checkpoint: Checkpoint, path: str | Path) -> Path:
    """Write ``path/weights.pt`` then ``path/model.json``, each atomically; return ``path``."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"model path {path} is a file; a model is a folder (weights.pt + model.json)")
    path.mkdir(parents=True, exist_ok=True)
    weights = path / WEIGHTS_FILE
    state = {k: v.detach().to(torch.float32).contiguous() for k, v in checkpoint.model.state_dict().items()}
    write_with(weights, lambda tmp: _save_state(state, tmp))
    meta = dict(checkpoint.meta)
    meta["format"] = FORMAT
    meta["pipeline"] = checkpoint.pipeline.to_dict()
    meta["weights"] = {"file": WEIGHTS_FILE, "sha256": sha256_file(weights),
                       "parameters": int(sum(v.numel() for v in state.values()))}
    write_json(path / META_FILE, meta, indent=1)
    checkpoint.meta = meta
    return path


_UNSAFE_GLOBAL = re.compile(r"GLOBAL ([\w.]+)")
"""What torch's weights-only unpickler names when a file asks for something other than tensors
(``posix.system`` in a pickle that would run a command)."""


def load_checkpoint(path: str | Path) -> Checkpoint:
    """Read a model folder written by :func:`save_checkpoint`, checking that its files match.

    The folder's metadata is checked by :func:`epds.ecp.model_folder.read_model_folder`; the
    weights must then fit the shapes it describes and be finite; anything else is a ConfigError
    naming the folder.
    """
    folder = read_model_folder(path)
    shape, pipeline, name = folder.shape, folder.pipeline, folder.weights.name
    if not zipfile.is_zipfile(folder.weights):
        raise ConfigError(f"{folder.path}: {name} is not a torch archive (torch.save writes a zip file, and so did "
                          "`epds train`); a bare pickle is never loaded: restore the weights or retrain")
    try:
        model = SequenceModel(shape["kind"], pipeline.n_inputs, shape["len_in"], shape["len_pred"], shape["hidden"],
                              shape["layers"])
        state = torch.load(folder.weights, map_location="cpu", weights_only=True)
        model.load_state_dict(state)
    except pickle.UnpicklingError as exc:
        wanted = _UNSAFE_GLOBAL.search(str(exc))
        raise ConfigError(f"{folder.path}: {name} asks to build {wanted.group(1) if wanted else 'objects'}, not "
                          "tensors alone; torch refuses to load it (weights_only), so it is no model's weights: "
                          "restore them or retrain") from exc
    except (KeyError, RuntimeError, ValueError, TypeError, AttributeError, EOFError, OSError,
            zipfile.BadZipFile) as exc:
        raise ConfigError(f"{folder.path}: the weights do not fit the model the metadata describes "
                          f"({' '.join(str(exc).split())[:160]})") from exc
    broken = [key for key, value in model.state_dict().items() if not bool(torch.isfinite(value).all())]
    if broken:
        raise ConfigError(f"{folder.path}: {name} holds weights that are not finite numbers (NaN or infinity in "
                          f"{', '.join(broken[:3])}{' ...' if len(broken) > 3 else ''}); the model is damaged, "
                          "retrain it or restore its weights")
    model.eval()
    return Checkpoint(model, pipeline, folder.meta)


def load_predictor(model_path, config: EcpConfig | None = None, method: str | None = None) -> EnergyPredictor:
    """The scheduler's entry point: a trained model folder as a ready :class:`~epds.ecp.predict.Predictor`."""
    config = config or load_config()
    configure_torch(config.train["threads"])
    ckpt = load_checkpoint(model_path)
    if abs(float(ckpt.meta["period_s"]) - config.data["period_s"]) > 1e-9:
        raise ConfigError(f"{model_path} was trained on {ckpt.meta['period_s']} s samples, the configuration "
                          f"resamples to {config.data['period_s']} s")
    return EnergyPredictor(ckpt.forecaster(), energy_model_from_config(config, method), ckpt.nominal, config)


def train_checkpoint(dataset: Dataset, split: Split, config: EcpConfig, *, kind: str, selection: str,
                     len_in: int, len_pred: int, hidden: int, layers: int, lr: float, epochs: int,
                     seed: int, target: str | None = None, max_train_windows: int | None = None,
                     augment: bool = True, fluctuation=None, log=None) -> tuple[Checkpoint, TrainResult]:
    """Fit features on the training flights, train with early stopping on the validation ones,
    and calibrate the prediction interval on the validation flights.

    ``augment`` applies the ``[augment]`` randomisations (``fluctuation`` replacing the file it
    names); the metadata records which.
    """
    target = target or config.model["target"]
    train_segs, val_segs = _split_segments(dataset, split)
    pipeline = FeaturePipeline.fit(train_segs, selection, config)
    model = build_model(kind, pipeline.n_inputs, len_in, len_pred, hidden, layers, seed)
    randomise = augmentation_from_config(config, pipeline, target, fluctuation) if augment else None
    t = config.train
    result = _train_on(model, pipeline, train_segs, val_segs, config, target, lr=lr, epochs=epochs,
                       patience=t["patience"], seed=seed, augment=randomise,
                       max_train_windows=max_train_windows or t["max_train_windows"], log=log)
    nominal = fit_nominal_current(train_segs, config.energy["nominal_current_a"])
    meta = {
        "kind": kind, "selection": selection, "features": list(pipeline.features),
        "raw_columns": pipeline.raw_columns(), "len_in": len_in, "len_pred": len_pred,
        "hidden": hidden, "layers": layers, "target": target, "period_s": config.data["period_s"],
        "nominal_current": nominal.to_dict(),
        "training": _training_record(dataset, split, train_segs, val_segs, config, result, seed, lr, epochs,
                                     randomise),
        "metrics": {"val_rmse_v": float(np.sqrt(result.best_val_loss) * pipeline.vbat_std)},
        "versions": {"epds": __version__, "torch": torch.__version__},
    }
    checkpoint = Checkpoint(model, pipeline, meta)
    checkpoint.meta["interval"] = _calibrated(checkpoint, val_segs, config, "validation flights of the training")
    return checkpoint, result


def finetune_checkpoint(init: Checkpoint, dataset: Dataset, split: Split, config: EcpConfig, *,
                        seed: int, lr: float | None = None, epochs: int | None = None,
                        log=None) -> tuple[Checkpoint, TrainResult]:
    """``init`` adapted to the flights of ``dataset`` (real logs): its normalisation and shape
    kept, its weights trained further at the ``[finetune]`` rate, early-stopped and the interval
    recalibrated on the validation flights. The metadata keeps what ``init`` was trained on and
    adds what it was tuned on. No randomisation: the data is the real thing."""
    f = config.finetune
    lr, epochs = lr or f["lr"], epochs or f["epochs"]
    train_segs, val_segs = _split_segments(dataset, split)
    for s in train_segs + val_segs:
        init.pipeline.check(s)
    model = copy.deepcopy(init.model)
    result = _train_on(model, init.pipeline, train_segs, val_segs, config, init.target, lr=lr, epochs=epochs,
                       patience=f["patience"], seed=seed, augment=None,
                       max_train_windows=f["max_train_windows"], log=log)
    meta = copy.deepcopy(init.meta)
    for key in ("weights", "format", "pipeline"):
        meta.pop(key, None)
    earlier = meta.get("tuning", [])
    meta["tuning"] = [*earlier, _training_record(dataset, split, train_segs, val_segs, config, result, seed, lr,
                                                 epochs, None)]
    previous_seen = set(meta.get("training", {}).get("seen_flights", []))
    meta["training"]["seen_flights"] = sorted(previous_seen | set(flight_fingerprints(train_segs + val_segs).values()))
    meta["metrics"] = {"val_rmse_v": float(np.sqrt(result.best_val_loss) * init.pipeline.vbat_std)}
    meta["versions"] = {"epds": __version__, "torch": torch.__version__}
    checkpoint = Checkpoint(model, init.pipeline, meta)
    checkpoint.meta["interval"] = _calibrated(checkpoint, val_segs, config, "validation flights of the fine-tuning")
    return checkpoint, result


def _split_segments(dataset: Dataset, split: Split) -> tuple[list[Segment], list[Segment]]:
    train_segs = dataset.subset(split.train).segments
    val_segs = dataset.subset(split.val).segments
    if not train_segs or not val_segs:
        raise ConfigError("the split leaves no training or no validation segments")
    return train_segs, val_segs


def _train_on(model: SequenceModel, pipeline: FeaturePipeline, train_segs, val_segs, config: EcpConfig,
              target: str, *, lr: float, epochs: int, patience: int, seed: int, augment, max_train_windows: int,
              log) -> TrainResult:
    """Windows of the training and validation segments, then :func:`train_model`."""
    for s in val_segs:
        pipeline.check(s)
    d, t = config.data, config.train
    len_in, len_pred = model.len_in, model.len_pred
    train_pos = window_positions(train_segs, len_in, d["train_stride"])
    val_pos = window_positions(val_segs, len_in, d["eval_stride"])
    require_windows(train_pos, train_segs, len_in, "training flights")
    require_windows(val_pos, val_segs, len_in, "validation flights")
    train_arr = training_arrays(train_segs, pipeline, len_in, len_pred, d["train_stride"], target, train_pos)
    val_arr = training_arrays(val_segs, pipeline, len_in, len_pred, d["eval_stride"], target, val_pos)
    return train_model(model, train_arr, val_arr, lr=lr, epochs=epochs, patience=patience,
                       batch_size=t["batch_size"], grad_clip=t["grad_clip"], seed=seed, threads=t["threads"],
                       max_train_windows=max_train_windows, augment=augment, log=log)


def _training_record(dataset: Dataset, split: Split, train_segs, val_segs, config: EcpConfig,
                     result: TrainResult, seed: int, lr: float, epochs: int, augment) -> dict:
    return {
        "dataset": dataset.source, "dataset_checksum": dataset.checksum,
        "checksum": data_checksum(train_segs), "split": split.to_dict(),
        "seen_flights": sorted(flight_fingerprints(train_segs + val_segs).values()),
        "split_seed": config.data["split_seed"], "seed": seed, "lr": lr,
        "epochs_max": epochs, "epochs_run": len(result.history), "best_epoch": result.best_epoch,
        "windows": result.windows, "seconds": round(result.seconds, 2),
        "augmentation": None if augment is None else augment.describe(),
        "history": [{k: round(v, 6) if isinstance(v, float) else v for k, v in h.items()}
                    for h in result.history],
    }


def _calibrated(checkpoint: Checkpoint, val_segs, config: EcpConfig, source: str) -> dict:
    forecaster = ModelForecaster(checkpoint.model, checkpoint.pipeline, checkpoint.target, checkpoint.name)
    return calibrate(forecaster, val_segs, checkpoint.len_pred, config.data["eval_stride"],
                     config.interval["coverage"], source).to_dict()

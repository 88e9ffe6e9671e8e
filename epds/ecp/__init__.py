"""Energy consumption prediction (ECP): the paper's Bi-LSTM, baselines, Algorithm 1, evaluation.

Public API (imported lazily, so that reading a dataset does not load torch):

- data: :func:`load_config`, :func:`load_dataset`, :func:`load_logs`, :class:`Dataset`,
  :class:`Segment`, :class:`FeaturePipeline`, :func:`split_flights`, :func:`kfold_flights`;
- models and checkpoints: :class:`SequenceModel`, :func:`train_checkpoint`,
  :func:`save_checkpoint`, :func:`load_checkpoint`, :class:`Checkpoint`;
- prediction: :class:`Predictor` (the scheduler's interface), :func:`algorithm1`,
  :class:`ModelForecaster`, :class:`EnergyPredictor`, :func:`load_predictor`,
  :func:`baseline_predictors`;
- baselines: :class:`Persistence`, :class:`LinearExtrapolation`, :class:`PhysicsEstimate`;
- energy: :func:`energy_mah`, :func:`energy_model_from_config`, :class:`EnergyModel`;
- evaluation: :func:`evaluate_checkpoint`, :func:`run_report`.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "EcpConfig": "data", "load_config": "data", "load_dataset": "data", "load_logs": "data",
    "Dataset": "data", "Segment": "data", "FeaturePipeline": "data", "Split": "data",
    "split_flights": "data", "kfold_flights": "data", "segment_from_history": "data",
    "SequenceModel": "models", "train_model": "models",
    "Checkpoint": "checkpoint", "train_checkpoint": "checkpoint", "save_checkpoint": "checkpoint",
    "load_checkpoint": "checkpoint",
    "Predictor": "predict", "algorithm1": "predict", "ModelForecaster": "predict",
    "EnergyPredictor": "predict", "load_predictor": "checkpoint", "baseline_predictors": "predict",
    "Persistence": "baselines", "LinearExtrapolation": "baselines", "PhysicsEstimate": "baselines",
    "NominalCurrent": "baselines", "fit_nominal_current": "baselines",
    "EnergyModel": "energy", "energy_model_from_config": "energy",
    "evaluate_checkpoint": "evaluate", "window_rmse": "evaluate", "segment_energy": "evaluate",
    "run_report": "energy_report",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'epds.ecp' has no attribute '{name}'")
    return getattr(importlib.import_module(f"epds.ecp.{_EXPORTS[name]}"), name)

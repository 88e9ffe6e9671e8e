"""Scoring predictors on held-out flights: vbat RMSE over windows, and segment energy error.

Every predictor (the trained model and each baseline) is scored on the same windows of the
same held-out segments, so the numbers are comparable. Two scores:

- *window RMSE* (volts), the paper's metric: from every window of ``len_in`` samples (taken
  every ``eval_stride`` samples), predict the next ``len_pred`` vbat samples (fewer at the
  end of a segment) and pool the squared errors;
- *segment energy error* (%): observe the first fraction of a segment, predict the rest of
  it with Algorithm 1 and convert to mAh; compare with the charge the cell really gave (the
  logged current, integrated). The conversion's own error is reported beside it, by
  converting the true future vbat the same way.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from epds.ecp.baselines import LinearExtrapolation, NominalCurrent, Persistence, PhysicsEstimate
from epds.ecp.checkpoint import Checkpoint
from epds.ecp.data import EcpConfig, Segment, flight_fingerprints, window_positions
from epds.ecp.energy import EnergyModel
from epds.ecp.predict import EnergyPredictor, Forecaster
from epds.core.errors import ConfigError

TRUE_VBAT = "true vbat"
"""Row of the energy table that converts the true future vbat: the conversion's own error."""


def baselines(len_in: int, energy: EnergyModel, nominal: NominalCurrent) -> list[Forecaster]:
    return [Persistence(), LinearExtrapolation(len_in), PhysicsEstimate(energy, nominal)]


def checkpoint_forecasters(checkpoint: Checkpoint, energy: EnergyModel) -> list[Forecaster]:
    """The model of a checkpoint followed by the baselines, fitted on the same training flights."""
    return [checkpoint.forecaster(), *baselines(checkpoint.len_in, energy, checkpoint.nominal)]


def window_rmse(forecasters: Sequence[Forecaster], segments: Sequence[Segment], len_in: int,
                len_pred: int, stride: int) -> dict[str, dict]:
    """RMSE (V) of every forecaster over the same windows of ``segments``."""
    positions = window_positions(segments, len_in, stride)
    if not positions:
        longest = max((len(s) for s in segments), default=0)
        raise ConfigError(f"no evaluation window: len_in = {len_in} needs segments longer than "
                          f"{len_in} samples, the longest held-out one has {longest}")
    histories = [segments[i].slice(0, end) for i, end in positions]
    targets = [segments[i].vbat[end:end + len_pred] for i, end in positions]
    steps = [len(t) for t in targets]
    truth = np.concatenate(targets)
    out = {}
    for f in forecasters:
        pred = np.concatenate(f.forecast(histories, steps))
        err = pred - truth
        out[f.name] = {"rmse_v": float(np.sqrt(np.mean(err ** 2))), "mae_v": float(np.mean(np.abs(err))),
                       "windows": len(positions), "samples": int(len(truth))}
    return out


def segment_energy(predictors: Sequence[EnergyPredictor], segments: Sequence[Segment],
                   prefix_fraction: float) -> dict:
    """Energy of the rest of each segment after its first ``prefix_fraction``, per predictor.

    Segments without a logged current (no truth) or whose prefix is shorter than a
    predictor's input are counted in ``skipped``.
    """
    need = max(p.len_in for p in predictors)
    rows, skipped = [], {"no_current": 0, "prefix_too_short": 0}
    usable = []
    for s in segments:
        k = int(math.ceil(prefix_fraction * len(s)))
        if not s.has("current_a"):
            skipped["no_current"] += 1
        elif k < need or k >= len(s):
            skipped["prefix_too_short"] += 1
        else:
            usable.append((s, k))
    if not usable:
        return {"rows": [], "skipped": skipped, "state": None}
    histories = [s.slice(0, k) for s, k in usable]
    steps = [len(s) - k for s, k in usable]
    predicted = {p.name: [e for _, e in p.predict_histories(histories, steps)] for p in predictors}
    energy, nominal = predictors[0].energy, predictors[0].nominal
    converted = energy.energies([s.vbat[k:] for s, k in usable], histories, nominal.for_histories(histories))
    for j, (s, k) in enumerate(usable):
        row = {"flight_id": s.flight_id, "segment": s.segment, "wind": s.wind, "samples": len(s),
               "prefix": k, "true_mah": s.energy_mah(k),
               "predicted_mah": {name: values[j] for name, values in predicted.items()}}
        row["predicted_mah"][TRUE_VBAT] = converted[j]
        rows.append(row)
    return {"rows": rows, "skipped": skipped, "state": energy.state_kind(histories)}


def summarise_energy(rows: Sequence[dict]) -> dict:
    """Mean absolute and mean signed error (% of the true energy), per wind and overall."""
    if not rows:
        return {}
    names = list(rows[0]["predicted_mah"])
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["wind"], []).append(r)
    groups = dict(sorted(groups.items()))
    groups["all"] = list(rows)
    out = {}
    for wind, group in groups.items():
        truth = np.array([r["true_mah"] for r in group])
        out[wind] = {"segments": len(group), "true_mah_mean": float(truth.mean())}
        for name in names:
            pct = 100.0 * (np.array([r["predicted_mah"][name] for r in group]) - truth) / truth
            out[wind][name] = {"mape_pct": float(np.mean(np.abs(pct))), "bias_pct": float(np.mean(pct))}
    return out


def held_out_segments(checkpoint: Checkpoint, dataset) -> tuple[list[Segment], str]:
    """The flights of ``dataset`` the model has never seen in training or validation.

    Flights are recognised by a fingerprint of their cleaned data, so a copy of the training
    dataset under another path or with other flight ids is still split honestly.
    """
    seen = set(checkpoint.meta.get("training", {}).get("seen_flights", []))
    prints = flight_fingerprints(dataset.segments)
    fresh = sorted(f for f, digest in prints.items() if digest not in seen)
    if not fresh:
        raise ConfigError(f"every flight of {dataset.source} was used to train or validate this model; "
                          "evaluate on other flights")
    left_out = len(prints) - len(fresh)
    which = f"{len(fresh)} flights the model never saw" + (
        f" ({left_out} of the dataset's flights were used in training and left out)" if left_out else "")
    return dataset.subset(fresh).segments, which


def evaluate_checkpoint(checkpoint: Checkpoint, segments: Sequence[Segment], config: EcpConfig,
                        energy: EnergyModel, *, energy_too: bool = True) -> dict:
    """RMSE of the model and the baselines (and segment energy errors) on ``segments``."""
    checkpoint.check_data(segments, config.data["period_s"])
    forecasters = checkpoint_forecasters(checkpoint, energy)
    rmse = window_rmse(forecasters, segments, checkpoint.len_in, checkpoint.len_pred,
                       config.data["eval_stride"])
    out = {"model": checkpoint.name, "len_in": checkpoint.len_in, "len_pred": checkpoint.len_pred,
           "segments": len(segments), "flights": len({s.flight_id for s in segments}), "rmse": rmse}
    if energy_too:
        predictors = [EnergyPredictor(f, energy, checkpoint.nominal, config) for f in forecasters]
        result = segment_energy(predictors, segments, config.report["energy_prefix"])
        out["energy"] = {"prefix_fraction": config.report["energy_prefix"], "method": energy.method,
                         "state": result["state"], "skipped": result["skipped"],
                         "by_wind": summarise_energy(result["rows"])}
    return out

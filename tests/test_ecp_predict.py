"""Algorithm 1 (chaining and clipping), the Predictor interface, and batched inference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from epds.ecp.baselines import LinearExtrapolation, NominalCurrent, Persistence, PhysicsEstimate
from epds.ecp.data import FeaturePipeline
from epds.ecp.energy import energy_model_from_config
from epds.ecp.models import build_model
from epds.ecp.predict import EnergyPredictor, ModelForecaster, Predictor, algorithm1
from epds.core.cell import INVERSION_TOLERANCE_A
from epds.core.errors import ConfigError
from epds.core.telemetry import read_table
from test_ecp_support import SAMPLE, sample_dataset, tiny_config

NOMINAL = NominalCurrent(1.93, 0.0, "test")


def _forecaster(len_in, len_pred, selection="vbat", seed=0):
    config = tiny_config()
    segments = sample_dataset().segments
    pipe = FeaturePipeline.fit(segments, selection, config)
    model = build_model("bilstm", pipe.n_inputs, len_in, len_pred, 4, 1, seed=seed)
    return ModelForecaster(model, pipe, "delta")


@settings(max_examples=40, deadline=None)
@given(len_pred=st.integers(1, 60), len_seg=st.integers(0, 400))
def test_algorithm1_returns_exactly_the_segment_length(len_pred, len_seg):
    fc = _forecaster(10, len_pred)
    seg = sample_dataset().segments[0]
    out = fc.forecast([seg.slice(0, 30)], [len_seg])[0]
    assert out.shape == (len_seg,)
    assert np.all(np.isfinite(out))
    assert fc.calls == math.ceil(len_seg / len_pred)


@settings(max_examples=30, deadline=None)
@given(len_in=st.integers(1, 12), len_pred=st.integers(1, 30), len_seg=st.integers(0, 200),
       batch=st.integers(1, 4))
def test_algorithm1_chains_and_clips_for_any_predictor(len_in, len_pred, len_seg, batch):
    calls = []

    def predict(seq_in):
        calls.append(seq_in.copy())
        return seq_in[:, -1, :1] + np.arange(1, len_pred + 1)[None, :]

    def next_input(seq_in, pred):
        return np.concatenate([seq_in, pred[:, :, None]], axis=1)[:, -len_in:]

    seq = np.zeros((batch, len_in, 1))
    out = algorithm1(predict, seq, len_seg, next_input)
    assert out.shape == (batch, len_seg)
    assert np.allclose(out, np.arange(1, len_seg + 1)[None, :])
    assert len(calls) == math.ceil(len_seg / len_pred)


def test_chained_output_starts_with_the_single_prediction():
    fc = _forecaster(10, 20)
    seg = sample_dataset().segments[1]
    short = fc.forecast([seg.slice(0, 40)], [20])[0]
    long = fc.forecast([seg.slice(0, 40)], [75])[0]
    assert np.allclose(long[:20], short)
    assert long.shape == (75,)


def test_predictors_share_the_scheduler_interface_and_take_tables_or_arrays():
    config = tiny_config()
    energy = energy_model_from_config(config)
    fc = _forecaster(10, 20)
    predictors = [EnergyPredictor(f, energy, NOMINAL, config)
                  for f in (fc, Persistence(), LinearExtrapolation(10), PhysicsEstimate(energy, NOMINAL))]
    table = read_table(SAMPLE / "telemetry.parquet")
    rows = np.flatnonzero((table["flight_id"] == 0) & (table["segment"] == 0))[:40]
    window = {k: v[rows] for k, v in table.items()}
    for p in predictors:
        assert isinstance(p, Predictor)
        for w in (window, window["vbat"]):
            vbat, mah = p.predict_energy(w, 123)
            assert vbat.shape == (123,)
            assert 2.0 < mah < 15.0, p.name
        assert p.predict_energy(window, 0)[0].shape == (0,)


def test_bad_windows_are_clear_errors():
    config = tiny_config()
    p = EnergyPredictor(_forecaster(10, 20), energy_model_from_config(config), NOMINAL, config)
    with pytest.raises(ConfigError, match="too short.*len_in = 10"):
        p.predict_energy(np.full(5, 3.9), 50)
    with pytest.raises(ConfigError, match="cannot be cleaned"):
        p.predict_energy(np.full(30, np.nan), 50)
    with pytest.raises(ConfigError, match="non-negative"):
        p.predict_energy(np.full(30, 3.9), -1)
    multi = EnergyPredictor(_forecaster(10, 20, "all"), energy_model_from_config(config), NOMINAL, config)
    with pytest.raises(ConfigError, match="need column"):
        multi.predict_energy(np.full(30, 3.9), 50)
    with pytest.raises(ConfigError, match="columns"):
        multi.predict_energy(np.full((30, 2), 3.9), 50)


def test_a_batch_of_50_drones_matches_one_by_one():
    config = tiny_config()
    p = EnergyPredictor(_forecaster(10, 20, "all"), energy_model_from_config(config), NOMINAL, config)
    segments = sample_dataset().segments
    histories = [segments[i % len(segments)].slice(0, 20 + i) for i in range(50)]
    steps = [30 + 3 * i for i in range(50)]
    batch = p.predict_energy_batch(histories, steps)
    assert len(batch) == 50
    for i in (0, 17, 49):
        vbat, mah = p.predict_energy(histories[i], steps[i])
        assert batch[i][0].shape == (steps[i],)
        assert np.allclose(batch[i][0], vbat, atol=1e-6)
        assert batch[i][1] == pytest.approx(mah, rel=0.0, abs=INVERSION_TOLERANCE_A * steps[i] * 0.1 / 3.6)

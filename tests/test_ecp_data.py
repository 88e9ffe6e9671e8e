"""Cleaning, feature selection, sequence packaging and flight splits of the ECP data."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from epds.ecp.data import (FeaturePipeline, clean_segment, kfold_flights, load_config, load_dataset,
                           load_logs, split_flights, training_arrays, window_positions)
from epds.core.errors import ConfigError
from epds.core.telemetry import read_table, write_table
from test_ecp_support import SAMPLE, sample_dataset, tiny_config


def _rows(n=40, period=0.1, **extra):
    t = np.arange(n) * period
    rows = {"time_s": t, "vbat": 3.9 - 0.001 * np.arange(n), "z": np.full(n, 0.7)}
    rows.update(extra)
    return rows


def test_sample_dataset_is_in_flight_segments_on_the_100ms_grid():
    ds = sample_dataset()
    assert ds.report["segments"] == len(ds.segments) > 10
    for s in ds.segments:
        assert np.allclose(np.diff(s.time_s), 0.1)
        assert set(s.roles) <= {"start", "fly", "destination"}
        assert s.wind in {"none", "N6.1", "E7.6"}
    assert len(ds.flight_ids()) == ds.report["flights"]


def test_duplicated_and_out_of_order_rows_are_sorted_and_dropped():
    rows = _rows(30)
    order = np.r_[np.arange(30), [5, 6, 7]]
    shuffled = np.random.default_rng(0).permutation(order)
    messy = {k: v[shuffled] for k, v in rows.items()}
    seg = clean_segment(messy, period_s=0.1, max_gap_s=1.0, where="test")
    assert len(seg) == 30
    assert np.allclose(seg.vbat, rows["vbat"])


def test_missing_values_are_interpolated_over_short_gaps():
    rows = _rows(40)
    vbat = rows["vbat"].copy()
    vbat[10:14] = np.nan
    seg = clean_segment(dict(rows, vbat=vbat), period_s=0.1, max_gap_s=1.0, where="test")
    assert np.all(np.isfinite(seg.vbat))
    assert np.allclose(seg.vbat, rows["vbat"], atol=1e-9)


def test_nans_that_cannot_be_cleaned_are_a_clear_error():
    rows = _rows(40)
    vbat = rows["vbat"].copy()
    vbat[5:30] = np.nan
    with pytest.raises(ConfigError, match="vbat has a run of missing values 2.60 s long"):
        clean_segment(dict(rows, vbat=vbat), period_s=0.1, max_gap_s=1.0, where="test")
    with pytest.raises(ConfigError, match="every value is missing"):
        clean_segment(dict(rows, vbat=np.full(40, np.nan)), period_s=0.1, max_gap_s=1.0, where="test")


def test_a_long_gap_in_another_column_only_fails_the_model_that_needs_it():
    rows = _rows(40)
    z = rows["z"].copy()
    z[:30] = np.nan
    seg = clean_segment(dict(rows, z=z), period_s=0.1, max_gap_s=1.0, where="test")
    assert "z" not in seg.columns and "missing" in seg.unusable["z"]
    with pytest.raises(ConfigError, match="lacks column 'z'"):
        seg.column("z")


def test_missing_rows_beyond_the_gap_limit_are_an_error():
    rows = _rows(40)
    rows["time_s"] = np.r_[rows["time_s"][:20], rows["time_s"][20:] + 5.0]
    with pytest.raises(ConfigError, match="without rows"):
        clean_segment(rows, period_s=0.1, max_gap_s=1.0, where="test")


def test_fast_logs_are_averaged_per_period_not_decimated():
    t = np.arange(0, 4.0, 0.01)
    noise = np.where(np.arange(len(t)) % 2 == 0, 0.01, -0.01)
    seg = clean_segment({"time_s": t, "vbat": 3.8 + noise}, period_s=0.1, max_gap_s=1.0, where="test")
    assert len(seg) == 40
    assert np.allclose(seg.vbat[1:-1], 3.8, atol=1e-9)


def test_wrapped_angles_are_interpolated_the_short_way():
    rows = {"time_s": np.array([0.0, 0.2]), "vbat": np.array([3.9, 3.9]),
            "wind_dir_deg": np.array([350.0, 10.0])}
    seg = clean_segment(rows, period_s=0.1, max_gap_s=1.0, where="test")
    assert seg.columns["wind_dir_deg"][1] == pytest.approx(0.0, abs=1e-9) or \
        seg.columns["wind_dir_deg"][1] == pytest.approx(360.0, abs=1e-9)


def test_bare_telemetry_file_and_folder_of_files_load(tmp_path):
    table = read_table(SAMPLE / "telemetry.parquet")
    first, second = table["flight_id"] <= 1, (table["flight_id"] >= 2) & (table["flight_id"] <= 3)
    write_table({k: v[first] for k, v in table.items()}, tmp_path / "a.parquet")
    write_table({k: v[second] for k, v in table.items()}, tmp_path / "b.csv")
    one = load_dataset(tmp_path / "a.parquet", tiny_config())
    other = load_dataset(tmp_path / "b.csv", tiny_config())
    both = load_dataset(tmp_path, tiny_config())
    assert len(both.segments) == len(one.segments) + len(other.segments)
    assert len(both.flight_ids()) == len(one.flight_ids()) + len(other.flight_ids())
    assert all(s.wind.startswith(("from ", "calm")) for s in one.segments)
    write_table({k: v[first] for k, v in table.items()}, tmp_path / "c.csv")  # a copy of a.parquet's flights
    again = load_dataset(tmp_path, tiny_config())
    assert again.flight_ids() == both.flight_ids() and again.report["flights_repeated"] == len(one.flight_ids())


def test_log_without_time_needs_dt_and_recognises_crazyflie_names(tmp_path):
    path = tmp_path / "log.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["x_estimate", "y_estimate", "z_estimate", "battery_voltage"])
        for i in range(1200):
            z = 0.0 if i < 100 or i > 1100 else 0.5
            w.writerow([0.0, 0.0, z, 3.9 - 1e-4 * i])
    with pytest.raises(ConfigError, match="--dt"):
        load_logs([path], tiny_config())
    ds = load_logs([path], tiny_config(), dt=0.01)
    seg = ds.segments[0]
    assert 95 <= len(seg) <= 102
    assert seg.vbat[0] < 3.9 - 1e-4 * 90


def test_wrong_columns_are_a_clear_error(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("time_s,temperature\n0,3.9\n0.1,3.8\n")
    with pytest.raises(ConfigError, match="has no vbat column .recognised: the schema's names and battery_voltage"):
        load_logs([path], tiny_config())
    pipe = FeaturePipeline.fit(sample_dataset().segments[:4], "all", tiny_config())
    ds = load_logs([_vbat_only_csv(tmp_path)], tiny_config())
    with pytest.raises(ConfigError, match=r"features 'all' need column\(s\)"):
        pipe.encode(ds.segments[0])


def _vbat_only_csv(tmp_path):
    path = tmp_path / "vbat.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["timestamp (s)", "battery_voltage (V)"])
        for i in range(60):
            w.writerow([0.1 * i, 3.9 - 0.001 * i])
    return path


def test_split_keeps_every_flight_on_one_side():
    ds = sample_dataset()
    split = split_flights(ds, 0.2, 0.15, seed=3)
    train, val, test = map(set, (split.train, split.val, split.test))
    assert train and val and test
    assert not (train & test) and not (train & val) and not (val & test)
    assert train | val | test == set(ds.flight_ids())
    segs_test = {(s.flight_id, s.segment) for s in ds.subset(test).segments}
    segs_train = {(s.flight_id, s.segment) for s in ds.subset(train).segments}
    assert not {f for f, _ in segs_test} & {f for f, _ in segs_train}


@settings(max_examples=25, deadline=None)
@given(k=st.integers(2, 4), seed=st.integers(0, 10_000))
def test_kfold_tests_every_flight_exactly_once(k, seed):
    ds = sample_dataset()
    folds = kfold_flights(ds, k, seed)
    tested = [f for _, test in folds for f in test]
    assert sorted(tested) == ds.flight_ids()
    for train, test in folds:
        assert not set(train) & set(test)


def test_normalisation_and_pca_are_fitted_on_training_flights_only():
    ds = sample_dataset()
    split = split_flights(ds, 0.2, 0.15, seed=0)
    train = ds.subset(split.train).segments
    pipe = FeaturePipeline.fit(train, "pca", tiny_config())
    assert pipe.components is not None and 1 <= pipe.components.shape[0] < len(pipe.features)
    rows = np.concatenate([FeaturePipeline("all", pipe.features, np.zeros(len(pipe.features)),
                                           np.ones(len(pipe.features))).encode(s) for s in train])
    assert np.allclose(pipe.mean, rows.mean(axis=0))
    again = FeaturePipeline.fit(train + ds.subset(split.test).segments[:0], "pca", tiny_config())
    assert np.allclose(again.components, pipe.components)
    with_test = FeaturePipeline.fit(ds.segments, "pca", tiny_config())
    assert not np.allclose(with_test.mean, pipe.mean)


def test_all_features_encode_angles_as_sin_cos_and_roles_one_hot():
    ds = sample_dataset()
    pipe = FeaturePipeline.fit(ds.segments, "all", tiny_config())
    seg = ds.segments[0]
    raw = pipe.encode(seg) * pipe.std + pipe.mean
    names = list(pipe.features)
    sin, cos = raw[:, names.index("wind_dir_sin")], raw[:, names.index("wind_dir_cos")]
    assert np.allclose(sin ** 2 + cos ** 2, 1.0)
    roles = raw[:, [names.index(n) for n in ("loc_start", "loc_fly", "loc_destination")]]
    assert np.allclose(roles.sum(axis=1), 1.0)


def test_windows_mask_targets_past_the_segment_end():
    ds = sample_dataset()
    segs = ds.segments[:3]
    pipe = FeaturePipeline.fit(segs, "vbat", tiny_config())
    arrays = training_arrays(segs, pipe, 10, 400, 50, "delta")
    assert arrays.x.shape[1:] == (10, 1) and arrays.y.shape[1] == 400
    assert arrays.mask[:, 0].all() and not arrays.mask[:, -1].any()
    positions = window_positions(segs, 10, 50)
    for row, (i, end) in enumerate(positions):
        assert arrays.mask[row].sum() == min(400, len(segs[i]) - end)


def test_configuration_is_validated_on_load(tmp_path):
    from test_ecp_support import tiny_config_text

    bad = tmp_path / "bad.toml"
    bad.write_text(tiny_config_text().replace("hidden = 8", "hidden = -3"))
    with pytest.raises(ConfigError, match="hidden"):
        load_config(bad)
    bad.write_text(tiny_config_text().replace('vbat = ["vbat"]', 'vbat = ["volts"]'))
    with pytest.raises(ConfigError, match="unknown feature"):
        load_config(bad)
    assert load_config().model["kind"] in ("bilstm", "rnn")

"""Model folders: round trip, metadata, atomic pairing, and refusal of data with other features."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from epds.ecp.checkpoint import load_checkpoint, save_checkpoint, train_checkpoint
from epds.ecp.data import data_checksum, load_logs, split_flights
from epds.ecp.model_folder import read_model_folder
from epds.ecp.checkpoint import load_predictor
from epds.core.file_io import sha256_file
from epds.core.errors import ConfigError
from test_ecp_support import sample_dataset, tiny_config


@pytest.fixture(scope="module")
def trained():
    ds = sample_dataset()
    split = split_flights(ds, 0.2, 0.15, 0)
    ckpt, _ = train_checkpoint(ds, split, tiny_config(), kind="bilstm", selection="pca", len_in=10, len_pred=20,
                               hidden=8, layers=1, lr=0.01, epochs=2, seed=0)
    return ds, split, ckpt


def test_checkpoint_round_trips(trained, tmp_path):
    ds, split, ckpt = trained
    path = save_checkpoint(ckpt, tmp_path / "model")
    assert sorted(p.name for p in path.iterdir()) == ["model.json", "weights.pt"]
    back = load_checkpoint(path)
    meta = back.meta
    for key in ("kind", "features", "len_in", "len_pred", "hidden", "target", "nominal_current", "metrics"):
        assert key in meta
    assert meta["selection"] == "pca" and meta["pipeline"]["components"] is not None
    assert meta["training"]["checksum"] == data_checksum(ds.subset(split.train).segments)
    assert meta["training"]["split"]["test"] == list(split.test)
    assert np.allclose(back.pipeline.components, ckpt.pipeline.components)
    predictor = load_predictor(path, tiny_config())
    before = load_predictor(path, tiny_config())
    seg = ds.segments[0].slice(0, 30)
    a, ea = predictor.predict_energy(seg, 60)
    b, eb = before.predict_energy(seg, 60)
    assert np.array_equal(a, b) and ea == eb


def test_checkpoint_refuses_data_with_other_features(trained, tmp_path):
    _, _, ckpt = trained
    path = tmp_path / "log.csv"
    path.write_text("timestamp (s),battery_voltage (V)\n" + "".join(f"{0.1 * i:.1f},{3.9 - 1e-3 * i}\n" for i in range(80)))
    segments = load_logs([path], tiny_config()).segments
    with pytest.raises(ConfigError, match=r"features 'pca' need column\(s\) \['x', 'y', 'z'"):
        load_checkpoint(save_checkpoint(ckpt, tmp_path / "m")).check_data(segments, 0.1)


def test_checkpoint_files_that_do_not_match_are_refused(trained, tmp_path):
    _, _, ckpt = trained
    path = save_checkpoint(ckpt, tmp_path / "model")
    meta = json.loads((path / "model.json").read_text())
    meta["hidden"] = 16
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ConfigError, match="do not fit"):
        load_checkpoint(path)
    (path / "weights.pt").write_bytes(b"not weights")
    with pytest.raises(ConfigError, match="checksum differs"):
        load_checkpoint(path)
    with pytest.raises(ConfigError, match="model folder .*nothing does not exist"):
        load_checkpoint(tmp_path / "nothing")


def _edited(path, change) -> None:
    meta = json.loads((path / "model.json").read_text())
    change(meta)
    (path / "model.json").write_text(json.dumps(meta))


def test_non_finite_weights_are_refused_on_load(trained, tmp_path):
    _, _, ckpt = trained
    path = save_checkpoint(ckpt, tmp_path / "model")
    state = torch.load(path / "weights.pt", map_location="cpu", weights_only=True)
    torch.save({key: torch.full_like(value, float("nan")) for key, value in state.items()}, path / "weights.pt")
    _edited(path, lambda m: m["weights"].update(sha256=sha256_file(path / "weights.pt")))
    with pytest.raises(ConfigError, match="weights that are not finite numbers"):
        load_checkpoint(path)


@pytest.mark.parametrize("change, message", [
    (lambda m: m.update(features=[*m["features"], "current_a"]), "disagree with the"),
    (lambda m: m["pipeline"].update(features=[*m["pipeline"]["features"], "speed"]), "distinct names from"),
    (lambda m: m["pipeline"].update(mean=m["pipeline"]["mean"][:1]), "1 means"),
    (lambda m: m.update(selection="vbat"), "selection 'pca' is not the model's 'vbat'"),
    (lambda m: m["pipeline"].update(components=None), "PCA components"),
    (lambda m: m["interval"].update(half_width_v=m["interval"]["half_width_v"][:5]), "gives 5 half-widths"),
    (lambda m: m.update(period_s="fast"), "field 'period_s'"),
])
def test_metadata_that_disagrees_with_itself_or_the_weights_is_refused(trained, tmp_path, change, message):
    _, _, ckpt = trained
    path = save_checkpoint(ckpt, tmp_path / "model")
    _edited(path, change)
    with pytest.raises(ConfigError, match=message):
        read_model_folder(path)
    with pytest.raises(ConfigError, match=message):
        load_checkpoint(path)


@pytest.mark.parametrize("archive", [True, False], ids=["a torch archive", "a bare pickle"])
def test_weights_that_would_run_a_command_are_refused_and_never_run(tmp_path, archive):
    import io
    import os
    import pickle
    import shutil

    from epds.core.errors import ConfigError
    from epds.core.paths import shipped

    ran = tmp_path / "ran"

    class Exploit:
        def __reduce__(self):
            return os.system, (f"touch {ran}",)

    folder = tmp_path / "model"
    shutil.copytree(shipped("data", "models", "default"), folder)
    if archive:
        buffer = io.BytesIO()
        torch.save(Exploit(), buffer)
        (folder / "weights.pt").write_bytes(buffer.getvalue())
    else:
        (folder / "weights.pt").write_bytes(pickle.dumps(Exploit()))
    meta = json.loads((folder / "model.json").read_text())
    meta["weights"]["sha256"] = sha256_file(folder / "weights.pt")
    (folder / "model.json").write_text(json.dumps(meta))
    said = "asks to build posix.system, not tensors alone" if archive else "weights.pt is not a torch archive"
    with pytest.raises(ConfigError, match=said):
        load_checkpoint(folder)
    assert not ran.exists()

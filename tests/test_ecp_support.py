"""Shared data and settings of the energy-prediction tests (imported by the test_ecp_* files).

The tests run on the project's shipped sample dataset (real simulator output), with a
configuration shrunk so that every model trains in about a second.
"""

from __future__ import annotations

import re
from dataclasses import replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pytest

from epds.core.paths import shipped
from epds.ecp.data import DEFAULT_CONFIG, load_config, load_dataset

SAMPLE = shipped("data", "sample_dataset")

TINY = {
    ("model", "hidden"): "8", ("model", "layers"): "1", ("model", "len_in"): "10", ("model", "len_pred"): "20",
    ("train", "epochs"): "3", ("train", "patience"): "2", ("train", "max_train_windows"): "600",
    ("train", "lr"): "0.01", ("data", "train_stride"): "8", ("data", "eval_stride"): "25",
    ("report", "folds"): "2", ("report", "sweep_len_in"): "[10, 20]", ("report", "sweep_len_pred"): "[10]",
    ("report", "ci_len_pred"): "[10, 30]", ("report", "sweep_hidden"): "8", ("report", "sweep_epochs"): "1",
    ("report", "bench_drones"): "5", ("finetune", "epochs"): "2", ("finetune", "max_train_windows"): "600",
}
"""Settings of the tiny configuration: (section, key) -> TOML value."""


def tiny_config_text() -> str:
    """configs/ecp.toml with the TINY values substituted, section by section."""
    text = shipped(*DEFAULT_CONFIG).read_text()
    parts = re.split(r"(?m)^(\[[^\]]+\])\s*$", text)
    out, section = [parts[0]], None
    for piece in parts[1:]:
        if piece.startswith("["):
            section = piece.strip("[]")
            out.append(piece)
            continue
        for (sec, key), value in TINY.items():
            if sec == section:
                piece, count = re.subn(rf"(?m)^{key} = (\[[^\]]*\]|\S+)", f"{key} = {value}", piece)
                assert count == 1, f"{sec}.{key} not found once in the config"
        out.append(piece)
    return "".join(out)


@lru_cache(maxsize=1)
def _tiny_path() -> Path:
    import tempfile

    folder = Path(tempfile.mkdtemp(prefix="ecp-tests-"))
    path = folder / "ecp_tiny.toml"
    path.write_text(tiny_config_text())
    return path


def tiny_config_path() -> Path:
    return _tiny_path()


@lru_cache(maxsize=1)
def tiny_config():
    return load_config(_tiny_path())


@lru_cache(maxsize=1)
def sample_dataset():
    if not (SAMPLE / "telemetry.parquet").is_file():
        pytest.skip("data/sample_dataset is not there; build it with skysim dataset")
    return load_dataset(SAMPLE, tiny_config())


def constant_segment(vbat: np.ndarray, config, **columns):
    """A Segment from arrays sampled at the telemetry period (for hand-made cases)."""
    from epds.ecp.data import segment_from_history

    table = {"time_s": np.arange(len(vbat)) * config.data["period_s"], "vbat": np.asarray(vbat, dtype=float)}
    table.update({k: np.asarray(v) for k, v in columns.items()})
    return segment_from_history(table, ["vbat"], config)


def with_train(config, **values):
    return replace(config, train={**config.train, **values})

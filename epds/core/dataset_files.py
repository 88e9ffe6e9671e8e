"""A dataset folder as every reader sees it: the files a campaign writes, and the manifest
whose checksums each reader checks before it trusts a table.

``skysim dataset`` writes ``telemetry.parquet``, ``flights.parquet`` (and with ``--csv`` the
CSV copies) and ``manifest.json`` last, with the SHA-256 of every table. A reader asks for a
table through :func:`verified`: a manifest that is missing its checksums, or a table whose
bytes differ (truncated, edited, swapped), is refused with one line naming the file. A file
is hashed once per process while its size and time stamp stay the same.
"""

from __future__ import annotations

import os
from pathlib import Path

from epds.core.file_io import sha256_file
from epds.core.config import read_json_object
from epds.core.errors import ConfigError

TELEMETRY = "telemetry.parquet"
FLIGHTS = "flights.parquet"
MANIFEST = "manifest.json"

_checked: dict[tuple[str, int, int], str] = {}


def is_dataset(folder: str | Path) -> bool:
    """The folder holds a dataset written by ``skysim dataset`` (it has a manifest)."""
    return (Path(folder) / MANIFEST).is_file()


def read_manifest(folder: str | Path) -> dict:
    """The dataset's manifest; ConfigError if it is missing or not a JSON object."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        raise ConfigError(f"{folder} holds no {MANIFEST}; pass a folder made by `skysim dataset --out DIR` "
                          "(the shipped one is data/sample_dataset)")
    return read_json_object(path, "the dataset manifest")


def verified(folder: str | Path, name: str, manifest: dict | None = None) -> Path:
    """The path of table ``name`` in a dataset folder, once its bytes match the manifest."""
    folder = Path(folder)
    manifest = read_manifest(folder) if manifest is None else manifest
    path = folder / name
    checksums = manifest.get("checksums")
    expected = checksums.get(name) if isinstance(checksums, dict) else None
    if not isinstance(expected, str):
        raise ConfigError(f"{folder / MANIFEST} lists no checksum for {name}; the dataset is incomplete or was "
                          "edited: regenerate it with `skysim dataset`")
    if not path.is_file():
        raise ConfigError(f"{path} is missing; the dataset is incomplete: regenerate it with `skysim dataset`")
    stat = os.stat(path)
    key = (str(path.resolve()), stat.st_size, stat.st_mtime_ns)
    if _checked.get(key) != expected:
        if sha256_file(path) != expected:
            raise ConfigError(f"{path} does not match its checksum in {MANIFEST} (damaged, truncated or edited); "
                              "regenerate the dataset with `skysim dataset`")
        _checked[key] = expected
    return path


def verified_dataset(folder: str | Path) -> dict:
    """The manifest of a dataset folder once every table it lists matches its checksum and
    both of a campaign's tables are listed; ConfigError naming the first file that fails."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ConfigError(f"dataset {folder} is not a folder; give a folder written by `skysim dataset`")
    manifest = read_manifest(folder)
    checksums = manifest.get("checksums")
    listed = sorted(checksums) if isinstance(checksums, dict) else []
    for name in dict.fromkeys([TELEMETRY, FLIGHTS, *listed]):
        verified(folder, name, manifest)
    return manifest


def check_not_orphaned(folder: str | Path) -> None:
    """A folder holding a campaign's tables without their manifest is a damaged dataset, not a
    folder of logs: refuse it rather than read unverified tables."""
    folder = Path(folder)
    if (folder / FLIGHTS).is_file() and not is_dataset(folder):
        raise ConfigError(f"{folder} holds {FLIGHTS} but no {MANIFEST}: a dataset whose manifest is lost cannot "
                          "be verified; regenerate it with `skysim dataset`")

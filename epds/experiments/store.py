"""The output folder: one JSON file per finished unit of work, and the folder's identity.

A unit (one experiment family, one point, one seed) is written atomically by the process
that computed it, as soon as it finishes, so an interrupted run loses only the units in
progress; a rerun loads the finished ones and computes the rest. ``experiments-state.json``
holds the digest of the configuration and dataset the units were made with (a folder made
with other values is refused rather than mixed) and the SHA-256 of every finished unit's
file, recorded by the run once the unit is done: a unit file that does not match is refused,
one with no checksum (its run ended before recording it) is computed again.
"""

from __future__ import annotations

import time
from pathlib import Path

from epds.core.atomic import write_json
from epds.core.file_io import sha256_file
from epds.core.config import read_json_object
from epds.core.errors import ConfigError

FORMAT = "epds-experiments/1"
STATE_FILE = "experiments-state.json"
UNITS_DIR = "units"


class Store:
    """Unit records and run history under one output folder."""

    def __init__(self, out: str | Path):
        self.out = Path(out)
        self.units = self.out / UNITS_DIR
        self.state_path = self.out / STATE_FILE
        self._state: dict | None = None

    def open(self, digest: str, description: dict) -> dict:
        """Create the folder's state, or check that the existing one has the same digest."""
        if self.out.exists() and not self.out.is_dir():
            raise ConfigError(f"output {self.out} is a file; name a folder")
        state = self.read_state()
        if state is None:
            state = {"format": FORMAT, "digest": digest, "description": description, "runs": [], "units": {}}
            self._write_state(state)
            return state
        if state.get("format") != FORMAT:
            raise ConfigError(f"{self.state_path} is not an {FORMAT} state file; use another --out folder")
        if state.get("digest") != digest:
            raise ConfigError(
                f"{self.out} holds experiments made with another configuration or dataset (digest "
                f"{str(state.get('digest'))[:12]}, this run {digest[:12]}); use another --out folder, or delete "
                f"{self.state_path.name} and {UNITS_DIR}/ there to start over")
        return state

    def read_state(self) -> dict | None:
        if self._state is None and self.state_path.is_file():
            self._state = read_json_object(self.state_path, "the experiments' state")
        return self._state

    def _write_state(self, state: dict) -> None:
        write_json(self.state_path, state)
        self._state = state

    def record_run(self, run: dict) -> None:
        """Append one invocation (when, how long, how many units it computed) to the state."""
        state = self.read_state() or {}
        state.setdefault("runs", []).append(run)
        self._write_state(state)

    def confirm(self, key: str) -> None:
        """The unit ``key`` is finished: record its file's checksum in the state."""
        state = self.read_state() or {}
        state.setdefault("units", {})[key] = sha256_file(self.path(key))
        self._write_state(state)

    def path(self, key: str) -> Path:
        return self.units / f"{key}.json"

    def load(self, key: str) -> dict | None:
        """A finished unit's record, or None when it has not been recorded as finished."""
        path = self.path(key)
        expected = (self.read_state() or {}).get("units", {}).get(key)
        if expected is None or not path.is_file():
            return None
        if sha256_file(path) != expected:
            raise ConfigError(f"{path} does not match its checksum in {self.state_path.name} (edited or damaged); "
                              "delete it to compute that unit again")
        record = read_json_object(path, "a unit's record")
        return record if record.get("key") == key else None

    def save(self, key: str, record: dict) -> Path:
        return write_json(self.path(key), {**record, "key": key, "saved_unix_s": round(time.time(), 3)})


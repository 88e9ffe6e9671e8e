"""The measured segments: a generated dataset's recorded flights, grouped by direction and
normalised to an empty drone, and the cruise speed they were flown at."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from epds.core.dataset_files import FLIGHTS, MANIFEST, verified_dataset
from epds.core.errors import ConfigError
from epds.core.paths import resolve
from epds.definitions import DroneSpec


@dataclass(frozen=True)
class RecordedSegment:
    """One flown segment of the dataset; ``energy_mah`` is normalised to an empty drone."""

    flight_id: int
    segment: int
    src: str
    dst: str
    flight_s: float
    energy_mah: float
    payload_g: float
    wind: str
    outcome: str


@dataclass(frozen=True)
class Measurements:
    """The dataset's segments grouped by direction, and the speed they were flown at.

    ``by_segment`` holds the completed segments (their means are the network's estimates);
    ``crashes`` the segments that ended in a crash, which a replay serves as crashes.
    """

    source: str
    speed_mps: float
    by_segment: dict[tuple[str, str], tuple[RecordedSegment, ...]]
    crashes: dict[tuple[str, str], tuple[RecordedSegment, ...]]

    def mean_flight_s(self, key: tuple[str, str]) -> float:
        return self._means[key][0]

    def mean_energy_mah(self, key: tuple[str, str]) -> float:
        return self._means[key][1]

    @cached_property
    def _means(self) -> dict[tuple[str, str], tuple[float, float]]:
        """Each direction's mean flight time and energy, worked out once (a replay asks for
        them at every segment it serves)."""
        return {key: (float(np.mean([r.flight_s for r in records])), float(np.mean([r.energy_mah for r in records])))
                for key, records in self.by_segment.items()}


def load_measurements(dataset: str | Path, drone: DroneSpec) -> Measurements:
    """Recorded segments of a generated dataset (``flights.parquet`` + ``manifest.json``)."""
    import pyarrow.parquet as pq

    folder = resolve(dataset)
    manifest = verified_dataset(folder)
    flights = folder / FLIGHTS
    speed = _dataset_speed(folder, manifest)
    table = pq.read_table(flights).to_pylist()
    grouped: dict[tuple[str, str], list[RecordedSegment]] = {}
    crashed: dict[tuple[str, str], list[RecordedSegment]] = {}
    for row in table:
        payload = float(row["payload_g"])
        energy = float(row["energy_mah"]) / drone.payload_factor(payload)
        record = RecordedSegment(int(row["flight_id"]), int(row["segment"]), str(row["src"]),
                                 str(row["dst"]), float(row["flight_s"]), energy, payload,
                                 str(row["wind"]), str(row["outcome"]))
        if record.flight_s <= 0:
            continue
        if record.outcome == "ok" and record.energy_mah > 0:
            grouped.setdefault((record.src, record.dst), []).append(record)
        elif record.outcome != "ok":
            crashed.setdefault((record.src, record.dst), []).append(record)
    if not grouped:
        raise ConfigError(f"{flights} holds no completed segment to take energies from")

    def ordered(groups):
        return {k: tuple(sorted(v, key=lambda r: (r.flight_id, r.segment))) for k, v in sorted(groups.items())}

    return Measurements(str(folder), speed, ordered(grouped), ordered(crashed))


def _dataset_speed(folder: Path, manifest: dict) -> float:
    try:
        speed = float(manifest["config"]["speed_mps"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(
            f"{folder / MANIFEST}: cannot read the cruise speed the dataset was flown at ({exc}); "
            "regenerate the dataset with `skysim dataset`"
        ) from exc
    if not math.isfinite(speed) or speed <= 0:
        raise ConfigError(f"{folder / MANIFEST}: speed_mps {speed} is not a speed")
    return speed

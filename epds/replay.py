"""The replay backend: segments served from a generated dataset, the paper's method.

Each segment is one recorded flight of the same direction (or, where that direction was
never flown, of the most similar recorded one, scaled by the distance ratio; see
:mod:`epds.network`), chosen deterministically from the seed, the drone and the leg number.
A drone's pad recharges it in time proportional to the energy it put back
(:meth:`epds.definitions.DroneSpec.recharge_s`).
"""

from __future__ import annotations

import heapq
import itertools
import math
from dataclasses import dataclass

import numpy as np

from epds.backend import IN_FLIGHT_PHASES, FlightEvent
from epds.core.dataset_files import TELEMETRY, verified
from epds.core.errors import SkywayError
from epds.core.events import EventKind, Outcome
from epds.core.paths import resolve
from epds.core.telemetry import TELEMETRY_PERIOD_S, read_table
from epds.core.units import charge_mah, steady_current_a
from epds.network import RecordedSegment, SkywayNetwork


@dataclass
class _Flight:
    record: RecordedSegment
    src: str
    dst: str
    payload_g: float
    depart_s: float
    flight_s: float
    energy_mah: float
    served: dict[str, np.ndarray] | None = None


class ReplayBackend:
    """Flights replayed from the dataset the network was built from.

    For a segment ``u -> v`` at speed V with payload P, one recorded flight of the direction
    the segment's energy comes from (``draw_from`` in the network) is picked by
    ``numpy.random.default_rng([seed, drone, leg])``. Its flight time and energy are scaled
    by the network's estimate for ``u -> v`` over the mean of that recorded direction, so the
    recorded spread (wind, cell) is kept around the estimate; at the dataset's speed on a
    flown cbd7 direction the scale is 1 and the recorded values are served unchanged. The
    telemetry is the recorded in-flight rows stretched to the new duration, current scaled so
    that it integrates to the served energy. A recorded crash is served as a crash.
    """

    name = "replay"
    period_s = TELEMETRY_PERIOD_S
    holds_over_destination = False

    def __init__(self, network: SkywayNetwork, *, speed_mps: float, seed: int):
        self.network = network
        self.speed_mps = float(speed_mps)
        self.seed = int(seed)
        self.clock_s = 0.0
        self._flights: dict[int, _Flight] = {}
        self._legs: dict[int, int] = {}
        self._ends: list[tuple[float, int, int, EventKind]] = []
        self._order = itertools.count()
        self._finished: dict[int, _Flight] = {}
        self._rows: dict[tuple[int, int], np.ndarray] | None = None
        self._table: dict[str, np.ndarray] | None = None

    def candidates(self, src: str, dst: str) -> tuple[RecordedSegment, ...]:
        """Recorded flights a segment ``src -> dst`` is replayed from, in a fixed order."""
        key = self.network.segment(src, dst)["draw_from"]
        measurements = self.network.measurements
        return measurements.by_segment[key] + measurements.crashes.get(key, ())

    def start_segment(self, drone_id: int, src: str, dst: str, payload_g: float, depart_s: float) -> None:
        if drone_id in self._flights:
            raise SkywayError(f"drone {drone_id} is already flying; wait for its landing before the next segment")
        if depart_s < self.clock_s - 1e-9:
            raise SkywayError(f"drone {drone_id} cannot depart at {depart_s:.3f} s, the replay is at {self.clock_s:.3f} s")
        leg = self._legs.get(drone_id, 0)
        self._legs[drone_id] = leg + 1
        flight = self._draw(drone_id, leg, src, dst, payload_g, depart_s)
        self._flights[drone_id] = flight
        self._push(depart_s + flight.flight_s, drone_id, EventKind.LANDED)

    def foresee(self, drone_id: int, src: str, dst: str, payload_g: float,
                leg: int | None = None) -> tuple[float, float]:
        """(flight time, energy) of the segment the drone will fly next, before it is flown:
        what the ``oracle`` regime knows when it plans (a replay knows its flights in advance).
        ``leg`` asks for the drone's ``leg``-th segment (0: its first) instead of its next."""
        flight = self._foreseen(drone_id, src, dst, payload_g, leg)
        return flight.flight_s, flight.energy_mah

    def foresee_crash(self, drone_id: int, src: str, dst: str, payload_g: float, leg: int | None = None) -> bool:
        """Whether that segment replays a recorded crash (it is then served as one)."""
        return self._foreseen(drone_id, src, dst, payload_g, leg).record.outcome != Outcome.OK

    def _foreseen(self, drone_id: int, src: str, dst: str, payload_g: float, leg: int | None) -> _Flight:
        return self._draw(drone_id, self._legs.get(drone_id, 0) if leg is None else leg, src, dst, payload_g, 0.0)

    def _draw(self, drone_id: int, leg: int, src: str, dst: str, payload_g: float, depart_s: float) -> _Flight:
        """The recorded flight that serves the drone's ``leg``-th segment, scaled to the network."""
        options = self.candidates(src, dst)
        record = options[int(np.random.default_rng([self.seed, drone_id, leg]).integers(len(options)))]
        key = self.network.segment(src, dst)["draw_from"]
        measurements = self.network.measurements
        time_scale = self.network.flight_s(src, dst, self.speed_mps) / measurements.mean_flight_s(key)
        energy_scale = self.network.energy_mah(src, dst, self.speed_mps, payload_g) / measurements.mean_energy_mah(key)
        return _Flight(record, src, dst, payload_g, depart_s, record.flight_s * time_scale,
                       record.energy_mah * energy_scale)

    def _push(self, time_s: float, drone_id: int, kind: EventKind) -> None:
        heapq.heappush(self._ends, (time_s, drone_id, next(self._order), kind))

    def advance(self, until_s: float) -> FlightEvent | None:
        if self._ends and self._ends[0][0] <= until_s:
            end, drone_id, _, kind = heapq.heappop(self._ends)
            self.clock_s = max(self.clock_s, end)
            if kind == EventKind.CHARGED:
                node = self._finished[drone_id].dst
                return FlightEvent(EventKind.CHARGED, drone_id, end, node, node, 0.0, 0.0, "recharged")
            flight = self._flights.pop(drone_id)
            self._finished[drone_id] = flight
            landed = flight.record.outcome == Outcome.OK
            detail = f"replayed flight {flight.record.flight_id} segment {flight.record.segment} " \
                     f"({flight.record.src}-{flight.record.dst}, wind {flight.record.wind})"
            return FlightEvent(EventKind.LANDED if landed else EventKind.CRASHED, drone_id, end, flight.src, flight.dst,
                               flight.flight_s, flight.energy_mah, detail,
                               outcome=None if landed else Outcome(flight.record.outcome))
        if math.isfinite(until_s):
            self.clock_s = max(self.clock_s, until_s)
        return None

    def in_flight(self) -> int:
        return len(self._flights)

    def departure_s(self, drone_id: int) -> float | None:
        return self._current(drone_id).depart_s

    def land(self, drone_id: int, pad: int, now_s: float) -> None:
        raise SkywayError("the replay lands drones itself; land() is for backends that hold over the destination")

    def recharge_s(self, drone_id: int, energy_mah: float) -> float:
        return self.network.drone.recharge_s(energy_mah)

    def charge(self, drone_id: int, energy_mah: float, now_s: float) -> float:
        """The recharge takes time in proportion to the charge put back; ``charged`` follows."""
        stay = self.network.drone.recharge_s(energy_mah)
        self._push(now_s + stay, drone_id, EventKind.CHARGED)
        return stay

    def leave_pad(self, drone_id: int, now_s: float, final: bool) -> None:
        """Nothing to do: a replayed drone occupies no pad."""

    def abort(self, drone_id: int, now_s: float) -> None:
        """Nothing to do: a replayed drone given up simply flies no more segments."""

    def segment_energy_mah(self, drone_id: int) -> float:
        """Energy the drone's current segment will have drawn at its landing (a recorded value)."""
        return self._current(drone_id).energy_mah

    def hover_energy_mah(self, drone_id: int, seconds: float) -> float:
        return self.network.drone.hover_energy_mah(self._current(drone_id).payload_g, seconds)

    def telemetry(self, drone_id: int) -> dict[str, np.ndarray]:
        flight = self._current(drone_id)
        if flight.served is None:
            flight.served = self._serve(drone_id, flight)
        elapsed_ms = (self.clock_s - flight.depart_s) * 1000.0
        seen = flight.served["time_ms"] - round(flight.depart_s * 1000.0) <= elapsed_ms + 1e-6
        return {name: column[seen] for name, column in flight.served.items()}

    def _current(self, drone_id: int) -> _Flight:
        flight = self._flights.get(drone_id) or self._finished.get(drone_id)
        if flight is None:
            raise SkywayError(f"drone {drone_id} has flown no segment in this replay")
        return flight

    def _serve(self, drone_id: int, flight: _Flight) -> dict[str, np.ndarray]:
        rows = self._segment_rows().get((flight.record.flight_id, flight.record.segment))
        if rows is None or len(rows) == 0:
            raise SkywayError(f"{self.network.measurements.source}: telemetry of flight {flight.record.flight_id} "
                              f"segment {flight.record.segment} is missing; regenerate the dataset")
        samples = max(1, round(flight.flight_s / self.period_s))
        pick = rows[np.minimum((np.arange(samples) * len(rows)) // samples, len(rows) - 1)]
        table = {name: column[pick].copy() for name, column in self._table.items()}
        recorded_mah = charge_mah(self._table["current_a"][rows], self.period_s)
        served_mah = charge_mah(table["current_a"], self.period_s)
        if served_mah > 0:
            table["current_a"] = table["current_a"] * (flight.energy_mah / served_mah)
        elif recorded_mah > 0:
            table["current_a"] = np.full(samples, steady_current_a(flight.energy_mah, samples * self.period_s))
        start_ms = round(flight.depart_s * 1000.0)
        table["time_ms"] = start_ms + np.arange(samples, dtype=np.int64) * round(self.period_s * 1000)
        table["drone_id"] = np.full(samples, drone_id, dtype=np.int32)
        table["payload_g"] = np.full(samples, flight.payload_g)
        return table

    def _segment_rows(self) -> dict[tuple[int, int], np.ndarray]:
        if self._rows is None:
            table = read_table(verified(resolve(self.network.measurements.source), TELEMETRY))
            flying = np.isin(table["phase"].astype(str), IN_FLIGHT_PHASES)
            order = np.lexsort((table["time_ms"], table["segment"], table["flight_id"]))
            order = order[flying[order]]
            keys = np.stack([table["flight_id"][order], table["segment"][order]], axis=1)
            rows: dict[tuple[int, int], np.ndarray] = {}
            if len(order):
                change = np.flatnonzero(np.any(np.diff(keys, axis=0) != 0, axis=1)) + 1
                for chunk in np.split(np.arange(len(order)), change):
                    rows[(int(keys[chunk[0], 0]), int(keys[chunk[0], 1]))] = order[chunk]
            self._table = table
            self._rows = rows
        return self._rows

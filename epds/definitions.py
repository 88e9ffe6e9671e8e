"""The paper's definitions as small immutable values: ER, EPDS, ECS, RSC, Node, and the drone.

- :class:`ER` (Definition 2) is a delivery request <S, D, P> with the time it is released.
- :class:`EPDS` (Definition 1) is one flown segment with its take-off, flight and landing times.
- :class:`ECS` (Definition 3) chains the EPDSs of one request along its path.
- :class:`RSC` (Definition 4) names a station that several requests' paths share.
- :class:`Node` (Definition 5) is a rooftop station: its status is one timeline of intervals per
  charging pad, each ``recharging`` (the drone has landed; the times are real) or
  ``pred_recharging`` (reserved from the plan or the energy prediction; the end is ``None``
  while the recharge time is not known yet).
- :class:`DroneSpec` holds the QoS attributes every EPDS shares: battery, recharge, payload.

Values never change in place: reserving or updating a pad returns a new :class:`Node`, so a
timeline seen by one part of the scheduler cannot be altered behind its back.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace

from epds.core.charging import ChargingSettings
from epds.core.errors import SkywayError
from epds.core.units import MAH_PER_AMP_SECOND

RECHARGING = "recharging"
PRED_RECHARGING = "pred_recharging"
STATUSES = (RECHARGING, PRED_RECHARGING)

FREE_SINCE_START = -math.inf
"""Availability of a pad that has never been reserved."""

class ReservationError(SkywayError):
    """A reservation would overlap another on the same pad, or names no reservation."""


class PayloadError(SkywayError):
    """A request's package is heavier than the drone can lift."""


@dataclass(frozen=True)
class DroneSpec:
    """Battery, recharge and lift of the delivery drone (the EPDS QoS attributes).

    A recharge takes time in proportion to the charge it puts back, at the constant current
    the pads' charger gives a drone drawing ``on_pad_load_a`` (``assets/charging.toml``,
    :meth:`epds.core.charging.ChargingSettings.recharge_rate_mah_per_s`): a drone that left
    its last pad full tops up within the charger's constant-current phase. This is the
    planner's estimate and the replay's recharge; in physics the pad's charger decides
    (:meth:`epds.backend.FlightBackend.charge`).
    Current grows linearly with the mass carried (``current_offset_a + current_per_g_a * m``),
    so a payload multiplies a segment's energy by :meth:`payload_factor`.
    """

    capacity_mah: float
    charging: ChargingSettings
    on_pad_load_a: float
    airframe_mass_g: float
    max_payload_g: float
    current_per_g_a: float
    current_offset_a: float

    @property
    def recharge_rate_mah_per_s(self) -> float:
        return self.charging.recharge_rate_mah_per_s(self.on_pad_load_a)

    @property
    def full_charge_s(self) -> float:
        """T_c of the paper: a whole 0 % to 100 % charge at the recharge rate."""
        return self.capacity_mah / self.recharge_rate_mah_per_s

    def recharge_s(self, energy_mah: float) -> float:
        """Time to put ``energy_mah`` back on a pad (the battery is refilled completely)."""
        return max(energy_mah, 0.0) / self.recharge_rate_mah_per_s

    def current_a(self, payload_g: float) -> float:
        """Hover current with ``payload_g`` on board."""
        return self.current_offset_a + self.current_per_g_a * (self.airframe_mass_g + payload_g)

    def payload_factor(self, payload_g: float) -> float:
        """Energy of a segment with ``payload_g`` relative to the same segment flown empty."""
        return self.current_a(payload_g) / self.current_a(0.0)

    def hover_energy_mah(self, payload_g: float, seconds: float) -> float:
        return self.current_a(payload_g) * max(seconds, 0.0) * MAH_PER_AMP_SECOND

    def check_payload(self, payload_g: float) -> None:
        if not math.isfinite(payload_g) or payload_g < 0:
            raise PayloadError(f"payload {payload_g!r} g is not a mass; give 0 g or more")
        if payload_g > self.max_payload_g:
            raise PayloadError(
                f"payload {payload_g:g} g is over the drone's maximum of {self.max_payload_g:g} g; "
                "split the package or use a larger drone"
            )


@dataclass(frozen=True)
class ER:
    """Definition 2: a request to carry ``payload_g`` from ``source`` to ``destination``.

    ``drone`` names the drone that serves it when drones serve several requests in turn (a day
    of operation, :mod:`epds.simulation.requests`); None gives the request a drone of its own."""

    id: int
    source: str
    destination: str
    payload_g: float
    release_s: float = 0.0
    drone: int | None = None


@dataclass(frozen=True)
class EPDS:
    """Definition 1: one segment of a delivery, source to destination, with its times.

    ``vbat`` holds the battery voltages observed on the segment (empty while planned).
    """

    id: str
    source: str
    destination: str
    takeoff_s: float
    flight_s: float
    landing_s: float
    energy_mah: float
    vbat: tuple[float, ...] = ()

    @property
    def total_s(self) -> float:
        """T_t = T_des - T_src."""
        return self.landing_s - self.takeoff_s


@dataclass(frozen=True)
class ECS:
    """Definition 3: the EPDSs that together serve one request along ``path``."""

    id: int
    services: tuple[EPDS, ...]
    path: tuple[str, ...]
    request: ER

    @property
    def stations(self) -> tuple[str, ...]:
        """Intermediate nodes, where the drone recharges."""
        return self.path[1:-1]


@dataclass(frozen=True)
class RSC:
    """Definition 4: requests whose paths share ``node``, with the predictions behind them."""

    node: str
    requests: tuple[ER, ...]
    predictions: tuple[float | None, ...]
    full_charge_s: float


def detect_congestion(compositions: Iterable[ECS], full_charge_s: float) -> tuple[RSC, ...]:
    """Every station that two or more compositions recharge at, with their planned energies."""
    users: dict[str, list[tuple[ER, float | None]]] = {}
    for ecs in compositions:
        for index, station in enumerate(ecs.stations):
            energy = ecs.services[index].energy_mah if index < len(ecs.services) else None
            users.setdefault(station, []).append((ecs.request, energy))
    return tuple(
        RSC(node, tuple(r for r, _ in entries), tuple(e for _, e in entries), full_charge_s)
        for node, entries in sorted(users.items())
        if len(entries) > 1
    )


@dataclass(frozen=True)
class Interval:
    """One drone's stay on a pad: ``[start_s, end_s)``; ``end_s is None`` while unknown."""

    drone: int
    start_s: float
    end_s: float | None
    status: str

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ReservationError(f"status '{self.status}' is unknown; use one of {list(STATUSES)}")
        if self.end_s is not None and self.end_s < self.start_s:
            raise ReservationError(
                f"interval of drone {self.drone} ends at {self.end_s:.3f} s before it starts at "
                f"{self.start_s:.3f} s"
            )

    def covers(self, time_s: float) -> bool:
        return self.start_s <= time_s and (self.end_s is None or time_s < self.end_s)


_KEEP = object()


@dataclass(frozen=True)
class Node:
    """Definition 5: a station <id, status, neighbours>; ``status`` has one timeline per pad.

    Each pad's timeline is ordered and free of overlaps, so the pads in use at any instant
    never exceed ``pad_count``; a stay of unknown end can only be the last of its pad. Starts
    and ends therefore rise along a timeline, each step back at most ``OVERLAP_S`` (the
    tolerance of rounded times), which lets a long timeline be searched by bisection.
    """

    id: str
    pad_count: int
    neighbours: tuple[str, ...] = ()
    status: tuple[tuple[Interval, ...], ...] = ()

    def __post_init__(self) -> None:
        if self.pad_count < 1:
            raise ReservationError(f"node {self.id} has {self.pad_count} pads; a station needs one or more")
        if not self.status:
            object.__setattr__(self, "status", tuple(() for _ in range(self.pad_count)))
        elif len(self.status) != self.pad_count:
            raise ReservationError(f"node {self.id}: {len(self.status)} timelines for {self.pad_count} pads")

    def pad_free_from(self, pad: int) -> float | None:
        """When ``pad`` is free after its last reservation; None while that end is unknown."""
        timeline = self.status[pad]
        return timeline[-1].end_s if timeline else FREE_SINCE_START

    def available_s(self) -> float | None:
        """T_Available: the earliest time some pad is free after all its reservations."""
        first = self.first_free_pad()
        return None if first is None else first[1]

    def first_free_pad(self) -> tuple[int, float] | None:
        """(pad, time) of T_Available: the pad free soonest after all its reservations (the
        lowest-numbered of a tie); None while every pad is held for an unknown time."""
        return soonest_free(self.free_after_all())

    def free_after_all(self) -> list[float | None]:
        """Each pad's time free after all its reservations (None while that end is unknown)."""
        return [self.pad_free_from(pad) for pad in range(self.pad_count)]

    def appended(self, stays: Sequence[tuple[int, Interval]]) -> Node:
        """A new node with each ``(pad, interval)`` of ``stays`` last on its pad, in order: the
        stays granted one after the other on the pad free first, built as one node. Each must
        start once its pad is free after all it holds by then."""
        timelines = [list(timeline) for timeline in self.status]
        for pad, interval in stays:
            timeline = timelines[pad]
            if timeline and (timeline[-1].end_s is None or timeline[-1].end_s > interval.start_s + OVERLAP_S):
                raise ReservationError(f"node {self.id}: drone {interval.drone} cannot start at "
                                       f"{interval.start_s:.3f} s, pad {pad} is held until "
                                       f"{timeline[-1].end_s if timeline[-1].end_s is not None else 'an unknown time'}")
            timeline.append(interval)
        return Node(self.id, self.pad_count, self.neighbours, tuple(map(tuple, timelines)))

    def earliest_slot(self, after_s: float, duration_s: float, also: Node | None = None) -> tuple[int, float]:
        """(pad, start) of the earliest stay of ``duration_s`` starting at or after ``after_s``.

        Gaps between reservations are used when the stay fits; an interval of unknown end
        blocks the rest of its pad. ``also``: a second set of timelines of the same pads
        (stays promised but not yet reserved, :mod:`epds.planning.pad_promised`) the stay
        must fit around too.
        """
        best: tuple[float, int] | None = None
        on_pad = self.earliest_on_pad
        for pad in range(self.pad_count):
            start = on_pad(pad, after_s, duration_s)
            while also is not None and math.isfinite(start):
                around = also.earliest_on_pad(pad, start, duration_s)
                if around == start:
                    break
                start = on_pad(pad, around, duration_s)
            if best is None or start < best[0]:
                best = (start, pad)
                if start <= after_s:
                    break
        if best is None or math.isinf(best[0]):
            raise ReservationError(f"node {self.id}: every pad is held for an unknown time")
        return best[1], best[0]

    def earliest_on_pad(self, pad: int, after_s: float, duration_s: float) -> float:
        """The start of the earliest stay of ``duration_s`` on ``pad`` at or after ``after_s``
        (infinite when a stay of unknown end blocks it): the rule of :meth:`earliest_slot`."""
        timeline = self.status[pad]
        if not timeline:
            return after_s
        last_end = timeline[-1].end_s
        if last_end is not None and last_end + (len(timeline) + 1) * OVERLAP_S <= after_s:
            return after_s
        start = after_s
        for index in range(_first_ending_after(timeline, after_s) if len(timeline) > _BISECT_FROM else 0,
                           len(timeline)):
            interval = timeline[index]
            begin, end = interval.start_s, interval.end_s
            if end is None:
                if start + duration_s > begin:
                    start = math.inf
                break
            if start + duration_s <= begin and (duration_s > 0 or start < begin or end > begin):
                break
            if end > start:
                start = end
        return start

    def reserve(self, drone: int, start_s: float, end_s: float | None = None,
                status: str = PRED_RECHARGING, pad: int | None = None, *, fresh: bool = False) -> tuple[Node, int]:
        """A new node with ``drone`` holding a pad over ``[start_s, end_s)``, and that pad.

        ``fresh``: the caller knows the drone holds nothing here yet (a request's path visits a
        node once), which spares the search of a long timeline for it."""
        if not fresh and self.find(drone) is not None:
            raise ReservationError(f"drone {drone} already holds a reservation at node {self.id}")
        pads = [pad] if pad is not None else list(range(self.pad_count))
        interval = Interval(drone, start_s, end_s, status)
        for candidate in pads:
            timeline = self.status[candidate]
            slot = _insertion_index(timeline, interval)
            if slot is not None:
                updated = timeline[:slot] + (interval,) + timeline[slot:]
                return self._with_timeline(candidate, updated), candidate
        raise ReservationError(
            f"node {self.id}: no pad is free for drone {drone} from {start_s:.3f} s"
            + ("" if end_s is None else f" to {end_s:.3f} s")
            + "; reserve from the node's available time instead"
        )

    def update(self, drone: int, *, start_s: float | None = None, end_s=_KEEP,
               status: str | None = None) -> tuple[Node, tuple[int, ...]]:
        """A new node with ``drone``'s interval changed, and the drones pushed later by it.

        A stay that now ends later pushes the stays after it on the same pad back by the
        overlap (a late arrival delays those after it); their lengths are kept.
        """
        found = self.find(drone)
        if found is None:
            raise ReservationError(f"drone {drone} holds no reservation at node {self.id}")
        pad, index = found
        timeline = list(self.status[pad])
        old = timeline[index]
        new_start = old.start_s if start_s is None else start_s
        new_end = old.end_s if end_s is _KEEP else end_s
        if new_end is None and index < len(timeline) - 1:
            raise ReservationError(f"node {self.id}: drone {drone}'s stay on pad {pad} cannot end at an unknown "
                                   "time while other stays follow it; give its end")
        timeline[index] = Interval(drone, new_start, new_end, status or old.status)
        pushed = []
        for later in range(index + 1, len(timeline)):
            previous_end = timeline[later - 1].end_s
            current = timeline[later]
            if previous_end is None or previous_end <= current.start_s:
                break
            delay = previous_end - current.start_s
            shifted_end = None if current.end_s is None else current.end_s + delay
            timeline[later] = replace(current, start_s=previous_end, end_s=shifted_end)
            pushed.append(current.drone)
        if index > 0:
            previous_end = timeline[index - 1].end_s
            if previous_end is None or previous_end > new_start + OVERLAP_S:
                raise ReservationError(
                    f"node {self.id}: drone {drone} cannot start at {new_start:.3f} s, pad {pad} is "
                    f"held until {previous_end if previous_end is not None else 'an unknown time'}"
                )
        return self._with_timeline(pad, tuple(timeline)), tuple(pushed)

    def ending_last(self, pad: int, end_s: float) -> Node:
        """A new node whose last stay on ``pad`` ends at ``end_s`` (nothing follows it to push)."""
        timeline = self.status[pad]
        last = timeline[-1]
        if end_s < last.start_s:
            raise ReservationError(f"node {self.id}: the last stay on pad {pad} starts at {last.start_s:.3f} s, "
                                   f"it cannot end at {end_s:.3f} s")
        return self._with_timeline(pad, timeline[:-1] + (replace(last, end_s=end_s),))

    def release(self, drone: int) -> Node:
        """A new node without ``drone``'s reservation (a cancelled or crashed flight)."""
        found = self.find(drone)
        if found is None:
            raise ReservationError(f"drone {drone} holds no reservation at node {self.id}")
        pad, index = found
        timeline = self.status[pad]
        return self._with_timeline(pad, timeline[:index] + timeline[index + 1:])

    def find(self, drone: int) -> tuple[int, int] | None:
        """(pad, position in its timeline) of ``drone``'s reservation, or None."""
        for pad, timeline in enumerate(self.status):
            for index, interval in enumerate(timeline):
                if interval.drone == drone:
                    return pad, index
        return None

    def interval(self, drone: int) -> Interval:
        found = self.find(drone)
        if found is None:
            raise ReservationError(f"drone {drone} holds no reservation at node {self.id}")
        return self.status[found[0]][found[1]]

    def previous(self, drone: int) -> Interval | None:
        """The stay just before ``drone``'s on the same pad."""
        found = self.find(drone)
        if found is None:
            raise ReservationError(f"drone {drone} holds no reservation at node {self.id}")
        pad, index = found
        return self.status[pad][index - 1] if index > 0 else None

    def occupancy(self, time_s: float) -> int:
        """Pads held at ``time_s``."""
        return sum(1 for timeline in self.status for interval in timeline if interval.covers(time_s))

    def _with_timeline(self, pad: int, timeline: tuple[Interval, ...]) -> Node:
        status = self.status[:pad] + (timeline,) + self.status[pad + 1:]
        return Node(self.id, self.pad_count, self.neighbours, status)


def soonest_free(free_s: Sequence[float | None]) -> tuple[int, float] | None:
    """(pad, time) of the pad free soonest among pads free from ``free_s`` (None: an unknown
    end), the lowest-numbered of a tie; None when no pad's time is known."""
    best = None
    for pad, free in enumerate(free_s):
        if free is not None and (best is None or free < best[1]):
            best = (pad, free)
    return best


OVERLAP_S = 1e-9
"""Two times this close count as one: a landing computed as take-off plus flight can fall one
rounding step before the end of a zero-length stay it follows."""
_BISECT_FROM = 16
"""Timelines up to this long are scanned; longer ones bisected first (a day of operation)."""


def _first_ending_after(timeline: tuple[Interval, ...], time_s: float) -> int:
    """An index before which every stay has ended by ``time_s`` (0 for a short timeline).

    Bisection on the ends of the known-end stays; the target is lowered by the most the ends can
    step back along the timeline (``OVERLAP_S`` per stay), so every stay it skips ends by
    ``time_s`` even where the ends are not quite in order."""
    known = len(timeline) - (1 if timeline and timeline[-1].end_s is None else 0)
    if known <= _BISECT_FROM:
        return 0
    return bisect.bisect_right(timeline, time_s - (known + 1) * OVERLAP_S, hi=known, key=_end_s)


def _end_s(interval: Interval) -> float:
    return interval.end_s


def _start_s(interval: Interval) -> float:
    return interval.start_s


def _insertion_index(timeline: tuple[Interval, ...], interval: Interval) -> int | None:
    """Where ``interval`` fits in ``timeline`` without overlapping anything, or None."""
    if not timeline:
        return 0
    last = timeline[-1]
    if interval.start_s > last.start_s + (len(timeline) + 1) * OVERLAP_S:
        # Every stay starts before it (starts step back at most OVERLAP_S each): it goes last,
        # where the last stay has ended by its start.
        if last.end_s is None or last.end_s > interval.start_s + OVERLAP_S:
            return None
        return len(timeline)
    end = math.inf if interval.end_s is None else interval.end_s

    def comes_before(other: Interval) -> bool:
        other_end = math.inf if other.end_s is None else other.end_s
        if abs(other.start_s - interval.start_s) <= OVERLAP_S:
            return other_end <= end + OVERLAP_S
        return other.start_s < interval.start_s

    low, high = 0, len(timeline)
    if len(timeline) > _BISECT_FROM:
        drift = (len(timeline) + 1) * OVERLAP_S
        low = bisect.bisect_left(timeline, interval.start_s - OVERLAP_S - drift, key=_start_s)
        high = bisect.bisect_right(timeline, interval.start_s + OVERLAP_S + drift, lo=low, key=_start_s)
    index = low + sum(1 for other in timeline[low:high] if comes_before(other))
    if index > 0:
        before = timeline[index - 1]
        if before.end_s is None or before.end_s > interval.start_s + OVERLAP_S:
            return None
    if index < len(timeline) and (interval.end_s is None or interval.end_s > timeline[index].start_s + OVERLAP_S):
        return None
    return index

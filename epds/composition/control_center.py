"""The control center: pad reservations and take-off times as the schedule executes.

A drone asks for a pad at its next node when it is ready to leave its source, or when it
lands at a station (its priority is that arrival time: FCFS). Requests for one node are
granted strictly in priority order, each at take-off = the node's available time - flight
time (Algorithm 2, line 9), but never before the drone is ready. A pad's availability is
known only as far as the stays of the drones holding it are known, and when a stay becomes
known is the approach's information regime (:class:`~epds.composition.approaches.Regime`):

- ``pad-free``: when the occupant's charge has ended and it has left the pad;
- ``landing-report``: when the occupant lands and reports its battery;
- ``predicted`` (EPDS): after ``prediction_share`` of the occupant's segment the energy
  prediction gives its arrival energy, hence its recharge time; the pad is reserved
  ``pred_recharging`` up to then, and the drones waiting for it get their take-off times
  ahead of time;
- ``oracle``: when the occupant's own request is granted: its flight time and recharge are
  given with the request (``stay_s``), exactly.

Fallbacks (paper, before "Experimental Setup"): a drone arriving before its pad is free
hovers and pays the energy; a stay that runs late pushes back the stays after it on the pad
(grounded drones take off later, airborne ones hover); a failed prediction (``None``, an
error, or a non-finite value) leaves that segment to the landing report. A stay ends
when the pad's charger reports the drone charged (:meth:`ControlCenter.charged`). A
recharged drone that must wait for its next take-off leaves the pad (the pads are for
recharging: a node's status holds only recharging intervals), so waiting never holds a pad
and no two drones can wait on each other's pads.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

from epds.composition.approaches import Regime
from epds.definitions import PRED_RECHARGING, RECHARGING, Interval, Node
from epds.network import SkywayNetwork

PRUNE_ABOVE = 8
"""A pad's timeline longer than this has its ended stays archived (:meth:`ControlCenter._prune`)."""
PRUNE_MARGIN_S = 1.0
"""Only stays that ended at least this long ago are archived: far beyond any rounding of times."""


@dataclass(frozen=True)
class Grant:
    """A pad granted at ``node``: the log that shows FCFS order."""

    node: str
    drone: int
    priority_s: float
    rank: int
    granted_s: float
    pad: int
    takeoff_s: float


@dataclass
class _Request:
    drone: int
    node: str
    ready_s: float
    priority_s: float
    rank: int
    flight_s: float
    stay_s: float | None = None

    @property
    def order(self) -> tuple[float, int, int]:
        return self.priority_s, self.rank, self.drone


@dataclass
class _Booking:
    request: _Request
    takeoff_s: float
    airborne: bool = False


@dataclass
class Changes:
    """Take-off times set or moved (drone -> time) and the nodes whose timelines changed."""

    takeoffs: dict[int, float] = field(default_factory=dict)
    nodes: set[str] = field(default_factory=set)

    def merge(self, other: Changes) -> Changes:
        self.takeoffs.update(other.takeoffs)
        self.nodes |= other.nodes
        return self


class ControlCenter:
    """Pad reservations and take-off times as flights start, are predicted and land."""

    def __init__(self, network: SkywayNetwork, regime: Regime = Regime.LANDING_REPORT):
        self.network = network
        self.regime = regime
        self.nodes: dict[str, Node] = {n: Node(n, network.pad_count(n), network.neighbours(n))
                                       for n in network.nodes}
        self.pending: dict[str, list[_Request]] = {}
        self.bookings: dict[int, _Booking] = {}
        self.grants: list[Grant] = []
        self.cpu_s = 0.0
        self.archive: dict[str, list[list[Interval]]] = {}
        """Stays over and done with, taken off the live timelines (:meth:`_prune`)."""

    def request(self, drone: int, node: str, *, ready_s: float, priority_s: float, rank: int, flight_s: float,
                now_s: float, stay_s: float | None = None) -> Changes:
        """Ask for a pad at ``node`` for a drone ready to leave at ``ready_s``.

        ``stay_s``, the stay the drone will make there, is known with the request only to the
        ``oracle`` regime (``flight_s`` is then the flight's true duration).
        """
        if (stay_s is not None) != (self.regime is Regime.ORACLE):
            raise ValueError(f"a stay is given with a request in the oracle regime only, not in {self.regime}")
        started = time.perf_counter()
        queue = self.pending.setdefault(node, [])
        queue.append(_Request(drone, node, ready_s, priority_s, rank, flight_s, stay_s))
        queue.sort(key=lambda r: r.order)
        changes = self._serve(node, now_s)
        self.cpu_s += time.perf_counter() - started
        return changes

    def took_off(self, drone: int) -> None:
        """The take-off time of the drone's booking is now fixed."""
        self.bookings[drone].airborne = True

    def booking_takeoff_s(self, drone: int) -> float | None:
        booking = self.bookings.get(drone)
        return None if booking is None else booking.takeoff_s

    def predicted(self, drone: int, recharge_s: float, now_s: float, landing_s: float | None = None) -> Changes:
        """The energy prediction of an airborne drone gives its stay: reserve it ahead of time.

        ``landing_s``, when the drone took off later than granted, moves the stay's start to
        the landing that take-off gives (never earlier than the granted one).
        """
        started = time.perf_counter()
        node = self.bookings[drone].request.node
        interval = self.nodes[node].interval(drone)
        start = interval.start_s if landing_s is None else max(interval.start_s, landing_s)
        self.nodes[node], _ = self.nodes[node].update(drone, start_s=start, end_s=start + recharge_s,
                                                      status=PRED_RECHARGING)
        changes = self._settle(node, now_s)
        self.cpu_s += time.perf_counter() - started
        return changes

    def can_land(self, drone: int, node: str, now_s: float) -> bool:
        """The drone is first on its pad: every stay before it has ended."""
        previous = self.nodes[node].previous(drone)
        return previous is None or (previous.status == RECHARGING and previous.end_s is not None
                                    and previous.end_s <= now_s + 1e-9)

    def landed(self, drone: int, node: str, now_s: float, recharge_s: float) -> Changes:
        """The drone touched down: its stay is now known exactly, except to ``pad-free``,
        which learns it only when the charge ends (:meth:`charged`)."""
        started = time.perf_counter()
        self.bookings.pop(drone, None)
        end = None if self.regime is Regime.PAD_FREE and recharge_s > 0 else now_s + recharge_s
        self.nodes[node], _ = self.nodes[node].update(drone, start_s=now_s, end_s=end, status=RECHARGING)
        changes = self._settle(node, now_s)
        self.cpu_s += time.perf_counter() - started
        return changes

    def charged(self, drone: int, node: str, now_s: float) -> Changes:
        """The drone's charge ended now (its pad's charger says so): its stay ends now."""
        started = time.perf_counter()
        self.nodes[node], _ = self.nodes[node].update(drone, end_s=now_s)
        changes = self._settle(node, now_s)
        self.cpu_s += time.perf_counter() - started
        return changes

    def cancel(self, drone: int, now_s: float) -> Changes:
        """Forget a drone that crashed or gave up: its request or reservation goes."""
        started = time.perf_counter()
        changes = Changes()
        for node, queue in self.pending.items():
            if any(r.drone == drone for r in queue):
                self.pending[node] = [r for r in queue if r.drone != drone]
        booking = self.bookings.pop(drone, None)
        if booking is not None:
            node = booking.request.node
            self.nodes[node] = self.nodes[node].release(drone)
            changes = self._settle(node, now_s)
        self.cpu_s += time.perf_counter() - started
        return changes

    def history(self) -> dict[str, Node]:
        """Every node with all its stays, the archived ones and the live ones (what a run reports)."""
        out = {}
        for name, node in self.nodes.items():
            kept = self.archive.get(name)
            out[name] = node if kept is None else replace(
                node, status=tuple(tuple(done) + live for done, live in zip(kept, node.status)))
        return out

    def _settle(self, node: str, now_s: float) -> Changes:
        self._prune(node, now_s)
        changes = self._refresh(node, now_s)
        return changes.merge(self._serve(node, now_s))

    def _prune(self, node: str, now_s: float) -> None:
        """Archive the stays that ended before ``now_s`` at the head of long timelines, so that a
        day of operation does not scan its whole past at every decision. Each pad keeps its
        last stay, which gives its availability; every other rule reads an ended stay only as
        "free by now", which the stays left say as well, so no decision changes."""
        state = self.nodes[node]
        if max(len(t) for t in state.status) <= PRUNE_ABOVE:
            return
        timelines = []
        for pad, timeline in enumerate(state.status):
            cut = 0
            while (cut < len(timeline) - 1 and timeline[cut].status == RECHARGING and timeline[cut].end_s is not None
                   and timeline[cut].end_s < now_s - PRUNE_MARGIN_S and timeline[cut].drone not in self.bookings):
                cut += 1
            if cut:
                self.archive.setdefault(node, [[] for _ in state.status])[pad].extend(timeline[:cut])
            timelines.append(timeline[cut:])
        self.nodes[node] = replace(state, status=tuple(timelines))

    def _serve(self, node: str, now_s: float) -> Changes:
        """Grant the pending requests for ``node`` in FCFS order while its availability is known,
        each on the pad that is free first after all its reservations (no drone is slipped into
        a gap before an earlier grant)."""
        changes = Changes()
        queue = self.pending.get(node, [])
        while queue:
            slot = self._slot(node, queue[0], now_s)
            if slot is None:
                break
            free_pad, takeoff = slot
            request = queue.pop(0)
            landing = takeoff + request.flight_s
            end = None if request.stay_s is None else landing + request.stay_s
            self.nodes[node], pad = self.nodes[node].reserve(request.drone, landing, end, PRED_RECHARGING,
                                                             pad=free_pad)
            self.bookings[request.drone] = _Booking(request, takeoff)
            self.grants.append(Grant(node, request.drone, request.priority_s, request.rank, now_s, pad, takeoff))
            changes.takeoffs[request.drone] = takeoff
            changes.nodes.add(node)
        return changes

    def _slot(self, node: str, request: _Request, now_s: float) -> tuple[int, float] | None:
        """(pad, take-off) granted to the first request for ``node``: the pad free first after
        all its reservations; None while no pad's availability is known."""
        first = self.nodes[node].first_free_pad()
        if first is None:
            return None
        pad, available = first
        return pad, self._takeoff_s(request, available, now_s)

    def _takeoff_s(self, request: _Request, free_s: float, now_s: float) -> float:
        """A granted drone takes off as soon as it is ready and its pad is free on its landing."""
        return max(now_s, request.ready_s, free_s - request.flight_s)

    def _refresh(self, node: str, now_s: float) -> Changes:
        """Move grounded drones' take-offs to follow their pad's new availability."""
        changes = Changes({}, {node})
        for pad in range(self.nodes[node].pad_count):
            position = 0
            while position < len(self.nodes[node].status[pad]):
                interval = self.nodes[node].status[pad][position]
                booking = self.bookings.get(interval.drone)
                position += 1
                if booking is None or booking.airborne or booking.request.node != node:
                    continue
                before = self.nodes[node].status[pad][position - 2] if position > 1 else None
                free = -math.inf if before is None else before.end_s
                if free is None:
                    continue
                request = booking.request
                takeoff = self._takeoff_s(request, free, now_s)
                if abs(takeoff - booking.takeoff_s) > 1e-9:
                    booking.takeoff_s = takeoff
                    landing = takeoff + request.flight_s
                    end = None if interval.end_s is None else landing + (interval.end_s - interval.start_s)
                    self.nodes[node], _ = self.nodes[node].update(interval.drone, start_s=landing, end_s=end)
                    changes.takeoffs[interval.drone] = takeoff
        return changes

"""The control center: pad reservations and take-off times as the schedule executes.

A drone asks for a pad at its next node when it is ready to leave its source, or when it
lands at a station (its priority is that arrival time: FCFS). Each grant is at take-off =
the node's available time - flight time (Algorithm 2, line 9), but never before the drone is
ready. A pad's availability is known only as far as the stays of the drones holding it are
known, and when a stay becomes known is the approach's information regime
(:class:`~epds.composition.approaches.Regime`):

- ``pad-free``: when the occupant's charge has ended and it has left the pad;
- ``landing-report``: when the occupant lands and reports its battery;
- ``predicted`` (EPDS): after ``prediction_share`` of the occupant's segment the energy
  prediction gives its arrival energy, hence its recharge time; the pad is reserved
  ``pred_recharging`` up to then, and the drones waiting for it get their take-off times
  ahead of time;
- ``oracle``: when the occupant's own request is granted: its flight time and recharge are
  given with the request (``stay_s``), exactly.

Which pending request is granted first is the approach's discipline
(:class:`~epds.composition.approaches.Discipline`):

- ``fcfs``: strictly in priority order, as soon as the node's availability is known;
- ``shortest-stay``: a request's *due* time is the take-off FCFS would give it were it first
  in line, ``max(ready, free - flight)`` for the pad free first; the grant is held until the
  earliest due time among the pending requests (:attr:`Changes.wakes` asks the scheduler to
  come back then), so that requests asked meanwhile compete. Then, among the pending
  requests that would land on the pad the soonest, the shortest expected stay goes first
  (ties in priority order). The expected stay is what the regime tells: the true stay under
  ``oracle`` (``stay_s``), else the plan's estimate (``planned_stay_s``, the backend's charger
  on the segment's planned energy, given by the scheduler with the request). So the hold
  never idles a pad: the next stay on it starts at the earliest landing any pending request
  could make, no later than FCFS's first in line would land, and the request served takes
  off exactly when FCFS would send it were it first in line;
- ``bounded-wait``: shortest-stay, but a request is overtaken only while every pending
  request still takes off by its deadline, ``ready + factor x W``. ``W``, its FCFS estimate,
  is the ground wait FCFS would give it from what the center knows when it asks (or, while
  every pad is held for a stay of unknown end, as soon as one becomes known): the requests
  pending before it in priority order granted first, each for its expected stay, then it,
  at ``max(now, ready, free - flight)``; the check serves the rest the same way after the
  candidate. Where no candidate passes, the first in priority order is granted. With every
  flight and stay known exactly (``oracle`` on the replay) no request takes off after its
  deadline; under the other regimes the bound holds against the center's estimates.

A request may carry the (pad, landing) a pad-aware plan chose there (``slot``,
:mod:`epds.planning.pad_aware`): it is granted at once when its expected stay fits on that
pad before a stay already reserved, a gap the disciplines above never fill (they grant only
after every reservation), so no other grant moves; else it joins the queue like any other.
Such a plan reads the stations as the center expects them (:class:`ExpectedStations`), not
its timelines alone: a stay of unknown end lasts as planned, and the queue waits behind it.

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
from collections.abc import Iterator
from dataclasses import dataclass, field, replace

from epds.composition.approaches import Discipline, Regime
from epds.definitions import PRED_RECHARGING, RECHARGING, Interval, Node, ReservationError, soonest_free
from epds.network import SkywayNetwork

PRUNE_ABOVE = 8
"""A pad's timeline longer than this has its ended stays archived (:meth:`ControlCenter._prune`)."""
PRUNE_MARGIN_S = 1.0
"""Only stays that ended at least this long ago are archived: far beyond any rounding of times."""
SAME_TIME_S = 1e-9
"""Times closer than this are one instant (the rounding of sums of seconds)."""


@dataclass(frozen=True)
class Grant:
    """A pad granted at ``node``: the log that shows FCFS order. ``gap``: granted into a gap a
    pad-aware plan found before a later reservation (:meth:`ControlCenter._grant_gap`), which
    delays no one and so stands outside the node's order."""

    node: str
    drone: int
    priority_s: float
    rank: int
    granted_s: float
    pad: int
    takeoff_s: float
    gap: bool = False


@dataclass
class _Request:
    drone: int
    node: str
    ready_s: float
    priority_s: float
    rank: int
    flight_s: float
    stay_s: float | None = None
    expected_stay_s: float | None = None
    """The stay a stay-ordered discipline goes by: ``stay_s`` where the regime gives it, else the plan's."""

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
    """Take-off times set or moved (drone -> time), the nodes whose timelines changed, and when
    the center holds a grant back (drone whose request falls due -> time): the scheduler then
    calls :meth:`ControlCenter.wake`."""

    takeoffs: dict[int, float] = field(default_factory=dict)
    nodes: set[str] = field(default_factory=set)
    wakes: dict[int, float] = field(default_factory=dict)

    def merge(self, other: Changes) -> Changes:
        self.takeoffs.update(other.takeoffs)
        self.nodes |= other.nodes
        self.wakes.update(other.wakes)
        return self


class ControlCenter:
    """Pad reservations and take-off times as flights start, are predicted and land."""

    def __init__(self, network: SkywayNetwork, regime: Regime = Regime.LANDING_REPORT,
                 discipline: Discipline = Discipline.FCFS, wait_factor: float | None = None):
        if discipline is Discipline.BOUNDED_WAIT and wait_factor is None:
            raise ValueError("the bounded-wait discipline needs its wait_factor "
                             "(configs/simulation.toml's bounded_wait_factor)")
        self.network = network
        self.regime = regime
        self.discipline = discipline
        self.wait_factor = wait_factor
        self._wakes: dict[str, float] = {}
        """Per node, the earliest time a held grant asked to be looked at again."""
        self.deadlines: dict[tuple[int, str], float] = {}
        """``bounded-wait``: (drone, node) -> the latest take-off no other request may push it past."""
        self.expected = ExpectedStations(self)
        """The stations as a plan should expect them (:meth:`expected_node`)."""
        self.nodes: dict[str, Node] = _Stations(self.expected)
        self.nodes.update((n, Node(n, network.pad_count(n), network.neighbours(n))) for n in network.nodes)
        self.pending: dict[str, list[_Request]] = {}
        self.bookings: dict[int, _Booking] = {}
        self.grants: list[Grant] = []
        self.cpu_s = 0.0
        self.archive: dict[str, list[list[Interval]]] = {}
        """Stays over and done with, taken off the live timelines (:meth:`_prune`)."""
        self.gaps = 0
        """Grants made into a gap a pad-aware plan found (:meth:`_grant_gap`)."""

    def request(self, drone: int, node: str, *, ready_s: float, priority_s: float, rank: int, flight_s: float,
                now_s: float, stay_s: float | None = None, planned_stay_s: float | None = None,
                slot: tuple[int, float] | None = None) -> Changes:
        """Ask for a pad at ``node`` for a drone ready to leave at ``ready_s``.

        ``stay_s``, the stay the drone will make there, is known with the request only to the
        ``oracle`` regime (``flight_s`` is then the flight's true duration); ``planned_stay_s``,
        the plan's estimate of it, is what a stay-ordered discipline goes by otherwise.
        ``slot``, (pad, landing) a pad-aware plan chose, is granted at once where it is still
        a gap (:meth:`_grant_gap`); else the request waits its turn like any other.
        """
        if (stay_s is not None) != (self.regime is Regime.ORACLE):
            raise ValueError(f"a stay is given with a request in the oracle regime only, not in {self.regime}")
        expected = stay_s if stay_s is not None else planned_stay_s
        if (self.discipline.by_stay or slot is not None) and expected is None:
            raise ValueError(f"the {self.discipline} discipline and a planned slot need the request's planned stay "
                             "(planned_stay_s)")
        started = time.perf_counter()
        request = _Request(drone, node, ready_s, priority_s, rank, flight_s, stay_s, expected)
        changes = None if slot is None else self._grant_gap(request, *slot, now_s)
        if changes is None:
            queue = self.pending.setdefault(node, [])
            queue.append(request)
            queue.sort(key=lambda r: r.order)
            self._queue_changed(node)
            changes = self._serve(node, now_s)
        self.cpu_s += time.perf_counter() - started
        return changes

    def _grant_gap(self, request: _Request, pad: int, landing_s: float, now_s: float) -> Changes | None:
        """Grant ``pad`` from ``landing_s`` (or the drone's earliest landing, if later) when the
        whole expected stay fits there before a stay already reserved on the pad: a gap the
        FCFS rule, which grants only after every reservation, leaves unused, so no grant made
        or to come is delayed by it. None otherwise (the slot is taken, or it lies after the
        pad's last stay, where the node's own rule decides). The stay is reserved with its
        expected end, which the landing then corrects (pushing the stays after it back if it
        runs late); ``pad-free`` learns a stay's end only when the pad is free again, so it
        cannot hold a stay in a gap and grants none."""
        if self.regime is Regime.PAD_FREE:
            return None
        takeoff = self._takeoff_s(request, landing_s, now_s)
        landing = takeoff + request.flight_s
        try:
            state, _ = self.nodes[request.node].reserve(request.drone, landing, landing + request.expected_stay_s,
                                                        PRED_RECHARGING, pad=pad)
        except ReservationError:
            return None
        if state.status[pad][-1].drone == request.drone:
            return None
        self.nodes[request.node] = state
        self.gaps += 1
        return self._book(request, pad, takeoff, now_s, Changes(), gap=True)

    def wake(self, now_s: float) -> Changes:
        """Grant what was held back at the nodes whose earliest due time has come."""
        started = time.perf_counter()
        changes = Changes()
        for node, due in list(self._wakes.items()):
            if due <= now_s + SAME_TIME_S:
                del self._wakes[node]
                changes.merge(self._serve(node, now_s))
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
                self._queue_changed(node)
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

    def expected_node(self, node: str) -> Node:
        """``node`` as a plan should expect it: a stay of unknown end (a granted drone not yet
        landed, under ``landing-report`` or before its prediction) ends after its expected stay
        (the plan's, given with the request), and the requests still pending there follow,
        each granted in priority order on the pad free first for its expected stay
        (:meth:`_granted_in_turn`, the rule of :meth:`_fcfs_takeoffs`). The control center's own
        timelines know neither (they hold an unknown end for ever and a pending request
        nowhere), so a plan read from
        them alone sends every drone to a busy station's queue it cannot see. Where no stay's
        end is unknown and none is pending (always under ``oracle`` with ``fcfs``) it is the
        node itself."""
        state = self.nodes[node]
        queue = self.pending.get(node, ())
        unknown = [pad for pad, timeline in enumerate(state.status) if timeline and timeline[-1].end_s is None]
        if not unknown and not queue:
            return state
        for pad in unknown:
            last = state.status[pad][-1]
            booking = self.bookings.get(last.drone)
            stay = None if booking is None else booking.request.expected_stay_s
            if stay is not None:
                state = state.ending_last(pad, last.start_s + stay)
        return self._granted_in_turn(state, queue, -math.inf)[0]

    def _queue_changed(self, node: str) -> None:
        self.expected.pop(node, None)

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
        """Grant the pending requests for ``node`` in the discipline's order while its availability
        is known, each on the pad that is free first after all its reservations (no drone is
        slipped into a gap before an earlier grant)."""
        changes = Changes()
        queue = self.pending.get(node, [])
        while queue:
            chosen = self._next(node, queue, now_s, changes)
            if chosen is None:
                break
            position, (free_pad, takeoff) = chosen
            request = queue.pop(position)
            self._queue_changed(node)
            landing = takeoff + request.flight_s
            end = None if request.stay_s is None else landing + request.stay_s
            self.nodes[node], pad = self.nodes[node].reserve(request.drone, landing, end, PRED_RECHARGING,
                                                             pad=free_pad)
            self._book(request, pad, takeoff, now_s, changes)
        return changes

    def _book(self, request: _Request, pad: int, takeoff_s: float, now_s: float, changes: Changes,
              gap: bool = False) -> Changes:
        """The grant of a pad already reserved: its booking, its log entry, its take-off."""
        self.bookings[request.drone] = _Booking(request, takeoff_s)
        self.grants.append(Grant(request.node, request.drone, request.priority_s, request.rank, now_s, pad, takeoff_s,
                                 gap))
        changes.takeoffs[request.drone] = takeoff_s
        changes.nodes.add(request.node)
        return changes

    def _next(self, node: str, queue: list[_Request], now_s: float,
              changes: Changes) -> tuple[int, tuple[int, float]] | None:
        """The queue position granted next and its (pad, take-off); None while none is."""
        if not self.discipline.by_stay:
            slot = self._slot(node, queue[0], now_s)
            return None if slot is None else (0, slot)
        first = self.nodes[node].first_free_pad()
        if first is None:
            return None
        free = first[1]
        if self.discipline is Discipline.BOUNDED_WAIT:
            self._set_deadlines(node, queue, now_s)
        due = [max(r.ready_s, free - r.flight_s) for r in queue]
        earliest = min(range(len(queue)), key=due.__getitem__)
        if due[earliest] > now_s + SAME_TIME_S:
            if self._wakes.get(node, math.inf) > due[earliest] + SAME_TIME_S:
                self._wakes[node] = due[earliest]
                changes.wakes[queue[earliest].drone] = due[earliest]
            return None
        landings = [max(now_s, d) + r.flight_s for d, r in zip(due, queue)]
        soonest = min(landings)
        candidates = sorted((p for p in range(len(queue)) if landings[p] <= soonest + SAME_TIME_S),
                            key=lambda p: (queue[p].expected_stay_s, queue[p].order))
        if self.discipline is Discipline.BOUNDED_WAIT:
            candidates = [p for p in candidates if self._keeps_deadlines(node, queue, p, now_s)] or [0]
        return candidates[0], self._slot(node, queue[candidates[0]], now_s)

    def _fcfs_takeoffs(self, node: str, requests: list[_Request], now_s: float) -> list[float]:
        """The take-offs FCFS would give ``requests`` granted one after the other from now, each
        for its expected stay; only as far as the node's availability stays known."""
        return self._granted_in_turn(self.nodes[node], requests, now_s)[1]

    def _granted_in_turn(self, state: Node, requests, now_s: float) -> tuple[Node, list[float]]:
        """``state`` with ``requests`` granted one after the other from ``now_s`` in the order
        given, each on the pad free first for its expected stay, and their take-offs; only as far
        as the node's availability stays known and each stay is expected."""
        takeoffs: list[float] = []
        if not requests:
            return state, takeoffs
        free_s, stays = state.free_after_all(), []
        for request in requests:
            first = soonest_free(free_s)
            if first is None or request.expected_stay_s is None:
                break
            pad, free = first
            takeoff = self._takeoff_s(request, free, now_s)
            landing = takeoff + request.flight_s
            stays.append((pad, Interval(request.drone, landing, landing + request.expected_stay_s, PRED_RECHARGING)))
            free_s[pad] = landing + request.expected_stay_s
            takeoffs.append(takeoff)
        return (state.appended(stays) if stays else state), takeoffs

    def _set_deadlines(self, node: str, queue: list[_Request], now_s: float) -> None:
        """Each request's deadline, once: ready + factor x its FCFS estimate of the wait."""
        if all((r.drone, node) in self.deadlines for r in queue):
            return
        for request, takeoff in zip(queue, self._fcfs_takeoffs(node, queue, now_s)):
            self.deadlines.setdefault((request.drone, node),
                                      request.ready_s + self.wait_factor * (takeoff - request.ready_s))

    def _keeps_deadlines(self, node: str, queue: list[_Request], position: int, now_s: float) -> bool:
        """Granting ``queue[position]`` first, then the rest FCFS, every deadline is kept."""
        rest = queue[:position] + queue[position + 1:]
        takeoffs = self._fcfs_takeoffs(node, [queue[position], *rest], now_s)[1:]
        return all(t <= self.deadlines.get((r.drone, node), math.inf) + SAME_TIME_S for r, t in zip(rest, takeoffs))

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


class ExpectedStations(dict[str, Node]):
    """Every station of a control center as a plan should expect it
    (:meth:`ControlCenter.expected_node`), worked out when first read and kept until the
    station's timelines (:class:`_Stations`) or its queue change: what a planner of timelines
    plans over, read once per segment it tries. Read it by station (``[]``, ``get``, ``in``,
    ``len`` and iteration go by the center's stations); the mapping itself holds only those
    worked out so far."""

    def __init__(self, center: ControlCenter):
        super().__init__()
        self._center = center

    def __missing__(self, node: str) -> Node:
        expected = self._center.expected_node(node)
        self[node] = expected
        return expected

    def get(self, node: str, default: Node | None = None) -> Node | None:
        known = dict.get(self, node)
        if known is not None:
            return known
        return self[node] if node in self._center.nodes else default

    def __contains__(self, node: object) -> bool:
        return node in self._center.nodes

    def __len__(self) -> int:
        return len(self._center.nodes)

    def __iter__(self) -> Iterator[str]:
        return iter(self._center.nodes)


class _Stations(dict[str, Node]):
    """The control center's stations: setting one drops what ``expected`` held for it."""

    def __init__(self, expected: ExpectedStations):
        super().__init__()
        self._expected = expected

    def __setitem__(self, node: str, state: Node) -> None:
        dict.__setitem__(self, node, state)
        self._expected.pop(node, None)

    def update(self, *args, **kwargs) -> None:
        for node, state in dict(*args, **kwargs).items():
            self[node] = state

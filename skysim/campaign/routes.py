"""Routes of several segments flown by several drones, sharing the pads first come, first served.

This is the paper's testbed rule, the one its dataset was recorded under: a drone ready to
fly to its next node takes off as soon as a pad there is free (its last occupant has
recharged to 4.15 V, the paper's "fully recharged", and no other drone holds it), else it
waits for one, first come first served. At every node it recharges to full; at an
intermediate node it then flies on, at its destination it flies its next route or leaves
the network.

The flights go through :class:`~skysim.flight.backend.PhysicsBackend`, so routes keep the
same station rules as delivery scenarios (:mod:`skysim.flight.stations`): a drone waiting
for its next pad goes to the rack when its own pad is needed, so waiting drones never hold
each other's pads.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

from epds.backend import FlightEvent
from epds.core.events import EventKind, Outcome
from skysim.flight.backend import PhysicsBackend
from skysim.flight.fleet import Fleet


@dataclass(frozen=True)
class RouteOrder:
    """One drone's route: fly ``route`` (node ids) starting at ``depart_s``."""

    drone: int
    route: tuple[str, ...]
    depart_s: float = 0.0
    speed: float | None = None
    payload_g: float = 0.0
    flight_id: int = 0


@dataclass
class SegmentResult:
    """One segment as flown; ``flight_s`` and ``energy_mah`` leave out ``hold_s`` spent
    holding outside the destination's airspace."""

    drone: int
    flight_id: int
    segment: int
    src: str
    dst: str
    ready_s: float
    takeoff_s: float
    landing_s: float | None = None
    flight_s: float | None = None
    hold_s: float = 0.0
    distance_m: float = 0.0
    energy_mah: float = 0.0
    charge_s: float = 0.0
    outcome: str = "flying"
    detail: str = ""

    @property
    def wait_s(self) -> float:
        return self.takeoff_s - self.ready_s


@dataclass
class RouteResult:
    order: RouteOrder
    segments: list[SegmentResult] = field(default_factory=list)
    outcome: str = "pending"
    detail: str = ""

    @property
    def arrival_s(self) -> float | None:
        last = self.segments[-1] if self.segments else None
        return None if last is None else last.landing_s


def fly_routes(fleet: Fleet, orders: list[RouteOrder],
               on_route_done: Callable[[RouteResult], None] | None = None) -> list[RouteResult]:
    """Fly every order to its end (or its crash); return one result per order, in order.

    A drone may have several orders: it flies them one after the other, each starting
    where the previous one ended, once it has recharged there. ``on_route_done`` is called
    as each route ends (delivered or crashed), for progress reports.
    """
    return RouteRunner(fleet, orders, on_route_done).run()


class PadQueue:
    """Who may land on which pad next, and who waits for a node, first come first served.

    A pad is free when no drone is on its way to it and no drone is charging on it; a drone
    whose charge is over may still rest there (the backend stows it when the pad is needed).
    """

    def __init__(self, pad_count: dict[str, int]):
        self.pad_count = pad_count
        self.holder: dict[tuple[str, int], int] = {}
        self.waiting: dict[str, deque[int]] = {}

    def free_pad(self, node: str) -> int | None:
        return next((pad for pad in range(self.pad_count[node]) if (node, pad) not in self.holder), None)

    def hold(self, node: str, pad: int, drone: int) -> None:
        self.holder[(node, pad)] = drone

    def release(self, drone: int) -> list[str]:
        """Free every pad the drone holds; return their nodes."""
        freed = [key for key, holder in self.holder.items() if holder == drone]
        for key in freed:
            del self.holder[key]
        return [node for node, _ in freed]

    def pad_of(self, drone: int) -> int:
        return next(pad for (_, pad), holder in self.holder.items() if holder == drone)


class RouteRunner:
    """Event-driven driver of routes over the physics backend: pads, waiting queues, recharges."""

    def __init__(self, fleet: Fleet, orders: list[RouteOrder],
                 on_route_done: Callable[[RouteResult], None] | None = None):
        self.fleet = fleet
        self.on_route_done = on_route_done
        self.results = [RouteResult(o) for o in orders]
        self.queue: dict[int, deque[RouteResult]] = {}
        for result in self.results:
            o = result.order
            if len(o.route) < 2:
                raise ValueError(f"route of drone {o.drone} needs at least two nodes")
            fleet.layout.route_edges(list(o.route))
            queue = self.queue.setdefault(o.drone, deque())
            if queue and queue[-1].order.route[-1] != o.route[0]:
                raise ValueError(f"drone {o.drone}: route {'-'.join(o.route)} starts at {o.route[0]}, but "
                                 f"its previous route ends at {queue[-1].order.route[-1]}")
            queue.append(result)
        speeds = {o.speed or fleet.plan_settings.cruise_speed_mps for o in orders}
        if len(speeds) > 1:
            raise ValueError(f"routes fly at one cruise speed, got {sorted(speeds)}")
        speed = speeds.pop() if speeds else fleet.plan_settings.cruise_speed_mps
        self.backend = PhysicsBackend(fleet, {d: q[0].order.route[0] for d, q in self.queue.items()}, speed_mps=speed)
        self.pads = PadQueue({nid: n.pad_count for nid, n in fleet.layout.nodes.items()})
        self.active: dict[int, RouteResult] = {}
        self.progress: dict[int, int] = {}
        self._handlers = {EventKind.ARRIVED: self._on_arrived, EventKind.LANDED: self._on_landed,
                          EventKind.CHARGED: self._on_charged, EventKind.CRASHED: self._on_crashed}

    def run(self) -> list[RouteResult]:
        starts = sorted(self.queue, key=lambda d: (self.queue[d][0].order.depart_s, d))
        for drone in starts:
            self._start_next_route(drone, 0.0)
        while True:
            event = self.backend.advance(float("inf"))
            if event is None:
                break
            self._handlers[event.kind](event)
        for r in self.results:
            if r.outcome == "pending":
                r.outcome = "waiting"
                r.detail = r.detail or "never got a free pad"
        return self.results

    def _start_next_route(self, drone: int, ready_s: float) -> bool:
        queue = self.queue[drone]
        if not queue:
            return False
        result = queue.popleft()
        self.active[drone] = result
        self.progress[drone] = 0
        self.backend.label_flight(drone, result.order.flight_id)
        self._ask_for_pad(drone, max(ready_s, result.order.depart_s))
        return True

    def _ask_for_pad(self, drone: int, ready_s: float) -> None:
        result = self.active[drone]
        k = self.progress[drone]
        src, dst = result.order.route[k], result.order.route[k + 1]
        result.segments.append(SegmentResult(drone, result.order.flight_id, k, src, dst, ready_s, ready_s))
        self.pads.waiting.setdefault(dst, deque()).append(drone)
        self._serve(dst)

    def _serve(self, node: str) -> None:
        """Grant free pads of ``node`` to the drones waiting for it, in order."""
        waiting = self.pads.waiting.get(node)
        while waiting:
            pad = self.pads.free_pad(node)
            if pad is None:
                return
            drone = waiting.popleft()
            self.pads.hold(node, pad, drone)
            segment = self.active[drone].segments[-1]
            depart = max(segment.ready_s, self.fleet.now)
            self.backend.start_segment(drone, segment.src, segment.dst, self.active[drone].order.payload_g, depart)
            segment.takeoff_s = depart

    def _on_arrived(self, event: FlightEvent) -> None:
        self.backend.land(event.drone_id, self.pads.pad_of(event.drone_id), event.time_s)

    def _on_landed(self, event: FlightEvent) -> None:
        drone = event.drone_id
        result = self.active[drone]
        segment = result.segments[-1]
        segment.takeoff_s += event.ground_delay_s
        segment.landing_s = event.time_s
        segment.flight_s = event.flight_s
        segment.hold_s = event.hold_s
        segment.energy_mah = event.energy_mah
        segment.distance_m = float(self.fleet.state.distance[drone])
        segment.outcome, segment.detail = str(Outcome.OK), event.detail
        self.progress[drone] += 1
        if self.progress[drone] >= len(result.order.route) - 1:
            result.outcome = "delivered"
            self._report(result)
        self.backend.charge(drone, event.energy_mah + event.hold_energy_mah, event.time_s)

    def _on_charged(self, event: FlightEvent) -> None:
        drone = event.drone_id
        result = self.active[drone]
        segment = result.segments[-1]
        segment.charge_s = event.time_s - segment.landing_s
        self.pads.release(drone)
        if result.outcome != "delivered":
            self._ask_for_pad(drone, event.time_s)
        elif not self._start_next_route(drone, event.time_s):
            self.backend.leave_pad(drone, event.time_s, final=True)
        self._serve(event.dst)

    def _on_crashed(self, event: FlightEvent) -> None:
        drone = event.drone_id
        result = self.active[drone]
        segment = result.segments[-1]
        segment.takeoff_s += event.ground_delay_s
        outcome = str(event.outcome or Outcome.CRASH)
        segment.outcome, segment.detail = outcome, event.detail
        result.outcome, result.detail = outcome, event.detail
        self._report(result)
        for later in self.queue.pop(drone, deque()):
            later.outcome, later.detail = "cancelled", f"drone {drone} crashed earlier"
            self._report(later)
        self.queue[drone] = deque()
        for node in self.pads.release(drone):
            self._serve(node)

    def _report(self, result: RouteResult) -> None:
        if self.on_route_done is not None:
            self.on_route_done(result)

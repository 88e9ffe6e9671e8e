"""The delivery simulation's event loop: Algorithm 2 as it executes, one event at a time.

Time advances from event to event. The scheduler's own timers (a request released, a
take-off due, a prediction due, a hovering drone's battery running out) sit in one queue; the flight events (arrival at the destination's
airspace, landing, crash, end of a charge) come from the backend. Each kind has one handler,
found in a table. The pads' schedule is the control center's
(:class:`~epds.composition.ControlCenter`); a stay on a pad ends when the backend reports
the drone ``charged``, so the pad time is the backend's charger's, whatever it is.

A prediction is due after ``prediction_share`` of a segment, or as soon as the predictor's
input window is full if that comes later (``window_samples`` telemetry samples): a prediction
made then is *late*; one whose segment lands first is *missed*; one the predictor cannot make
is *failed*. The ``oracle`` regime asks the backend for each flight before it is flown
(``foresee``), which only a replay can answer. A planner of timelines
(:data:`~epds.planning.TIMELINE_PLANNERS`) plans each request again when its drone is ready to
leave (:meth:`Scheduler.plan_again`), over the stations as the control center expects them then
(:class:`~epds.composition.control_center.ExpectedStations`: unknown stays as planned, the queues
included), and asks at each node for the pad and landing the plan chose there.
"""

from __future__ import annotations

import heapq
import itertools
import math
import time
from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np

from epds.backend import FlightBackend, FlightEvent
from epds.composition import (
    REASON_CRASH,
    REASON_NO_DRONE,
    REASON_UNREACHABLE,
    Changes,
    ControlCenter,
    Discipline,
    InitialComposition,
    Regime,
    SegmentInfo,
    SegmentPredictor,
    replan,
    usable_energy,
)
from epds.composition.initial import Stop, promised_stays
from epds.core.errors import ConfigError
from epds.core.events import EventKind, Outcome
from epds.core.units import MAH_PER_AMP_SECOND
from epds.definitions import ER
from epds.network import SkywayNetwork
from epds.simulation.requests import drone_chains
from epds.simulation.results import DELIVERED, FAILED, Forecast, LegRecord, Reservation, ScheduleEvent
from epds.simulation.settings import SimulationSettings


class Timer(Enum):
    """The scheduler's own events (the backend's are :class:`EventKind`)."""

    RELEASE = "release"
    TAKEOFF = "takeoff"
    PREDICT = "predict"
    EMPTY = "empty"
    GRANT = "grant"
    """A grant the control center held back falls due (its discipline orders by stay)."""


@dataclass
class DroneState:
    """One request and its drone as the scheduler follows them. ``ready_s`` is when the drone
    was ready to fly its leg; for a request's first leg, its release (so that waiting for a
    drone busy with an earlier request counts as ground wait)."""

    request: ER
    path: tuple[str, ...]
    rank: int
    leg: int = 0
    battery_mah: float = 0.0
    ready_s: float = 0.0
    token: int = 0
    takeoff_s: float = math.nan
    takeoff_battery_mah: float = math.nan
    arrival_s: float = math.nan
    flight_event: FlightEvent | None = None
    cleared: bool = False
    takeoff_planned: bool = False
    charging: bool = False
    takeoff_waits: bool = False
    prediction_pending: bool = False
    predicted_mah: float | None = None
    legs: list[LegRecord] = field(default_factory=list)
    stops: dict[str, Stop] = field(default_factory=dict)
    """Node -> the stop a pad-aware plan chose there: its pad and landing are asked for with
    the request, its end tells whether the drone still keeps to the plan (:meth:`Scheduler.off_plan`)."""
    done: bool = False
    status: str = ""
    reason: str | None = None
    message: str = ""

    @property
    def id(self) -> int:
        return self.request.id

    @property
    def segment(self) -> tuple[str, str]:
        """The segment the drone flies (or waits to fly) now."""
        return self.path[self.leg], self.path[self.leg + 1]

    @property
    def on_last_leg(self) -> bool:
        return self.leg == len(self.path) - 2


class Predictions:
    """The energy predictions made during the flights: what each said, how many were made,
    late, missed or failed, and how long they took (the predictor's own time, apart from the
    scheduler's)."""

    def __init__(self, predictor: SegmentPredictor | None, share: float):
        self.predictor = predictor
        self.share = share
        self.window_samples = int(getattr(predictor, "window_samples", 0) or 0)
        self.made = 0
        self.late = 0
        self.missed = 0
        self.failed = 0
        self.seconds = 0.0
        self.forecasts: list[Forecast] = []

    def delay_s(self, flight_s: float, period_s: float) -> float:
        """After how long in the air a segment's prediction is due: at the share of the
        flight, or when the input window is full if that comes later."""
        return max(self.share * flight_s, self.window_samples * period_s)

    def is_late(self, flight_s: float, period_s: float) -> bool:
        return self.window_samples * period_s > self.share * flight_s

    def predict(self, backend: FlightBackend, segment: SegmentInfo, now_s: float) -> float | None:
        """The energy the segment will have drawn on arrival, from its telemetry so far; None
        when the predictor cannot tell (the no-prediction rule then applies)."""
        started = time.perf_counter()
        window = backend.telemetry(segment.drone_id) if getattr(self.predictor, "reads_window", True) else {}
        energy = usable_energy(self.predictor.predict_arrival_energy(window, segment))
        self.seconds += time.perf_counter() - started
        self.made += 1
        if energy is None:
            self.failed += 1
            return None
        forecast = getattr(self.predictor, "last_forecast", None)
        if forecast is not None and len(forecast):
            self.forecasts.append(Forecast(segment.drone_id, now_s, backend.period_s, np.asarray(forecast, dtype=float)))
        return energy


class Scheduler:
    """One simulation: the event queue and the handler of each kind of event. ``center``
    replaces the control center of the regime and ``discipline`` (a schedule to replay,
    :mod:`epds.optimum.check`)."""

    def __init__(self, network: SkywayNetwork, settings: SimulationSettings, regime: Regime,
                 backend: FlightBackend, predictor: SegmentPredictor | None, initial: InitialComposition,
                 center: ControlCenter | None = None, discipline: Discipline = Discipline.FCFS):
        if regime is Regime.ORACLE and not callable(getattr(backend, "foresee", None)):
            raise ConfigError(f"the oracle regime needs a backend that knows its flights before they are flown "
                              f"(the replay); the {backend.name} backend does not: choose another regime")
        self.network = network
        self.settings = settings
        self.speed = settings.speed_mps
        self.backend = backend
        self.regime = regime
        self.predictor = predictor if regime.predictive else None
        self.predictions = Predictions(self.predictor, settings.prediction_share)
        self.center = center if center is not None else ControlCenter(network, regime, discipline,
                                                                      settings.bounded_wait_factor)
        self.initial = initial
        self.queue: list[tuple[float, int, Timer, int, int]] = []
        self.order = itertools.count()
        self.drones: dict[int, DroneState] = {}
        self.hovering: dict[str, set[int]] = {}
        self.events = 0
        self.log: list[ScheduleEvent] = []
        self.reservations: list[Reservation] = []
        self.successor: dict[int, int] = {}
        """The request each request's drone serves next (drones that serve several in turn)."""
        self.replans = 0
        """Plans made again over the stations as expected, when a drone was ready to leave its
        source or off its plan at a station (a pad-aware planner)."""
        self.promised = promised_stays(network, initial.planner_name)
        """The stays the plans so far promised the stations (a planner that plans around them)."""
        self._timers = {Timer.RELEASE: self.on_release, Timer.TAKEOFF: self.on_takeoff,
                        Timer.PREDICT: self.on_predict, Timer.EMPTY: self.on_empty, Timer.GRANT: self.on_grant}
        self._flights = {EventKind.ARRIVED: self.on_arrived, EventKind.LANDED: self.on_landed,
                         EventKind.CRASHED: self.on_crashed, EventKind.CHARGED: self.on_charged}

    # -- the loop ------------------------------------------------------------------------------

    def run(self) -> None:
        self.start()
        while self.step():
            pass
        self.finish()

    def start(self) -> None:
        """One state per composed request, each released by a timer; a request whose drone
        serves another before it waits for that one to end (:meth:`pass_on`)."""
        rank = self.initial.rank()
        refused = {f.request.id: f for f in self.initial.failures}
        requests = [ecs.request for ecs in self.initial.compositions] + [f.request for f in refused.values()]
        for chain in drone_chains(requests):
            self.successor.update(itertools.pairwise(chain))
        waiting = set(self.successor.values())
        for ecs in self.initial.compositions:
            drone = DroneState(ecs.request, ecs.path, rank[ecs.request.id], battery_mah=self.settings.drone.capacity_mah)
            self.drones[drone.id] = drone
            if drone.id not in waiting:
                self.push(ecs.request.release_s, Timer.RELEASE, drone.id)
        for rid, failure in sorted(refused.items()):
            if rid not in waiting:
                self.lose_successors(rid, failure.request.release_s)

    def step(self) -> bool:
        """Handle the next event, the backend's first when it is due; False when none is left.
        One event at a time, so that a caller can stop between two (:mod:`epds.gym`)."""
        next_time = self.queue[0][0] if self.queue else math.inf
        event = self.backend.advance(next_time)
        if event is not None:
            self.events += 1
            self._flights[event.kind](self.drones[event.drone_id], event)
            return True
        if not self.queue:
            return False
        time_s, _, timer, drone_id, token = heapq.heappop(self.queue)
        self.events += 1
        self._timers[timer](self.drones[drone_id], time_s, token)
        return True

    def finish(self) -> None:
        """Every request must have ended, delivered or failed."""
        stuck = sorted(d.id for d in self.drones.values() if not d.done)
        if stuck:
            raise RuntimeError(f"the schedule stalled with requests {stuck} unfinished; this is a scheduling bug")

    def push(self, time_s: float, timer: Timer, drone: int, token: int = 0) -> None:
        heapq.heappush(self.queue, (time_s, next(self.order), timer, drone, token))

    def note(self, time_s: float, drone: int, kind: EventKind, text: str, node: str | None = None,
             pad: int | None = None) -> None:
        self.log.append(ScheduleEvent(time_s, drone, kind, text, node, pad))

    def pad_of(self, drone: int, node: str) -> int | None:
        found = self.center.nodes[node].find(drone)
        return None if found is None else found[0]

    def apply(self, changes: Changes, now_s: float) -> None:
        """Take-offs set or moved by the control center become timers; hovering drones whose
        pad is now free are cleared."""
        for drone_id, takeoff in changes.takeoffs.items():
            drone = self.drones[drone_id]
            node = drone.path[drone.leg + 1]
            pad = self.pad_of(drone_id, node)
            if drone.takeoff_planned and abs(takeoff - drone.takeoff_s) >= 0.05:
                way = "earlier" if takeoff < drone.takeoff_s else "later"
                self.note(now_s, drone_id, EventKind.TAKEOFF_MOVED, f"take-off for {node} moved {way}: "
                          f"{drone.takeoff_s:.1f} s -> {takeoff:.1f} s", node, pad)
            elif not drone.takeoff_planned:
                self.note(now_s, drone_id, EventKind.RESERVATION,
                          f"pad {node}/{pad} reserved, take-off at {takeoff:.1f} s", node, pad)
            drone.token += 1
            drone.takeoff_s = takeoff
            drone.takeoff_planned = True
            self.push(takeoff, Timer.TAKEOFF, drone_id, drone.token)
        for drone_id, due in changes.wakes.items():
            self.push(due, Timer.GRANT, drone_id)
        for node in sorted(changes.nodes):
            self.land_hovering(node, now_s)

    # -- the scheduler's timers ------------------------------------------------------------

    def request_next(self, drone: DroneState, now_s: float, ready_s: float) -> None:
        u, v = drone.segment
        drone.ready_s = ready_s
        drone.takeoff_planned = False
        flight, stay, planned = self.network.flight_s(u, v, self.speed), None, None
        stop = drone.stops.get(v)
        slot = None if stop is None else (stop.pad, stop.landing_s)
        if self.regime is Regime.ORACLE:
            flight, energy = self.backend.foresee(drone.id, u, v, drone.request.payload_g)
            stay = self.backend.recharge_s(drone.id, energy) if self.recharges(drone) else 0.0
        elif self.center.discipline.by_stay or self.initial.planner_name is not None:
            energy = self.network.energy_mah(u, v, self.speed, drone.request.payload_g)
            planned = self.backend.recharge_s(drone.id, energy) if self.recharges(drone) else 0.0
        changes = self.center.request(drone.id, v, ready_s=ready_s, priority_s=now_s, rank=drone.rank,
                                      flight_s=flight, now_s=now_s, stay_s=stay, planned_stay_s=planned, slot=slot)
        self.apply(changes, now_s)

    def on_release(self, drone: DroneState, now_s: float, token: int) -> None:
        if drone.done:
            return
        if self.initial.planner_name is not None:
            self.plan_again(drone, now_s, now_s)
        self.request_next(drone, now_s, now_s)
        drone.ready_s = drone.request.release_s

    def plan_again(self, drone: DroneState, depart_s: float, now_s: float) -> None:
        """The drone is ready to leave where it is at ``depart_s``: its request's path, pads and
        landings from there, over the stations as the control center expects them now (a
        planner of timelines), through none of the stations it has passed; it keeps its path
        where that still lands as soon as were every pad free (no search then), or where no
        path lands anywhere they tell. ``now_s``: the simulation's clock; the stays promised
        that ended before it are forgotten first."""
        if self.promised is not None:
            self.promised.forget_before(now_s)
        here = drone.path[drone.leg]
        request = drone.request if here == drone.request.source else replace(drone.request, source=here)
        plan = replan(request, self.network, self.initial.planner_name, speed=self.speed,
                      drone=self.settings.drone, depart_s=depart_s, nodes=self.center.expected,
                      recharge_at_destination=self.settings.recharge_at_destination, promised=self.promised,
                      avoid=frozenset(drone.path[:drone.leg]), incumbent=drone.path[drone.leg:])
        if plan is None:
            return
        self.replans += 1
        drone.path = drone.path[:drone.leg] + plan.path
        drone.stops = {stop.node: stop for stop in plan.stops}

    def off_plan(self, drone: DroneState, ready_s: float) -> bool:
        """The drone, landed at a station and ready to leave at ``ready_s``, no longer keeps to
        its plan: it is ready more than ``replan_tolerance_s`` earlier or later than the plan
        said (a flight or a stay ran shorter or longer), or, with ``replan_on_lost_slot``, the
        pad its plan chose at its next node has no room for the planned stay at the planned
        landing any more (as the control center expects that node now). It is then planned
        again from here."""
        here, ahead = drone.path[drone.leg], drone.path[drone.leg + 1]
        stop, following = drone.stops.get(here), drone.stops.get(ahead)
        if stop is None or following is None:
            return True
        if abs(ready_s - (stop.landing_s + stop.stay_s)) > self.settings.replan_tolerance_s:
            return True
        if not self.settings.replan_on_lost_slot:
            return False
        landing = self.center.expected[ahead].earliest_on_pad(following.pad, following.landing_s, following.stay_s)
        return landing > following.landing_s + 1e-9

    def on_takeoff(self, drone: DroneState, now_s: float, token: int) -> None:
        if token != drone.token or drone.done:
            return
        if drone.charging:
            drone.takeoff_waits = True
            return
        self.depart(drone, now_s)

    def depart(self, drone: DroneState, now_s: float) -> None:
        """The drone leaves for its next node now, if its battery holds the segment."""
        u, v = drone.segment
        needed = self.network.energy_mah(u, v, self.speed, drone.request.payload_g)
        if drone.battery_mah + 1e-9 < needed:
            self.fail(drone, REASON_UNREACHABLE,
                      f"battery holds {drone.battery_mah:.2f} mAh at {u}, the segment to {v} needs {needed:.2f} mAh",
                      now_s)
            return
        self.center.took_off(drone.id)
        drone.takeoff_s = now_s
        drone.takeoff_battery_mah = drone.battery_mah
        drone.predicted_mah = None
        drone.cleared = False
        self.note(now_s, drone.id, EventKind.TAKEOFF, f"take-off {u} -> {v}", u)
        self.backend.start_segment(drone.id, u, v, drone.request.payload_g, now_s)
        if self.predictor is not None:
            flight = self.network.flight_s(u, v, self.speed)
            delay = self.predictions.delay_s(flight, self.backend.period_s)
            if delay >= flight:
                self.predictions.missed += 1
                return
            drone.prediction_pending = True
            self.push(now_s + delay, Timer.PREDICT, drone.id, drone.token)

    def on_predict(self, drone: DroneState, now_s: float, token: int) -> None:
        if token != drone.token or drone.done or drone.flight_event is not None:
            return
        u, v = drone.segment
        flight = self.network.flight_s(u, v, self.speed)
        departed = self.backend.departure_s(drone.id)
        due = None if departed is None else departed + self.predictions.delay_s(flight, self.backend.period_s)
        if due is None or due > now_s + 1e-6:
            self.push(due if due is not None else now_s + self.backend.period_s, Timer.PREDICT, drone.id, token)
            return
        drone.prediction_pending = False
        info = SegmentInfo(drone.id, u, v, drone.request.payload_g, departed, flight,
                           self.network.energy_mah(u, v, self.speed, drone.request.payload_g), self.backend.period_s)
        self.predictions.late += self.predictions.is_late(flight, self.backend.period_s)
        energy = self.predictions.predict(self.backend, info, now_s)
        if energy is None:
            return
        drone.predicted_mah = energy
        stay = self.backend.recharge_s(drone.id, energy) if self.recharges(drone) else 0.0
        changes = self.center.predicted(drone.id, stay, now_s, landing_s=departed + flight)
        pad = self.pad_of(drone.id, v)
        interval = self.center.nodes[v].interval(drone.id)
        self.reservations.append(Reservation(v, pad, drone.id, interval.start_s, interval.end_s, now_s))
        self.note(now_s, drone.id, EventKind.PREDICTION, f"predicted {energy:.2f} mAh on arrival at {v}: "
                  f"pad {v}/{pad} reserved for the predicted recharging {interval.start_s:.1f}-{interval.end_s:.1f} s",
                  v, pad)
        self.apply(changes, now_s)

    def on_grant(self, drone: DroneState, now_s: float, token: int) -> None:
        """A held grant falls due: the control center grants what it now can, whoever asked."""
        self.apply(self.center.wake(now_s), now_s)

    def on_empty(self, drone: DroneState, now_s: float, token: int) -> None:
        """A hovering drone's battery is spent: it is given up."""
        if token != drone.token or drone.done or drone.id not in self.hovering.get(drone.flight_event.dst, ()):
            return
        self.hovering[drone.flight_event.dst].discard(drone.id)
        self.backend.abort(drone.id, now_s)
        hover = now_s - drone.arrival_s
        drone.battery_mah -= self.backend.hover_energy_mah(drone.id, hover)
        self.fail(drone, REASON_CRASH, f"battery exhausted hovering {hover:.1f} s for a pad at {drone.flight_event.dst}",
                  now_s, flown=drone.flight_event, hover_s=hover)

    def recharges(self, drone: DroneState) -> bool:
        """The drone recharges at the node it flies to (every stop, and the destination if set)."""
        return not drone.on_last_leg or self.settings.recharge_at_destination

    # -- the backend's events ---------------------------------------------------------------

    def on_arrived(self, drone: DroneState, event: FlightEvent) -> None:
        """A holding backend's drone waits outside its destination: clear it if its pad is free
        by the time it would touch down, else let it hover."""
        drone.flight_event = event
        drone.arrival_s = event.time_s
        if self.center.can_land(drone.id, event.dst, event.time_s + event.approach_s):
            self.clear(drone, event.time_s)
            return
        self.hover(drone, event, drone.battery_mah - event.energy_mah)

    def _flight_over(self, drone: DroneState, event: FlightEvent) -> None:
        if drone.prediction_pending:
            drone.prediction_pending = False
            self.predictions.missed += 1
        self.hovering.get(event.dst, set()).discard(drone.id)
        drone.battery_mah -= event.energy_mah + event.hold_energy_mah
        if event.ground_delay_s:
            drone.takeoff_s += event.ground_delay_s
        drone.flight_event = event

    def on_crashed(self, drone: DroneState, event: FlightEvent) -> None:
        self._flight_over(drone, event)
        what = "crashed" if event.outcome in (None, Outcome.CRASH) else "failed to land"
        self.fail(drone, str(event.outcome or Outcome.CRASH), f"{what} on {event.src}-{event.dst}: {event.detail}",
                  event.time_s, flown=event, hover_s=event.hold_s)

    def on_landed(self, drone: DroneState, event: FlightEvent) -> None:
        self._flight_over(drone, event)
        if self.backend.holds_over_destination:
            self.land(drone, event.time_s)
            return
        if drone.battery_mah < -1e-9:
            self.fail(drone, REASON_CRASH, f"battery ran out on {event.src}-{event.dst}: the flight drew "
                      f"{event.energy_mah:.2f} mAh, more than the {event.energy_mah + drone.battery_mah:.2f} mAh "
                      "on board", event.time_s, flown=event)
            return
        drone.arrival_s = event.time_s
        if self.center.can_land(drone.id, event.dst, event.time_s):
            self.land(drone, event.time_s)
            return
        self.hover(drone, event, drone.battery_mah)

    def on_charged(self, drone: DroneState, event: FlightEvent) -> None:
        """The pad's charger has filled the drone: its stay ends now, whatever was planned."""
        drone.charging = False
        leg = drone.legs[-1]
        moved = abs(event.time_s - leg.leave_s) > 1e-9
        if moved:
            drone.legs[-1] = replace(leg, leave_s=event.time_s, recharge_s=event.time_s - leg.landing_s)
        if moved or self.regime is Regime.PAD_FREE:
            self.apply(self.center.charged(drone.id, leg.dst, event.time_s), event.time_s)
        drone.battery_mah = self.settings.drone.capacity_mah
        if not drone.done and drone.ready_s < event.time_s:
            drone.ready_s = event.time_s
        self.end_stay(drone, event.time_s)
        if drone.takeoff_waits:
            drone.takeoff_waits = False
            self.on_takeoff(drone, event.time_s, drone.token)

    # -- landing and staying ----------------------------------------------------------------

    def hover(self, drone: DroneState, event: FlightEvent, battery_mah: float) -> None:
        """The drone's pad is not free yet: it hovers, and gives up when its battery is spent."""
        self.hovering.setdefault(event.dst, set()).add(drone.id)
        self.note(event.time_s, drone.id, EventKind.HOVER_EARLY, f"arrived at {event.dst} before its pad is free: "
                  "hovering", event.dst, self.pad_of(drone.id, event.dst))
        current = self.settings.drone.current_a(drone.request.payload_g)
        endurance = max(battery_mah, 0.0) / (current * MAH_PER_AMP_SECOND)
        self.push(event.time_s + endurance, Timer.EMPTY, drone.id, drone.token)

    def clear(self, drone: DroneState, now_s: float) -> None:
        node = drone.flight_event.dst
        self.hovering.get(node, set()).discard(drone.id)
        pad = self.pad_of(drone.id, node)
        drone.cleared = True
        if now_s > drone.arrival_s + 1e-9:
            self.note(now_s, drone.id, EventKind.CLEARED, f"cleared to land on {node}/{pad} after "
                      f"{now_s - drone.arrival_s:.1f} s hovering", node, pad)
        self.backend.land(drone.id, pad, now_s)

    def land_hovering(self, node: str, now_s: float) -> None:
        for drone_id in sorted(self.hovering.get(node, ())):
            if drone_id not in self.hovering[node]:
                continue
            lead = self.drones[drone_id].flight_event.approach_s
            if self.center.can_land(drone_id, node, now_s + lead):
                if self.backend.holds_over_destination:
                    self.clear(self.drones[drone_id], now_s)
                else:
                    self.land(self.drones[drone_id], now_s)

    def land(self, drone: DroneState, now_s: float) -> None:
        """Touchdown: the drone's stay starts, charging on the pad unless it has nothing to
        recharge for."""
        event = drone.flight_event
        self.hovering.get(event.dst, set()).discard(drone.id)
        if self.backend.holds_over_destination:
            hover, hover_energy = event.hold_s, event.hold_energy_mah
        else:
            hover = now_s - drone.arrival_s
            hover_energy = self.backend.hover_energy_mah(drone.id, hover) if hover > 0 else 0.0
            drone.battery_mah -= hover_energy
        used = event.energy_mah + hover_energy
        recharge = self.recharges(drone)
        stay = self.backend.charge(drone.id, used, now_s) if recharge else 0.0
        drone.token += 1
        pad = self.center.nodes[event.dst].find(drone.id)[0]
        changes = self.center.landed(drone.id, event.dst, now_s, stay)
        planned = self.network.energy_mah(event.src, event.dst, self.speed, drone.request.payload_g)
        drone.legs.append(LegRecord(event.src, event.dst, drone.ready_s, drone.takeoff_s, drone.arrival_s, now_s,
                                    now_s + stay, event.flight_s, hover, event.energy_mah, hover_energy, stay,
                                    drone.takeoff_battery_mah, planned, drone.predicted_mah, pad))
        drone.flight_event = None
        self.note(now_s, drone.id, EventKind.LANDED, f"landed on {event.dst}/{pad}, {used:.2f} mAh used, "
                  f"stays {stay:.1f} s", event.dst, pad)
        drone.leg += 1
        drone.charging = recharge
        self.apply(changes, now_s)
        if drone.leg == len(drone.path) - 1:
            drone.done = True
            drone.status = DELIVERED
        else:
            if (self.initial.planner_name is not None and self.settings.replan_at_stations
                    and self.off_plan(drone, now_s + stay)):
                self.plan_again(drone, now_s + stay, now_s)
            self.request_next(drone, now_s, now_s + stay)
        if not recharge:
            self.end_stay(drone, now_s)

    def end_stay(self, drone: DroneState, now_s: float) -> None:
        """The drone's stay on its pad ended. A drone that takes off at this very instant leaves
        from the pad; the backend is told of the stay's end only when it does not."""
        final = drone.leg == len(drone.path) - 1
        departing = not final and not drone.done and drone.takeoff_planned and drone.takeoff_s <= now_s + 1e-9
        if not departing and drone.status != FAILED:
            self.backend.leave_pad(drone.id, now_s, final)
        last = drone.legs[-1]
        self.note(now_s, drone.id, EventKind.LEAVE, f"stay on {last.dst}/{last.pad} ended", last.dst, last.pad)
        self.land_hovering(last.dst, now_s)
        if final and drone.status == DELIVERED:
            self.pass_on(drone, now_s)

    def pass_on(self, drone: DroneState, now_s: float) -> None:
        """A drone done with its request serves its next from here, with the charge it has
        left, once that request is released. Waiting for a busy drone counts as ground wait."""
        following = self.successor.get(drone.id)
        if following is None:
            return
        after = self.drones.get(following)
        if after is None:
            self.lose_successors(following, now_s)
            return
        after.battery_mah = drone.battery_mah
        self.push(max(after.request.release_s, now_s), Timer.RELEASE, following)

    def lose_successors(self, request_id: int, now_s: float) -> None:
        """The drone that failed ``request_id`` (or was refused it) is not where its later
        requests start: they fail, unflown."""
        following = self.successor.get(request_id)
        while following is not None:
            after = self.drones.get(following)
            if after is not None and not after.done:
                after.done, after.status, after.reason = True, FAILED, REASON_NO_DRONE
                after.message = f"its drone did not complete request {request_id}"
                self.note(now_s, following, EventKind.FAILED, f"{REASON_NO_DRONE}: {after.message}")
            following = self.successor.get(following)

    def fail(self, drone: DroneState, reason: str, message: str, now_s: float, flown: FlightEvent | None = None,
             hover_s: float = 0.0) -> None:
        if flown is not None:
            if self.backend.holds_over_destination:
                hover_energy = flown.hold_energy_mah
            else:
                hover_energy = self.backend.hover_energy_mah(drone.id, hover_s) if hover_s else 0.0
            planned = self.network.energy_mah(flown.src, flown.dst, self.speed, drone.request.payload_g)
            drone.legs.append(LegRecord(flown.src, flown.dst, drone.ready_s, drone.takeoff_s, flown.time_s, math.nan,
                                        math.nan, flown.flight_s, hover_s, flown.energy_mah, hover_energy, 0.0,
                                        drone.takeoff_battery_mah, planned, drone.predicted_mah, -1))
        drone.done = True
        drone.status = FAILED
        drone.reason = reason
        drone.message = message
        drone.token += 1
        self.note(now_s, drone.id, EventKind.FAILED, f"{reason}: {message}")
        self.lose_successors(drone.id, now_s)
        if flown is None and math.isfinite(now_s):
            self.backend.leave_pad(drone.id, now_s, True)
        if math.isfinite(now_s):
            self.apply(self.center.cancel(drone.id, now_s), now_s)

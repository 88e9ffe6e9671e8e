"""The delivery simulation stopped at every take-off decision, so that a policy can make it.

A *decision* is asked for a grounded drone that holds a pad at its next node and has no stay
left on its own pad, in two cases:

- *planned*: the control center's take-off time for it has come (its ``takeoff`` timer);
- *early*: the control center has just set or moved its take-off to a later time, or the
  drone's charge has just ended, or a wait the policy chose has run out before that time.

The answer is to take off now or to wait. Waiting at a planned take-off moves the drone's
take-off (and its pad reservation) that much later, as a stay running late would; waiting
when asked early leaves the plan as it is and asks again after the wait, or at the planned
take-off if that comes first. Taking off early keeps the reservation: the drone hovers on
arrival if its pad is not free yet, and pays the hover's energy.

A policy that always takes off at the planned time and waits otherwise flies exactly the
schedule of :func:`epds.simulation.simulate` with the same approach: the early decisions are
extra timers that change nothing, and the planned ones run the scheduler's own take-off.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from epds.composition import Changes, ControlCenter, Discipline
from epds.composition.control_center import _Request
from epds.simulation.results import DELIVERED, FAILED
from epds.simulation.scheduler import DroneState, Scheduler

EPSILON_S = 1e-9
"""Times closer than this are the same instant (the scheduler's tolerance)."""


class Point(Enum):
    """The timer of an early decision (the scheduler's own are :class:`~epds.simulation.scheduler.Timer`)."""

    DECIDE = "decide"


@dataclass(frozen=True)
class Decision:
    """A take-off to decide: which drone, when, and whether it is the control center's planned time."""

    drone: int
    time_s: float
    planned: bool


class PolicyCenter(ControlCenter):
    """The control center whose grounded drones a policy may hold back: a drone held until
    some time takes off no earlier, whatever its pad's availability says. ``discipline`` and
    ``wait_factor`` are the control center's (:class:`~epds.composition.ControlCenter`)."""

    def __init__(self, network, regime, discipline: Discipline = Discipline.FCFS, wait_factor: float | None = None):
        super().__init__(network, regime, discipline, wait_factor)
        self.holds: dict[int, float] = {}

    def _takeoff_s(self, request: _Request, free_s: float, now_s: float) -> float:
        planned = super()._takeoff_s(request, free_s, now_s)
        hold = self.holds.get(request.drone)
        return planned if hold is None else max(planned, hold)

    def hold(self, drone: int, until_s: float, now_s: float) -> Changes:
        """Hold a grounded drone until ``until_s``: its take-off and its stay at the next node
        move later, pushing the stays after it on that pad."""
        self.holds[drone] = max(until_s, self.holds.get(drone, -math.inf))
        booking = self.bookings[drone]
        node = booking.request.node
        changes = Changes({}, {node})
        if booking.takeoff_s < until_s:
            booking.takeoff_s = until_s
            interval = self.nodes[node].interval(drone)
            start = max(interval.start_s, until_s + booking.request.flight_s)
            end = None if interval.end_s is None else start + (interval.end_s - interval.start_s)
            self.nodes[node], _ = self.nodes[node].update(drone, start_s=start, end_s=end)
            changes.takeoffs[drone] = until_s
        return changes.merge(self._settle(node, now_s))

    def took_off(self, drone: int) -> None:
        super().took_off(drone)
        self.holds.pop(drone, None)

    def cancel(self, drone: int, now_s: float) -> Changes:
        self.holds.pop(drone, None)
        return super().cancel(drone, now_s)


class SteppedScheduler(Scheduler):
    """The scheduler run event by event, handing each take-off decision out (:attr:`decision`)
    and waiting for :meth:`decide` before it goes on."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._timers[Point.DECIDE] = self.on_decide
        self.decision: Decision | None = None
        self.ended_s: dict[int, float] = {}
        self.halfwidths: dict[int, float] = {}
        """Half the width, seconds, of the stay a drone in flight is reserved for, where its
        prediction came with an interval (``last_interval_mah``)."""
        self._asks: dict[int, int] = {}

    def next_decision(self) -> Decision | None:
        """Run to the next decision and return it; None once every request has ended."""
        while self.decision is None:
            if not self.step():
                self.finish()
                return None
        return self.decision

    def decide(self, wait_s: float) -> None:
        """Answer the pending decision: take off now (``wait_s`` 0) or wait ``wait_s`` seconds."""
        decision, self.decision = self.decision, None
        drone, now = self.drones[decision.drone], decision.time_s
        if wait_s <= 0.0:
            if not decision.planned:
                drone.token += 1
            Scheduler.depart(self, drone, now)
        elif decision.planned:
            self.apply(self.center.hold(drone.id, now + wait_s, now), now)
            self._asks[drone.id] = self._asks.get(drone.id, 0) + 1
        elif now + wait_s < drone.takeoff_s - EPSILON_S:
            self._ask_at(drone, now + wait_s)

    def waiting(self, drone: DroneState, now_s: float) -> bool:
        """The drone is ready on the ground with a pad granted and a take-off planned later."""
        booking = self.center.bookings.get(drone.id)
        return (not drone.done and not drone.charging and drone.takeoff_planned and booking is not None
                and not booking.airborne and drone.takeoff_s > now_s + EPSILON_S)

    def _ask_at(self, drone: DroneState, time_s: float) -> None:
        token = self._asks.get(drone.id, 0) + 1
        self._asks[drone.id] = token
        self.push(time_s, Point.DECIDE, drone.id, token)

    def ask(self, drone: DroneState, now_s: float) -> None:
        """An early decision for the drone now, if it is waiting."""
        if self.waiting(drone, now_s):
            self._ask_at(drone, now_s)

    def apply(self, changes: Changes, now_s: float) -> None:
        super().apply(changes, now_s)
        for drone_id in changes.takeoffs:
            self.ask(self.drones[drone_id], now_s)

    def depart(self, drone: DroneState, now_s: float) -> None:
        """The planned take-off has come: the policy decides."""
        self.decision = Decision(drone.id, now_s, planned=True)

    def on_decide(self, drone: DroneState, now_s: float, token: int) -> None:
        """An early decision is the policy's, not the simulation's: it does not count as an event."""
        self.events -= 1
        if token == self._asks.get(drone.id) and self.waiting(drone, now_s):
            self.decision = Decision(drone.id, now_s, planned=False)

    def on_predict(self, drone: DroneState, now_s: float, token: int) -> None:
        made = self.predictions.made
        super().on_predict(drone, now_s, token)
        interval = getattr(self.predictor, "last_interval_mah", None)
        if self.predictions.made > made and interval is not None and drone.predicted_mah is not None:
            low, high = (self.backend.recharge_s(drone.id, e) if self.recharges(drone) else 0.0 for e in interval)
            self.halfwidths[drone.id] = max(high - low, 0.0) / 2.0

    def land(self, drone: DroneState, now_s: float) -> None:
        self.halfwidths.pop(drone.id, None)
        super().land(drone, now_s)

    def on_charged(self, drone: DroneState, event) -> None:
        super().on_charged(drone, event)
        self.ask(drone, event.time_s)

    def fail(self, drone: DroneState, reason: str, message: str, now_s: float, flown=None,
             hover_s: float = 0.0) -> None:
        self.ended_s[drone.id] = now_s
        super().fail(drone, reason, message, now_s, flown=flown, hover_s=hover_s)

    def cost(self, time_s: float) -> tuple[float, float, int]:
        """By ``time_s``: the summed delivery time of the released requests (a request still
        under way counts up to ``time_s``, a failed one up to its failure), the energy drawn
        hovering (mAh, flights that ended) and the failed requests."""
        total, hover, failed = 0.0, 0.0, len(self.initial.failures)
        for drone in self.drones.values():
            release = drone.request.release_s
            if release >= time_s:
                continue
            if drone.status == DELIVERED:
                end = drone.legs[-1].landing_s
            else:
                end = self.ended_s.get(drone.id, math.inf)
            total += min(time_s, end) - release
            hover += sum(leg.hover_energy_mah for leg in drone.legs)
            failed += drone.status == FAILED
        return total, hover, failed

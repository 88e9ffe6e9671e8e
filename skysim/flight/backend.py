"""The physics flight backend: segments flown in one PyBullet world under the station rules.

:class:`PhysicsBackend` implements :class:`epds.backend.FlightBackend` over a
:class:`~skysim.flight.fleet.Fleet`: every drone flies concurrently under the fleet's wind,
charges on its pad's CC-CV charger, and its live telemetry is what the energy prediction
reads. Time when nobody flies is not stepped (the fleet advances the batteries only). The
delivery scheduler (:mod:`epds.simulation`) and the dataset campaigns
(:mod:`skysim.campaign.routes`) both fly through it, so both keep the same station rules
(:mod:`skysim.flight.stations`).

It is a holding backend: the caller decides when a drone may land, the physics decides how.

- A drone starts on a free pad of its source node, or in the node's rack when none is free.
- A drone on a pad takes off from it; a drone in the rack from the node's launch bay.
- A drone cruises its lane to a hold point outside the destination's airspace and reports
  ``arrived``, with the time it needs from there to touchdown (so the scheduler can clear it
  for a pad that frees before it would land). Cleared, it flies on once the node's airspace
  is free and nobody holds ahead of it on its lane, to hover over its pad; it descends when
  the pad is empty. A drone on that pad whose stay is over is moved to the rack (and takes
  off from the bay). The time and charge spent holding, at either place, are measured.
- A landed drone charges when told to (:meth:`charge`); the charger's end of charge is the
  ``charged`` event that ends its stay. A drone whose stay is over and that does not take
  off at once stays on its pad (idle) until its take-off or until another drone needs the
  pad; at its destination it leaves (:meth:`leave_pad`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from epds.backend import IN_FLIGHT_PHASES, FlightEvent
from epds.core.events import EventKind, Outcome
from epds.core.telemetry import TELEMETRY_PERIOD_S
from epds.core.units import MAH_PER_AMP_SECOND
from skysim.flight.fleet import Fleet
from skysim.flight.fleet_state import FleetEvent, Mode
from skysim.flight.plan import HOLD_LEG, OVER_PAD_LEG, SegmentPlan, approach_legs, plan_held_segment
from skysim.flight.stations import Airspace, Lanes, Occupancy, Place, Stands

_FLEET_STOPS = frozenset({EventKind.ARRIVED, EventKind.LANDED, EventKind.CRASHED, EventKind.CHARGED})
_EPS = 1e-9
POLL_S = 0.5
"""How often a drone waiting for airspace or lane room looks again (simulated seconds)."""
LAUNCH_PATIENCE_S = 900.0
"""A take-off that waits this long means the station rules locked up: a bug, not an input."""


@dataclass
class _Segment:
    """One segment as the backend flies it."""

    src: str
    dst: str
    payload_g: float
    depart_s: float
    leg: int
    flight_id: int
    plan: SegmentPlan | None = None
    takeoff_s: float = math.nan
    start_mah: float = 0.0
    chunk: int = 0
    arrival_s: float = math.nan
    arrival_mah: float = 0.0
    cleared_pad: int | None = None
    released: bool = False
    over_pad_s: float = math.nan
    over_pad_mah: float = 0.0
    descending: bool = False
    hold_s: float = 0.0
    hold_mah: float = 0.0


class PhysicsBackend:
    """Fly segments in ``fleet``; ``sources`` maps each drone to the node it starts at."""

    name = "physics"
    holds_over_destination = True

    def __init__(self, fleet: Fleet, sources: Mapping[int, str], *, speed_mps: float):
        unknown = sorted(d for d in sources if not 0 <= d < fleet.n)
        if unknown:
            raise ValueError(f"drones {unknown} are not in the fleet of {fleet.n}; number the requests 0..{fleet.n - 1}")
        self.fleet = fleet
        self.layout = fleet.layout
        self.period_s = TELEMETRY_PERIOD_S
        self.speed_mps = float(speed_mps)
        self.airspace = Airspace(self.layout, fleet.plan_settings)
        self.lanes = Lanes(self.layout, fleet.plan_settings)
        self.stands = Stands()
        self.min_hold_s = 2 * fleet.settings.control_dt
        self.idle: set[int] = set()
        self.charging: set[int] = set()
        self.legs: dict[int, int] = {}
        self.flight_ids: dict[int, int] = {}
        self.launches: dict[int, _Segment] = {}
        self.flights: dict[int, _Segment] = {}
        self.finished: dict[int, _Segment] = {}
        self.destroyed: dict[int, str] = {}
        self.aborted: set[int] = set()
        self.outbox: deque[FlightEvent] = deque()
        self.ground_delays: list[float] = []
        self._handlers = {EventKind.ARRIVED: self._on_arrived, EventKind.LANDED: self._on_landed,
                          EventKind.CRASHED: self._on_crashed, EventKind.CHARGED: self._on_charged}
        for drone, node in sorted(sources.items()):
            free = self.stands.free_pads(node, self.layout.node(node).pad_count)
            if free:
                fleet.pads.place(drone, node, free[0])
                self.stands.put(drone, Place.PAD, node, free[0])
                self.idle.add(drone)
            else:
                fleet.pads.retire(drone)
                self.stands.put(drone, Place.RACK, node)

    def label_flight(self, drone_id: int, flight_id: int) -> None:
        """Tag the drone's telemetry from its next segment on with ``flight_id`` (default: the
        drone's id, one flight per drone), its segments counted from 0 again."""
        self.flight_ids[drone_id] = int(flight_id)
        self.legs[drone_id] = 0

    # -- the protocol --------------------------------------------------------------------------

    def start_segment(self, drone_id: int, src: str, dst: str, payload_g: float, depart_s: float) -> None:
        leg = self.legs.get(drone_id, 0)
        self.legs[drone_id] = leg + 1
        segment = _Segment(src, dst, float(payload_g), float(depart_s), leg, self.flight_ids.get(drone_id, drone_id))
        if drone_id in self.destroyed:
            self.outbox.append(FlightEvent(EventKind.CRASHED, drone_id, self.fleet.now, src, dst, 0.0, 0.0,
                                           self.destroyed[drone_id], outcome=Outcome.CRASH))
            return
        if drone_id in self.flights or drone_id in self.launches:
            raise RuntimeError(f"drone {drone_id} is already flying; a segment starts after the last one landed")
        if self.stands.at(drone_id) not in (Place.RACK, Place.PAD) or self.stands.node[drone_id] != src:
            raise RuntimeError(f"drone {drone_id} is not at {src} (it is {self.stands.at(drone_id)} at "
                               f"{self.stands.node.get(drone_id)}); a segment starts where the last one ended")
        self.layout.edge(src, dst)
        self.launches[drone_id] = segment

    def advance(self, until_s: float) -> FlightEvent | None:
        """Landings go first: launches wait until the caller has handled everything due
        now (a drone it clears to land at this instant gets the pad and the airspace)."""
        while True:
            self._try_releases()
            if self.outbox:
                return self.outbox.popleft()
            now = self.fleet.now
            if until_s <= now + _EPS:
                return None
            self._try_launches()
            if self.outbox:
                return self.outbox.popleft()
            wake = self._wake_s()
            if not self.flights and not self.fleet.energy.charging.any() and not math.isfinite(wake):
                if math.isfinite(until_s):
                    self._run(until_s)
                    continue
                return None
            self._run(min(until_s, wake))

    def telemetry(self, drone_id: int) -> dict[str, np.ndarray]:
        segment = self.flights.get(drone_id) or self.finished.get(drone_id)
        if segment is None or segment.plan is None:
            raise RuntimeError(f"drone {drone_id} has flown no segment in this run")
        rows = self.fleet.log.since(segment.chunk, drone_id)
        keep = np.isin(rows["phase"].astype(str), IN_FLIGHT_PHASES) & \
            (rows["time_ms"] >= round(segment.takeoff_s * 1000) - 1)
        return {name: column[keep] for name, column in rows.items()}

    def departure_s(self, drone_id: int) -> float | None:
        segment = self.flights.get(drone_id)
        return None if segment is None else segment.takeoff_s

    def hover_energy_mah(self, drone_id: int, seconds: float) -> float:
        """Charge for ``seconds`` at the drone's last measured current (it is hovering)."""
        return float(max(self.fleet.energy.current[drone_id], 0.0)) * seconds * MAH_PER_AMP_SECOND

    def recharge_s(self, drone_id: int, energy_mah: float) -> float:
        """The pad charger's time for a cell ``energy_mah`` below the charge it took off with."""
        return self.fleet.pads.charge_time_s(drone_id, start_mah_below=energy_mah)

    def charge(self, drone_id: int, energy_mah: float, now_s: float) -> float:
        """Plug the drone into its pad; the charge time comes from its cell as it is now."""
        if self.stands.at(drone_id) != Place.PAD:
            raise RuntimeError(f"drone {drone_id} is not on a pad; only a landed drone can charge")
        self.idle.discard(drone_id)
        self.charging.add(drone_id)
        self.fleet.pads.start_charging(drone_id)
        return max(self.fleet.pads.charge_end_s(drone_id) - now_s, 0.0)

    def land(self, drone_id: int, pad: int, now_s: float) -> None:
        segment = self.flights.get(drone_id)
        if segment is None:
            if drone_id in self.destroyed or drone_id in self.aborted:
                return
            raise RuntimeError(f"drone {drone_id} is not flying; only an arrived drone can be cleared to land")
        if not 0 <= pad < self.layout.node(segment.dst).pad_count:
            raise ValueError(f"node {segment.dst} has no pad {pad}")
        segment.cleared_pad = int(pad)
        self._try_releases()

    def leave_pad(self, drone_id: int, now_s: float, final: bool) -> None:
        launch = self.launches.pop(drone_id, None) if final else None
        if launch is not None:
            self.legs[drone_id] -= 1
        place = self.stands.at(drone_id)
        if place == Place.PAD:
            self.fleet.pads.stop_charging(drone_id)
            if final:
                self._stow(drone_id)
                self.stands.put(drone_id, Place.GONE)
            else:
                self.idle.add(drone_id)
        elif place == Place.RACK and final:
            self.stands.put(drone_id, Place.GONE)
        self._try_releases()

    def abort(self, drone_id: int, now_s: float) -> None:
        self.aborted.add(drone_id)
        self.launches.pop(drone_id, None)
        if drone_id in self.flights and self.fleet.state.mode[drone_id] == Mode.FLYING:
            self.fleet.judge.take_down(drone_id, "given up by the scheduler: battery exhausted holding")
            self._forget_flight(drone_id)

    # -- what the physics does ---------------------------------------------------------------

    def _run(self, until_s: float) -> None:
        until = None if not math.isfinite(until_s) else until_s
        for event in self.fleet.run(until_s=until, stop_on=_FLEET_STOPS):
            handler = self._handlers.get(event.kind)
            if handler is not None:
                handler(event)

    def _on_arrived(self, event: FleetEvent) -> None:
        drone = event.drone
        segment = self.flights.get(drone)
        if segment is None or drone in self.aborted:
            return
        if segment.released:
            segment.over_pad_s = event.time_s
            segment.over_pad_mah = self.fleet.energy.total_drawn_mah(drone)
            self._try_descents()
            return
        segment.arrival_s = event.time_s
        segment.arrival_mah = self.fleet.energy.total_drawn_mah(drone)
        self.outbox.append(FlightEvent(EventKind.ARRIVED, drone, event.time_s, segment.src, segment.dst,
                                       event.time_s - segment.takeoff_s,
                                       segment.arrival_mah - segment.start_mah, event.detail,
                                       approach_s=self._approach_s(drone)))

    def _approach_s(self, drone: int) -> float:
        """From the hold point to touchdown on pad 0 of the destination, if cleared now."""
        fleet = self.fleet
        plan = approach_legs(self.layout, fleet.flight_plan(drone), 0, fleet.airframe.rest_height_m,
                             fleet.plan_settings)
        return sum(leg.duration for leg in plan.legs[HOLD_LEG + 1:-1])

    def _on_landed(self, event: FleetEvent) -> None:
        drone = event.drone
        segment = self.flights.pop(drone)
        self.airspace.leave(segment.dst, drone)
        self.stands.put(drone, Place.PAD, segment.dst, segment.cleared_pad)
        self.finished[drone] = segment
        drawn = self.fleet.energy.total_drawn_mah(drone) - segment.start_mah
        airborne = event.time_s - segment.takeoff_s
        delay = max(segment.takeoff_s - segment.depart_s, 0.0)
        self.ground_delays.append(delay)
        self.outbox.append(FlightEvent(EventKind.LANDED, drone, event.time_s, segment.src, segment.dst,
                                       airborne - segment.hold_s, drawn - segment.hold_mah, event.detail,
                                       segment.hold_s, segment.hold_mah, delay))

    def _on_charged(self, event: FleetEvent) -> None:
        drone = event.drone
        self.charging.discard(drone)
        if self.stands.at(drone) != Place.PAD:
            return
        self.idle.add(drone)
        node = self.stands.node[drone]
        self.outbox.append(FlightEvent(EventKind.CHARGED, drone, event.time_s, node, node, 0.0, 0.0, event.detail))

    def _on_crashed(self, event: FleetEvent) -> None:
        drone = event.drone
        segment = self.flights.get(drone)
        if drone in self.aborted:
            self.stands.put(drone, Place.GONE)
            return
        if segment is None:
            node = self.stands.node.get(drone)
            self.destroyed[drone] = f"destroyed on its pad at {node}: {event.detail}"
            self.idle.discard(drone)
            self.stands.put(drone, Place.GONE)
            if drone in self.charging:
                self.charging.discard(drone)
                self.outbox.append(FlightEvent(EventKind.CHARGED, drone, event.time_s, node, node, 0.0, 0.0,
                                               self.destroyed[drone]))
            return
        drawn = self.fleet.energy.total_drawn_mah(drone) - segment.start_mah
        hold_s, hold_mah = segment.hold_s, segment.hold_mah
        if not segment.released and math.isfinite(segment.arrival_s):
            hold_s = event.time_s - segment.arrival_s
            hold_mah = self.fleet.energy.total_drawn_mah(drone) - segment.arrival_mah
        self._forget_flight(drone)
        self.finished[drone] = segment
        self.outbox.append(FlightEvent(EventKind.CRASHED, drone, event.time_s, segment.src, segment.dst,
                                       event.time_s - segment.takeoff_s - hold_s, drawn - hold_mah,
                                       f"{event.detail} ({event.node})", hold_s, hold_mah,
                                       max(segment.takeoff_s - segment.depart_s, 0.0), outcome=event.outcome))

    def _forget_flight(self, drone: int) -> None:
        segment = self.flights.pop(drone, None)
        self.stands.put(drone, Place.GONE)
        if segment is None:
            return
        self.airspace.leave(segment.dst, drone)
        self.airspace.leave(segment.src, drone)
        self.lanes.leave(segment.src, segment.dst, drone)

    # -- station rules ---------------------------------------------------------------------------

    def _wake_s(self) -> float:
        """When a waiting launch or release may become possible by time alone."""
        now = self.fleet.now
        times = [s.depart_s for s in self.launches.values()] + self.airspace.release_times()
        waiting = any(s.depart_s <= now + _EPS for s in self.launches.values()) or any(
            s.cleared_pad is not None and not s.released for s in self.flights.values())
        if waiting:
            times.append(now + POLL_S)
        return min((t for t in times if t > now + _EPS), default=math.inf)

    def _stow(self, drone: int) -> None:
        """Take a drone off its pad into the station's rack (out of the world)."""
        self.fleet.pads.stop_charging(drone)
        self.fleet.pads.retire(drone)
        self.idle.discard(drone)
        self.stands.put(drone, Place.RACK, self.stands.node[drone])

    def _try_launches(self) -> None:
        now = self.fleet.now
        for drone in sorted(self.launches, key=lambda d: (self.launches[d].depart_s, d)):
            segment = self.launches[drone]
            if segment.depart_s > now + _EPS:
                continue
            if now - segment.depart_s > LAUNCH_PATIENCE_S:
                raise RuntimeError(f"drone {drone} has waited {now - segment.depart_s:.0f} s to take off from "
                                   f"{segment.src} for {segment.dst}; the station rules have locked up")
            pad = self.stands.pad[drone] if self.stands.at(drone) == Place.PAD else None
            back = self.lanes.room(segment.src, segment.dst, pad or 0)
            if back is None:
                continue
            plan = plan_held_segment(self.layout, segment.src, segment.dst, pad, self.speed_mps,
                                     self.fleet.airframe.rest_height_m, self.fleet.plan_settings, back)
            path = self.airspace.occupancy(segment.src, plan.legs[:HOLD_LEG], now)
            if not self.airspace.is_free(segment.src, path, drone, now):
                continue
            del self.launches[drone]
            self._launch(drone, segment, plan, pad, path, back, now)

    def _launch(self, drone: int, segment: _Segment, plan: SegmentPlan, pad: int | None, path: Occupancy,
                back_m: float, now: float) -> None:
        fleet = self.fleet
        if pad is None:
            fleet.pads.place_in_bay(drone, segment.src, plan.legs[0].start)
        fleet.pads.stop_charging(drone)
        self.idle.discard(drone)
        fleet.pads.set_payload(drone, segment.payload_g)
        segment.chunk = fleet.log.chunk_count
        fleet.schedule_plan(drone, plan, now, flight_id=segment.flight_id, segment=segment.leg, hold_leg=HOLD_LEG)
        segment.plan = plan
        segment.takeoff_s = now
        segment.start_mah = fleet.energy.total_drawn_mah(drone)
        self.airspace.take(segment.src, drone, path)
        self.lanes.join(segment.src, segment.dst, drone, back_m)
        self.flights[drone] = segment
        self.stands.put(drone, Place.AIR)

    def _try_releases(self) -> None:
        self._try_descents()
        now = self.fleet.now
        for drone, segment in sorted(self.flights.items(), key=lambda item: item[1].arrival_s):
            if segment.released or segment.cleared_pad is None or not self.fleet.pads.holding(drone):
                continue
            if not self.lanes.is_first(segment.src, segment.dst, drone):
                continue
            plan = approach_legs(self.layout, self.fleet.flight_plan(drone), segment.cleared_pad,
                                 self.fleet.airframe.rest_height_m, self.fleet.plan_settings)
            path = self.airspace.occupancy(segment.dst, plan.legs[HOLD_LEG + 1:], now, held_from=1)
            if not self.airspace.is_free(segment.dst, path, drone, now):
                continue
            self._release(drone, segment, plan, path, now)

    def _try_descents(self) -> None:
        """Drones hovering over their pad descend once it is empty; an occupant whose stay
        is over (idle, or waiting to take off) goes to the rack to make room."""
        now = self.fleet.now
        for drone, segment in list(self.flights.items()):
            if not segment.released or segment.descending or not self.fleet.pads.holding(drone):
                continue
            occupant = self.stands.occupant(segment.dst, segment.cleared_pad)
            if occupant is not None:
                if occupant not in self.idle and occupant not in self.launches:
                    continue
                self._stow(occupant)
            self.fleet.pads.open_hold(drone)
            segment.descending = True
            settled = segment.over_pad_s + self.fleet.plan_settings.hover_s
            if now - settled >= self.min_hold_s:
                segment.hold_s += now - settled
                segment.hold_mah += (self.fleet.energy.total_drawn_mah(drone) - segment.over_pad_mah) * \
                    (now - settled) / max(now - segment.over_pad_s, _EPS)

    def _release(self, drone: int, segment: _Segment, plan: SegmentPlan, path: Occupancy, now: float) -> None:
        fleet = self.fleet
        fleet.pads.release_hold(drone, plan, OVER_PAD_LEG)
        segment.released = True
        occupant = self.stands.occupant(segment.dst, segment.cleared_pad)
        if occupant in self.idle:
            self._stow(occupant)
        if now - segment.arrival_s >= self.min_hold_s:
            segment.hold_s = now - segment.arrival_s
            segment.hold_mah = fleet.energy.total_drawn_mah(drone) - segment.arrival_mah
        self.lanes.leave(segment.src, segment.dst, drone)
        self.airspace.take(segment.dst, drone, path)

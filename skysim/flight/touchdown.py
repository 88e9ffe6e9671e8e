"""How a flight ends: a landing on the pad, a landing beside it or away from the roof, or a
crash into what a drone may not touch (found by :mod:`skysim.flight.contacts`).

The fleet asks at each controller update, for all flying drones at once; a drone judged down
stops its motors and rests on its pad, a wrecked one leaves the world.
"""

from __future__ import annotations

import numpy as np

from epds.core.events import EventKind, Outcome
from epds.core.flight_plan import PlanSettings
from epds.core.layout import CityLayout
from skysim.energy.system import EnergySystem
from skysim.flight.contacts import ContactMonitor
from skysim.flight.departures import Departures
from skysim.flight.fleet_state import FLYING, WRECKED, FleetEvent, FleetState, Mode
from skysim.flight.plan import ReferenceTracker
from skysim.vehicle.control import matrix_to_euler, quat_to_matrix
from skysim.vehicle.motors import MotorBank
from skysim.world.physics import World


class TouchdownJudge:
    """Landings, failed landings and crashes of the drones in ``state``."""

    def __init__(self, state: FleetState, layout: CityLayout, plan_settings: PlanSettings, world: World,
                 tracker: ReferenceTracker, motors: MotorBank, departures: Departures, energy: EnergySystem):
        self.state = state
        self.layout = layout
        self.plan_settings = plan_settings
        self.world = world
        self.contacts = ContactMonitor(world)
        self.tracker = tracker
        self.motors = motors
        self.departures = departures
        self.energy = energy

    def touchdowns(self, flying: np.ndarray, t: float, pos: np.ndarray, vel: np.ndarray) -> np.ndarray | None:
        """Drones on their landing leg that are down (or out of time) stop their motors;
        returns a mask over ``flying`` of those that landed, or None."""
        final = self.tracker.on_final_leg[flying]
        if not final.any():
            return None
        ps = self.plan_settings
        height = pos[:, 2] - self.tracker.p1[flying, 2]
        slow = np.abs(vel[:, 2]) < ps.touchdown_speed_mps
        down = final & (((height < ps.touchdown_height_m) & slow) | (t >= self.tracker.t1[flying]))
        if not down.any():
            return None
        for d in flying[down]:
            self._touch_down(int(d), t)
        return down

    def _touch_down(self, drone: int, t: float) -> None:
        """The drone is down (or out of time on its landing leg): a landing if it is over its
        pad, else a failed one, beside the pad or away from the roof."""
        plan = self.tracker.plans[drone]
        x, y = self.state.pos[drone, 0], self.state.pos[drone, 1]
        pad = self.layout.node(plan.dst).pads[plan.dst_pad].position
        miss = float(np.hypot(x - pad[0], y - pad[1]))
        if miss <= self.layout.pad_radius:
            self._land(drone, t, miss)
            return
        roof = self.layout.building_of(plan.dst)
        outcome = Outcome.OFF_PAD if roof.covers(x, y) else Outcome.BLOWN_AWAY
        where = f"on {plan.dst}'s roof" if outcome == Outcome.OFF_PAD else f"off {plan.dst}'s roof"
        self._crash(drone, t, f"came down {miss * 100:.1f} cm from pad {plan.dst_pad} centre ({where}; the pad's "
                              f"radius is {self.layout.pad_radius * 100:.0f} cm)", outcome)

    def _land(self, drone: int, t: float, miss: float) -> None:
        state = self.state
        plan = self.tracker.plans[drone]
        x, y = state.pos[drone, 0], state.pos[drone, 1]
        rest = (x, y, plan.legs[-1].end[2])
        yaw = float(matrix_to_euler(state.rot[drone:drone + 1])[0, 2])
        self.world.place(drone, rest, yaw=yaw)
        state.rot[drone] = quat_to_matrix(np.array([[0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]]))[0]
        state.pos[drone], state.vel[drone] = rest, 0.0
        self.motors.stop(drone)
        self.tracker.clear(drone)
        state.set_place(drone, Mode.ON_PAD, plan.dst, plan.dst_pad)
        state.events.append(FleetEvent(t, drone, EventKind.LANDED, plan.dst,
                                       f"{miss * 100:.1f} cm from pad {plan.dst_pad} centre"))

    def crash_on_contact(self) -> bool:
        """Crash every drone touching what it may not touch; True if any crashed."""
        mode = self.state.mode
        crashed = self.contacts.crashes(mode == FLYING, mode == WRECKED, self._allowed_building)
        for drone, what in crashed.items():
            self._crash(drone, self.state.now, what)
        return bool(crashed)

    def _allowed_building(self, drone: int) -> str | None:
        """The building the drone may touch now: its pad's, or its take-off's or landing's."""
        state = self.state
        if state.mode[drone] != Mode.FLYING:
            return None if state.node[drone] is None else self.layout.node(state.node[drone]).building
        phase = self.tracker.leg(drone).phase
        plan = self.tracker.plans[drone]
        if phase == "takeoff":
            return self.layout.node(plan.src).building
        if phase in ("descend", "landing"):
            return self.layout.node(plan.dst).building
        return None

    def take_down(self, drone: int, reason: str) -> None:
        """End a flying drone's flight where it is (given up by its operator): a crash."""
        if self.state.mode[drone] == Mode.FLYING:
            self._crash(drone, self.state.now, reason)

    def _crash(self, drone: int, t: float, what: str, outcome: Outcome = Outcome.CRASH) -> None:
        state = self.state
        where = state.node[drone]
        if self.tracker.plans[drone] is not None:
            plan = self.tracker.plans[drone]
            where = where or f"{plan.src}-{plan.dst}"
        state.set_mode(drone, Mode.WRECKED)
        self.energy.charging[drone] = False
        self.motors.stop(drone)
        self.tracker.clear(drone)
        self.departures.cancel(drone)
        self.world.remove_from_play(drone)
        state.events.append(FleetEvent(t, drone, EventKind.CRASHED, where, what, outcome))

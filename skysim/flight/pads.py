"""The fleet's drones at their pads: put on a pad or a launch bay, loaded, charged, held
before a pad, and taken out of the world.

Everything here happens to one drone between the fleet's controller updates; the fleet
itself (:mod:`skysim.flight.fleet`) only flies them.
"""

from __future__ import annotations

import numpy as np

from epds.core.layout import CityLayout
from skysim.energy.system import EnergySystem
from skysim.flight.fleet_state import FLYING, ON_PAD, FleetState, Mode
from skysim.flight.plan import ReferenceTracker, SegmentPlan
from skysim.vehicle.airframe import Airframe
from skysim.world.physics import World


class Pads:
    """Placement, payload, charging, holds and retirement of the drones in ``state``.

    With ``pads_feed_drones`` a pad's charger powers the drone resting on it; without (a
    replayed log's floor), the electronics drain the cell there too.
    """

    def __init__(self, state: FleetState, layout: CityLayout, airframe: Airframe, world: World,
                 energy: EnergySystem, tracker: ReferenceTracker, *, pads_feed_drones: bool):
        self.state = state
        self.layout = layout
        self.airframe = airframe
        self.world = world
        self.energy = energy
        self.tracker = tracker
        self.pads_feed_drones = pads_feed_drones

    def place(self, drone: int, node: str, pad: int = 0) -> None:
        """Put a drone at rest on a pad (before it flies)."""
        pads = self.layout.node(node).pads
        if not 0 <= pad < len(pads):
            raise ValueError(f"node {node} has {len(pads)} pad(s); pad {pad} does not exist")
        x, y, z = pads[pad].position
        self._put(drone, node, pad, (x, y, z + self.airframe.rest_height_m))

    def place_in_bay(self, drone: int, node: str, position) -> None:
        """Bring a drone out of the station's rack to the launch bay beside ``node``'s roof;
        it must take off at once (nothing holds it up there)."""
        self._put(drone, node, -1, position)

    def _put(self, drone: int, node: str, pad: int, position) -> None:
        state = self.state
        if drone in self.world.out_of_play:
            self.world.return_to_play(drone, float(state.mass[drone]))
        self.world.place(drone, position)
        state.pos[drone] = position
        state.vel[drone] = 0.0
        state.set_place(drone, Mode.ON_PAD, node, pad)

    def set_payload(self, drone: int, payload_g: float) -> None:
        state = self.state
        if state.mode[drone] == Mode.FLYING:
            raise RuntimeError(f"drone {drone} is flying; load its package on a pad")
        self.airframe.check_payload(payload_g)
        state.payload_g[drone] = payload_g
        state.mass[drone] = self.airframe.mass_kg + payload_g / 1000.0
        self.world.set_mass(drone, float(state.mass[drone]))

    def require_on_pad(self, drone: int) -> None:
        if self.state.mode[drone] != Mode.ON_PAD:
            raise RuntimeError(f"drone {drone} is not on a pad; it cannot take off")

    def start_charging(self, drone: int) -> None:
        """Plug a drone on its pad into the pad's charger; it charges until full (a
        ``charged`` event) or until :meth:`stop_charging`."""
        if self.state.mode[drone] != Mode.ON_PAD:
            raise RuntimeError(f"drone {drone} must be on a pad to charge")
        self.energy.charging[drone] = True

    def stop_charging(self, drone: int) -> None:
        """Unplug a charging drone (it stays on its pad); nothing happens to one not charging."""
        self.energy.charging[drone] = False

    def charge_end_s(self, drone: int) -> float:
        """When the drone's pad charger will have filled it, from its cell as it is: the
        batteries advance at each telemetry instant, so a charge counts from the last one and
        ends at one."""
        return self.state.last_sample_s + self.energy.charge_time_s(drone)

    def charge_time_s(self, drone: int, start_mah_below: float) -> float:
        """Simulated seconds the drone's pad charger needs to fill it from rest ``start_mah_below``
        mAh under the charge it last took off with (the estimate for a drone still flying)."""
        return self.energy.charge_time_s(drone, below_takeoff_mah=start_mah_below)

    def drawing_nothing(self) -> np.ndarray:
        """Drones whose cells give no current: wrecked, switched off out of the world, or on a
        powered pad between charges (the charger's power path feeds the electronics)."""
        mode = self.state.mode
        off = mode != FLYING
        charging = self.energy.charging
        if not self.pads_feed_drones:
            off &= mode != ON_PAD
        elif charging.any():
            off &= ~(charging & (mode == ON_PAD))
        return off

    def release_hold(self, drone: int, plan: SegmentPlan, next_hold_leg: int = -1) -> None:
        """Let a drone holding for its pad fly on along ``plan`` (its held plan with the legs
        after the hold, see :func:`skysim.flight.plan.approach_legs`), holding again on
        ``next_hold_leg``."""
        if self.state.mode[drone] != Mode.FLYING or self.tracker.gate[drone] < 0:
            raise RuntimeError(f"drone {drone} is not flying a held plan; nothing to release")
        self.tracker.release(drone, plan, self.state.now, next_hold_leg)

    def open_hold(self, drone: int) -> None:
        """Let a drone holding (or about to hold) on a leg go on at once."""
        self.tracker.open_gate(drone, self.state.now)

    def holding(self, drone: int) -> bool:
        """The drone has reached the leg it holds on."""
        return self.tracker.holding(drone)

    def retire(self, drone: int) -> None:
        """Take a drone off its pad and out of the world (it leaves, or waits in the station's
        rack). It is switched off there: a Crazyflie has no sleep mode, and its electronics
        would drain a full pack in under an hour of waiting; it is switched on again when it
        is placed for its next take-off."""
        state = self.state
        if state.mode[drone] == Mode.FLYING:
            raise RuntimeError(f"drone {drone} is flying; it can leave only from a pad")
        self.world.remove_from_play(drone)
        self.energy.charging[drone] = False
        state.set_place(drone, Mode.PARKED)
        state.logging[drone] = False

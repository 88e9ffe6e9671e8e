"""Several drones flying segments at once in one world.

The fleet owns the clock and each drone's mode, and drives one controller update at a time:
read the flying drones from Bullet, compute references, drag, control and motors for all of
them in array operations, and step the world. What else happens to a drone is the work of
the parts it composes: the energy system (cells, power, chargers, sensor;
:mod:`skysim.energy.system`), the contact monitor (:mod:`skysim.flight.contacts`) and the
telemetry log (:mod:`skysim.flight.telemetry_log`). Time when nobody flies is not stepped in
Bullet: batteries on pads advance in 100 ms steps.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from epds.core.cell import CellParams, load_cell_params
from epds.core.drone import Build, load_build
from epds.core.events import EventKind, Outcome
from epds.core.flight_plan import PlanSettings, load_plan_settings
from epds.core.layout import CityLayout
from skysim.energy.charger import Charger
from skysim.energy.power import PowerModel
from skysim.energy.system import EnergySystem
from skysim.flight.contacts import ContactMonitor
from skysim.flight.departures import Departure, Departures
from skysim.flight.plan import Leg, ReferenceTracker, SegmentPlan, plan_segment
from skysim.flight.telemetry_log import TelemetryLog
from skysim.vehicle.aero import BodyDrag
from skysim.vehicle.airframe import Airframe
from skysim.vehicle.build import build_airframe, build_power
from skysim.vehicle.control import CascadedController, ControlGains, load_control_gains, matrix_to_euler, quat_to_matrix
from skysim.vehicle.motors import MotorBank, MotorSpread, load_motor_spread
from skysim.vehicle.rotor import RotorAero, SurfaceBelow
from skysim.world.physics import World
from skysim.world.settings import PhysicsSettings, load_physics_settings
from skysim.world.wake import RotorWakes
from skysim.world.wind import NoWind, WindField


class Mode(IntEnum):
    """Where a drone is: out of the world (switched off), flying, on a pad, or wrecked."""

    PARKED = 0
    FLYING = 1
    ON_PAD = 2
    WRECKED = 3


_PARKED, _FLYING, _ON_PAD, _WRECKED = (int(mode) for mode in Mode)
"""The modes as plain ints for array comparisons: numpy compares an IntEnum member several
times slower than an int, and the fleet compares its modes at every controller update."""


@dataclass(frozen=True)
class FleetEvent:
    """Something that happened to a drone in the physics (see :class:`EventKind`)."""

    time_s: float
    drone: int
    kind: EventKind
    node: str | None
    detail: str = ""
    outcome: Outcome | None = None
    """For a ``crashed`` event: a crash, or a landing beside the pad or away from the roof."""


class Fleet:
    """``n_drones`` quadrotors in one city; schedule segments, run, read telemetry.

    ``seed`` drives sensor noise; ``cell_seed`` (default: derived from ``seed``) draws the
    drones' cells and, from a stream of its own, their motors' spread (``motor_spread``,
    default ``assets/drones/spread.toml``), so the same physical drones can fly several runs. ``build`` (default: the
    paper's drone, ``assets/drones/builds.toml``) gives the airframe with its decks, the
    electronics' current and the cell; ``airframe``, ``power`` and ``cell_params`` override
    its parts. ``charge_time_scale`` (default from ``assets/charging.toml``: 1.0, real time)
    speeds the pads' chargers up. Pads are powered chargers (``pads_feed_drones``): a drone
    resting on one draws nothing from its cell; a replayed log's floor is not, so there the
    electronics drain the cell as on the real drone.
    """

    def __init__(self, layout: CityLayout, n_drones: int, *, seed: int = 0,
                 wind: WindField | None = None, airframe: Airframe | None = None,
                 settings: PhysicsSettings | None = None, gains: ControlGains | None = None,
                 plan_settings: PlanSettings | None = None, cell_params: CellParams | None = None,
                 power: PowerModel | None = None, charger: Charger | None = None,
                 initial_voltage: float = 4.15, cell_seed: int | None = None,
                 charge_time_scale: float | None = None, build: Build | None = None,
                 motor_spread: MotorSpread | None = None, pads_feed_drones: bool = True):
        if n_drones < 1:
            raise ValueError(f"a fleet needs at least one drone, got {n_drones}")
        self.layout = layout
        self.n = n_drones
        self.pads_feed_drones = pads_feed_drones
        self.build = build or load_build()
        self.airframe = airframe or build_airframe(self.build)
        self.settings = settings or load_physics_settings()
        self.plan_settings = plan_settings or load_plan_settings()
        self.wind = wind or NoWind()
        cell_seq, sensor_seq = np.random.SeedSequence(seed).spawn(2)
        if cell_seed is not None:
            cell_seq = np.random.SeedSequence(cell_seed)
        motor_rng = np.random.default_rng(cell_seq.spawn(1)[0])
        kf_factor, motor_power_factor = (motor_spread or load_motor_spread()).draw(n_drones, motor_rng)
        cell_params = cell_params or load_cell_params(self.build.cell_path())
        power = power or build_power(self.build)
        s = self.settings
        self.rotor = RotorAero(self.airframe, s.air_density_kgpm3)
        self.energy = EnergySystem(n_drones, cell_params=cell_params, power=power,
                                   charger=charger or Charger.for_pads(power.electronics_current_a, charge_time_scale),
                                   rotor=self.rotor,
                                   cell_rng=np.random.default_rng(cell_seq),
                                   sensor_rng=np.random.default_rng(sensor_seq),
                                   initial_voltage=initial_voltage,
                                   period_s=s.steps_per_telemetry * s.dt,
                                   motor_power_factor=motor_power_factor)
        self.world = World(layout, self.airframe, s, n_drones)
        self.contacts = ContactMonitor(self.world)
        self.log = TelemetryLog()
        self.motors = MotorBank(self.airframe, n_drones, kf_factor)
        self.drag = BodyDrag(self.airframe, s.air_density_kgpm3)
        self.wakes = RotorWakes(self.airframe, self.rotor)
        self.surfaces = SurfaceBelow(layout)
        self.controller = CascadedController(gains or load_control_gains(), self.airframe,
                                             n_drones, s.control_dt, s.gravity_mps2)
        self.tracker = ReferenceTracker(n_drones)

        self.step_count = 0
        self.mode = np.full(n_drones, Mode.PARKED)
        self.mass = np.full(n_drones, self.airframe.mass_kg)
        self.payload_g = np.zeros(n_drones)
        self.node: list[str | None] = [None] * n_drones
        self.pad: list[int | None] = [None] * n_drones
        self.pos = np.zeros((n_drones, 3))
        self.vel = np.zeros((n_drones, 3))
        self.rot = np.tile(np.eye(3), (n_drones, 1, 1))
        self.distance = np.zeros(n_drones)
        self.course = np.zeros(n_drones)
        self.flight_id = np.full(n_drones, -1)
        self.segment = np.zeros(n_drones, dtype=int)
        self.logging = np.zeros(n_drones, dtype=bool)
        self.departures = Departures(n_drones, s.dt)
        self.events: list[FleetEvent] = []
        self._flying_cache: np.ndarray | None = None
        self.yaw_ref = np.zeros(n_drones)
        self._window_steps = 0
        self._dt = s.dt
        self._decimation = s.control_decimation
        self._steps_per_sample = s.steps_per_telemetry
        self._wind_now: tuple[int, np.ndarray, np.ndarray] | None = None

    # -- set-up -----------------------------------------------------------------------------

    @property
    def now(self) -> float:
        return self.step_count * self._dt

    @property
    def current(self) -> np.ndarray:
        """Each drone's battery current at the last telemetry instant (A; negative charging)."""
        return self.energy.current

    @property
    def v_terminal(self) -> np.ndarray:
        """Each drone's true terminal voltage at the last telemetry instant."""
        return self.energy.v_terminal

    def drawn_mah(self, drone: int) -> float:
        """Charge the drone has drawn since the fleet began (charging counts negative)."""
        return float(self.energy.drawn_mah[drone])

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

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
        if drone in self.world.out_of_play:
            self.world.return_to_play(drone, float(self.mass[drone]))
        self.world.place(drone, position)
        self.pos[drone] = position
        self.vel[drone] = 0.0
        self.node[drone], self.pad[drone] = node, pad
        self.mode[drone] = Mode.ON_PAD

    def set_payload(self, drone: int, payload_g: float) -> None:
        if self.mode[drone] == Mode.FLYING:
            raise RuntimeError(f"drone {drone} is flying; load its package on a pad")
        self.airframe.check_payload(payload_g)
        self.payload_g[drone] = payload_g
        self.mass[drone] = self.airframe.mass_kg + payload_g / 1000.0
        self.world.set_mass(drone, float(self.mass[drone]))

    def schedule(self, drone: int, dst: str, depart_s: float, *, speed: float | None = None,
                 dst_pad: int = 0, flight_id: int = 0, segment: int = 0,
                 cruise_altitude: float | None = None) -> SegmentPlan:
        """Plan the drone's next segment from its current pad; it takes off at ``depart_s``."""
        plan = self.plan(drone, dst, speed=speed, dst_pad=dst_pad,
                         cruise_altitude=cruise_altitude)
        return self.schedule_plan(drone, plan, depart_s, flight_id=flight_id, segment=segment)

    def plan(self, drone: int, dst: str, *, speed: float | None = None, dst_pad: int = 0,
             cruise_altitude: float | None = None) -> SegmentPlan:
        """The plan the drone would fly from its current pad to ``dst`` (nothing scheduled)."""
        self._require_on_pad(drone)
        return plan_segment(self.layout, self.node[drone], dst, self.pad[drone], dst_pad,
                            speed or self.plan_settings.cruise_speed_mps,
                            self.airframe.rest_height_m, self.plan_settings, cruise_altitude)

    def schedule_plan(self, drone: int, plan: SegmentPlan, depart_s: float, *,
                      flight_id: int = 0, segment: int = 0, hold_leg: int = -1) -> SegmentPlan:
        """Fly a prepared plan (which must start from the drone's pad) from ``depart_s``.

        With ``hold_leg``, the drone stops on that leg (an ``arrived`` event) until
        :meth:`release_hold` gives it the rest of its plan.
        """
        self._require_on_pad(drone)
        if plan.src != self.node[drone] or plan.src_pad != self.pad[drone]:
            raise ValueError(f"plan starts at {plan.src} pad {plan.src_pad}, but drone {drone}"
                             f" is at {self.node[drone]} pad {self.pad[drone]}")
        self.departures.add(drone, Departure(max(depart_s, self.now), plan, flight_id, segment, hold_leg))
        self.flight_id[drone] = flight_id
        self.segment[drone] = segment
        self.logging[drone] = True
        return plan

    def _require_on_pad(self, drone: int) -> None:
        if self.mode[drone] != Mode.ON_PAD:
            raise RuntimeError(f"drone {drone} is not on a pad; it cannot take off")

    def start_charging(self, drone: int) -> None:
        """Plug a drone on its pad into the pad's charger; it charges until full (a
        ``charged`` event) or until :meth:`stop_charging`."""
        if self.mode[drone] != Mode.ON_PAD:
            raise RuntimeError(f"drone {drone} must be on a pad to charge")
        self.energy.charging[drone] = True

    def stop_charging(self, drone: int) -> None:
        """Unplug a charging drone (it stays on its pad); nothing happens to one not charging."""
        self.energy.charging[drone] = False

    def charge_end_s(self, drone: int) -> float:
        """When the drone's pad charger will have filled it, from its cell as it is: the
        batteries advance at each telemetry instant, so a charge counts from the last one and
        ends at one."""
        last_sample_s = (self.step_count - self._window_steps) * self.settings.dt
        return last_sample_s + self.energy.charge_time_s(drone)

    def charge_time_s(self, drone: int, start_mah_below: float) -> float:
        """Simulated seconds the drone's pad charger needs to fill it from rest ``start_mah_below``
        mAh under the charge it last took off with (the estimate for a drone still flying)."""
        return self.energy.charge_time_s(drone, below_takeoff_mah=start_mah_below)

    def release_hold(self, drone: int, plan: SegmentPlan, next_hold_leg: int = -1) -> None:
        """Let a holding drone fly on along ``plan`` (its held plan with the legs after the
        hold, see :func:`skysim.flight.plan.approach_legs`), holding again on ``next_hold_leg``."""
        if self.mode[drone] != Mode.FLYING or self.tracker.gate[drone] < 0:
            raise RuntimeError(f"drone {drone} is not flying a held plan; nothing to release")
        self.tracker.release(drone, plan, self.now, next_hold_leg)

    def open_hold(self, drone: int) -> None:
        """Let a drone holding (or about to hold) on a leg go on at once."""
        self.tracker.open_gate(drone, self.now)

    def holding(self, drone: int) -> bool:
        """The drone has reached the leg it holds on."""
        return self.tracker.holding(drone)

    def flight_plan(self, drone: int) -> SegmentPlan | None:
        """The plan the drone is flying (None on the ground)."""
        return self.tracker.plans[drone]

    def take_down(self, drone: int, reason: str) -> None:
        """End a flying drone's flight where it is (given up by its operator): a crash."""
        if self.mode[drone] == Mode.FLYING:
            self._crash(drone, self.now, reason)

    def retire(self, drone: int) -> None:
        """Take a drone off its pad and out of the world (it leaves, or waits in the station's
        rack). It is switched off there: a Crazyflie has no sleep mode, and its electronics
        would drain a full pack in under an hour of waiting; it is switched on again when it
        is placed for its next take-off."""
        if self.mode[drone] == Mode.FLYING:
            raise RuntimeError(f"drone {drone} is flying; it can leave only from a pad")
        self.world.remove_from_play(drone)
        self.mode[drone] = Mode.PARKED
        self.energy.charging[drone] = False
        self.node[drone], self.pad[drone] = None, None
        self.logging[drone] = False

    def segment_energy_mah(self, drone: int) -> float:
        """Charge drawn since the drone's last take-off (mAh)."""
        return self.energy.since_takeoff_mah(drone)

    def end_flight(self, drone: int) -> None:
        """Stop logging telemetry for the drone (its flight is over)."""
        self.logging[drone] = False

    # -- running ----------------------------------------------------------------------------

    def busy(self) -> bool:
        """True while anything is flying, due to fly, or charging."""
        return bool(self._flying().size or self.departures.next_step() < np.inf or self.energy.charging.any())

    def run(self, until_s: float | None = None,
            stop_on: frozenset[EventKind] = frozenset({EventKind.LANDED, EventKind.CRASHED, EventKind.CHARGED}),
            ) -> list[FleetEvent]:
        """Advance until ``until_s``, or until an event of a kind in ``stop_on`` happens, or
        until nothing is left to do; return the events of this call."""
        first = len(self.events)
        end_step = None if until_s is None else int(np.ceil(until_s / self.settings.dt - 1e-9))
        per_sample = self.settings.steps_per_telemetry
        while end_step is None or self.step_count < end_step:
            if not self.busy():
                if end_step is None:
                    break
                self._advance_idle(end_step)
                continue
            due = self.departures.next_step()
            if not self._flying().size and due > self.step_count:
                target = min(due, self.step_count + per_sample)
                if end_step is not None:
                    target = min(target, end_step)
                self._advance_idle(target)
            else:
                self._control_tick()
            if any(e.kind in stop_on for e in self.events[first:]):
                break
        return self.events[first:]

    def _advance_idle(self, target_step: int) -> None:
        """Nobody flies: advance batteries (and chargers) without stepping the physics."""
        s = self.settings
        per_sample = s.steps_per_telemetry
        while self.step_count < target_step:
            if self.step_count % per_sample == 0:
                self._sample()
            to_grid = per_sample - self.step_count % per_sample
            steps = min(to_grid, target_step - self.step_count)
            steps = max(steps - steps % s.control_decimation, s.control_decimation)
            self._window_steps += steps
            self.step_count += steps

    def _sample(self) -> None:
        """At each telemetry instant: bring the batteries up to date, then log a row."""
        if self._window_steps:
            full = self.energy.advance(self._window_steps * self.settings.dt, self._window_steps,
                                       self._drawing_nothing())
            self._window_steps = 0
            for d in full:
                self.events.append(FleetEvent(self.now, int(d), EventKind.CHARGED, self.node[d],
                                              f"{self.energy.v_terminal[d]:.3f} V"))
        self._log_sample()

    def _drawing_nothing(self) -> np.ndarray:
        """Drones whose cells give no current: wrecked, switched off out of the world, or on a
        powered pad between charges (the charger's power path feeds the electronics)."""
        off = self.mode != _FLYING
        charging = self.energy.charging
        if not self.pads_feed_drones:
            off &= self.mode != _ON_PAD
        elif charging.any():
            off &= ~(charging & (self.mode == _ON_PAD))
        return off

    def _flying(self) -> np.ndarray:
        if self._flying_cache is None:
            self._flying_cache = np.flatnonzero(self.mode == _FLYING)
        return self._flying_cache

    def _control_tick(self) -> None:
        """One controller update for every flying drone, then its physics substeps."""
        decimation = self._decimation
        t = self.step_count * self._dt
        if self.departures.next_step() <= self.step_count:
            self._start_due_departures(t)
        flying = self._flying()
        if flying.size:
            pos, vel, rot, omega = self._read_state(flying)
            wind = self._wind_at(t, flying, pos)
        if self.step_count % self._steps_per_sample == 0:
            self._sample()
        if flying.size and self._check_contacts():
            keep = self.mode[flying] == _FLYING
            flying, pos, vel, rot, omega, wind = (a[keep] for a in (flying, pos, vel, rot, omega, wind))
        if flying.size == 0:
            self._window_steps += decimation
            self.step_count += decimation
            return
        tracker, motors = self.tracker, self.motors
        for d in tracker.advance(flying, t):
            if tracker.holding(d):
                plan = tracker.plans[d]
                self.events.append(FleetEvent(t, d, EventKind.ARRIVED, plan.dst, f"holding on {plan.src}-{plan.dst}"))
        p_ref, v_ref = tracker.reference(flying, t)
        rpm_now = motors.rpm[flying]
        airspeed = vel - wind
        rotor_air = None
        if flying.size > 1:  # a drone never meets its own wake
            rotor_air = self.wakes.rotor_airspeed(pos, rot, airspeed, motors.thrust(flying, rpm_now))
            if rotor_air is not None:
                airspeed = rotor_air.mean(axis=1)
        air_body = np.einsum("nji,nj->ni", rot, airspeed)
        drag_body = self.drag.force_body(air_body, rpm_now)
        pwm = self.controller.compute(flying, pos, vel, rot, omega, p_ref, v_ref,
                                      self.yaw_ref[flying], self.mass[flying])
        landed = self._touchdown(flying, t, pos, vel)
        if landed is not None:
            keep = ~landed
            flying, pwm, drag_body, pos, rot, air_body, rpm_now = (
                a[keep] for a in (flying, pwm, drag_body, pos, rot, air_body, rpm_now))
            rotor_air = None if rotor_air is None else rotor_air[keep]
            if flying.size == 0:
                self._window_steps += decimation
                self.step_count += decimation
                return
        rotor_air_body = (air_body[:, None, :] if rotor_air is None
                          else np.einsum("nji,nrj->nri", rot, rotor_air))
        rotor = self.rotor
        lift = rotor.surface_thrust_ratio(pos[:, 2] + rotor.rotor_plane_height_m - self.surfaces.height(pos))
        rpm = motors.substep_rpm(flying, pwm, self._dt, decimation)
        thrust, torques = motors.thrust_and_torque(flying, rpm, lift)
        forces = np.repeat(drag_body[None], decimation, axis=0)
        forces[:, :, 2] += thrust.sum(axis=2) * lift
        self.world.run_steps(flying, forces.tolist(), torques.tolist())
        self.step_count += decimation
        rotor_thrust = np.maximum(
            thrust.sum(axis=0) / decimation - self.drag.rotor_axial_loss(rotor_air_body[..., 2], rpm_now), 0.0)
        self.energy.run_motors(flying, rotor_thrust, rpm.sum(axis=0) / decimation, rotor_air_body, decimation)
        self._window_steps += decimation

    def _wind_at(self, t: float, drones: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """The wind at the drones' positions at ``t``, kept for the telemetry row of the same
        instant (the field is a pure function of time and position)."""
        wind = self.wind.velocity(t, pos)
        self._wind_now = (self.step_count, drones, wind)
        return wind

    def _start_due_departures(self, t: float) -> None:
        if self.departures.next_step() > self.step_count:
            return
        for drone, dep in self.departures.pop_due(t):
            self._flying_cache = None
            self.mode[drone] = Mode.FLYING
            self.tracker.start(drone, dep.plan, t, dep.hold_leg)
            self.controller.reset(drone)
            self.distance[drone] = 0.0
            self.energy.take_off(drone)
            self.course[drone] = dep.plan.course
            self.node[drone], self.pad[drone] = None, None
            self.events.append(FleetEvent(t, drone, EventKind.TAKEOFF, dep.plan.src,
                                          f"{dep.plan.src}->{dep.plan.dst}"))

    def _read_state(self, drones: np.ndarray):
        """Read the flying drones from Bullet; returns position, velocity, attitude matrix
        and body-frame angular velocity, and caches them for telemetry."""
        pos, rot, vel, ang = self.world.read(drones)
        delta = pos - self.pos[drones]
        self.distance[drones] += np.sqrt((delta * delta).sum(axis=1))
        self.pos[drones], self.vel[drones], self.rot[drones] = pos, vel, rot
        omega = np.einsum("nji,nj->ni", rot, ang)
        return pos, vel, rot, omega

    def _touchdown(self, flying: np.ndarray, t: float, pos: np.ndarray,
                   vel: np.ndarray) -> np.ndarray | None:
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
        x, y = self.pos[drone, 0], self.pos[drone, 1]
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
        plan = self.tracker.plans[drone]
        x, y = self.pos[drone, 0], self.pos[drone, 1]
        rest = (x, y, plan.legs[-1].end[2])
        yaw = float(matrix_to_euler(self.rot[drone:drone + 1])[0, 2])
        self.world.place(drone, rest, yaw=yaw)
        self.rot[drone] = quat_to_matrix(np.array([[0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)]]))[0]
        self.pos[drone], self.vel[drone] = rest, 0.0
        self.motors.stop(drone)
        self.tracker.clear(drone)
        self._flying_cache = None
        self.mode[drone] = Mode.ON_PAD
        self.node[drone], self.pad[drone] = plan.dst, plan.dst_pad
        self.events.append(FleetEvent(t, drone, EventKind.LANDED, plan.dst,
                                      f"{miss * 100:.1f} cm from pad {plan.dst_pad} centre"))

    def _check_contacts(self) -> bool:
        """Crash every drone touching what it may not touch; True if any crashed."""
        crashed = self.contacts.crashes(self.mode == _FLYING, self.mode == _WRECKED, self._allowed_building)
        for drone, what in crashed.items():
            self._crash(drone, self.now, what)
        return bool(crashed)

    def _allowed_building(self, drone: int) -> str | None:
        """The building the drone may touch now: its pad's, or its take-off's or landing's."""
        if self.mode[drone] != Mode.FLYING:
            return None if self.node[drone] is None else self.layout.node(self.node[drone]).building
        phase = self.tracker.leg(drone).phase
        plan = self.tracker.plans[drone]
        if phase == "takeoff":
            return self.layout.node(plan.src).building
        if phase in ("descend", "landing"):
            return self.layout.node(plan.dst).building
        return None

    def _crash(self, drone: int, t: float, what: str, outcome: Outcome = Outcome.CRASH) -> None:
        where = self.node[drone]
        if self.tracker.plans[drone] is not None:
            plan = self.tracker.plans[drone]
            where = where or f"{plan.src}-{plan.dst}"
        self.mode[drone] = Mode.WRECKED
        self.energy.charging[drone] = False
        self._flying_cache = None
        self.motors.stop(drone)
        self.tracker.clear(drone)
        self.departures.cancel(drone)
        self.world.remove_from_play(drone)
        self.events.append(FleetEvent(t, drone, EventKind.CRASHED, where, what, outcome))

    # -- telemetry --------------------------------------------------------------------------

    def _log_sample(self) -> None:
        rows = np.flatnonzero(self.logging & (self.mode != _WRECKED))
        if rows.size == 0:
            return
        t = self.now
        energy = self.energy
        self.log.record(t, rows, flight_id=self.flight_id[rows], segment=self.segment[rows],
                        pos=self.pos[rows], vel=self.vel[rows], rot=self.rot[rows],
                        vbat=energy.read_vbat(rows), v_terminal=energy.v_terminal[rows],
                        current=energy.current[rows], soc=energy.bank.state.soc[rows], charging=energy.charging[rows],
                        payload_g=self.payload_g[rows], wind=self._logged_wind(t, rows),
                        course=self.course[rows], distance=self.distance[rows],
                        places=[self._where(int(d)) for d in rows])

    def _logged_wind(self, t: float, rows: np.ndarray) -> np.ndarray:
        """The wind at the logged drones: this controller update's, when it was worked out for
        the same drones at this instant."""
        if self._wind_now is not None:
            step, drones, wind = self._wind_now
            if step == self.step_count and len(drones) == len(rows) and np.count_nonzero(drones != rows) == 0:
                return wind
        return self.wind.velocity(t, self.pos[rows])

    def _where(self, drone: int) -> tuple[str, str, str]:
        """(location role, location, phase) of a drone for its telemetry row."""
        if self.mode[drone] == _FLYING:
            leg: Leg = self.tracker.leg(drone)
            phase = "descend" if leg.phase == "landing" else leg.phase
            return leg.loc_role, leg.location, phase
        phase = "charging" if self.energy.charging[drone] else "landed"
        role = "start" if self.departures.waiting(drone) else "destination"
        return role, self.node[drone] or "", phase

    def telemetry(self) -> dict[str, np.ndarray]:
        """All telemetry logged so far, one row per logging drone per 100 ms."""
        return self.log.table()

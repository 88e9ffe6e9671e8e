"""The flight stack against physics: real PyBullet, the shipped airframe, the default city."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from epds.backend import FlightBackend
from epds.core.drone import load_build
from epds.core.errors import ConfigError
from epds.core.events import EventKind, Outcome
from epds.core.flight_plan import load_plan_settings
from epds.core.layout import load_layout
from epds.core.telemetry import COLUMN_NAMES, write_table
from skysim.campaign.routes import RouteOrder, fly_routes
from skysim.flight.backend import PhysicsBackend
from skysim.flight.fleet import Fleet
from skysim.flight.fleet_spec import FleetSpec
from skysim.flight.fleet_state import Mode
from skysim.vehicle.airframe import load_airframe
from skysim.world.bullet import pybullet as p
from skysim.world.physics import World
from skysim.world.settings import load_physics_settings


@pytest.fixture(scope="module")
def layout():
    return load_layout()


def test_urdf_inertia_is_taken_from_the_file(layout):
    airframe = load_airframe()
    world = World(layout, airframe, load_physics_settings(), 1)
    try:
        info = p.getDynamicsInfo(world.bodies[0], -1, physicsClientId=world.client)
        assert info[0] == pytest.approx(airframe.mass_kg)
        assert info[2] == pytest.approx(airframe.inertia_diag, rel=1e-6)
        world.set_mass(0, airframe.mass_kg + 0.009)
        info = p.getDynamicsInfo(world.bodies[0], -1, physicsClientId=world.client)
        assert info[0] == pytest.approx(airframe.mass_kg + 0.009)
        assert info[2] == pytest.approx(airframe.inertia_diag, rel=1e-6)
    finally:
        world.close()


def test_link_frame_torque_rolls_a_yawed_body_about_its_own_x_axis(layout):
    """Pins pybullet's frame convention for applyExternalTorque (older releases swapped it)."""
    world = World(layout, load_airframe(), load_physics_settings(), 1)
    try:
        p.setGravity(0, 0, 0, physicsClientId=world.client)
        world.place(0, (0.5, 0.5, 1.2), yaw=math.pi / 2)
        for _ in range(10):
            world.step([0], [[0.0, 0.0, 0.0]], [[1e-6, 0.0, 0.0]])
        _, rot, _, omega = world.read([0])
        body_x_world = rot[0][:, 0]
        assert np.allclose(body_x_world, [0, 1, 0], atol=1e-3)
        direction = omega[0] / np.linalg.norm(omega[0])
        assert np.allclose(direction, body_x_world, atol=1e-3)
    finally:
        world.close()


def test_hover_rpm_and_altitude_hold(layout):
    plan = dataclasses.replace(load_plan_settings(), hover_s=12.0)
    airframe = load_airframe()
    settings = load_physics_settings()
    with Fleet(FleetSpec(layout, 1, plan_settings=plan)) as fleet:
        fleet.pads.place(0, "N1")
        segment = fleet.schedule(0, "N2", 0.0)
        climb = segment.legs[0].duration
        fleet.run(until_s=climb + 1.5)
        rpms, heights = [], []
        while fleet.now < climb + 11.5:
            fleet.run(until_s=fleet.now + 0.1)
            rpms.append(fleet.motors.rpm[0].mean())
            heights.append(fleet.state.pos[0, 2])
        assert fleet.state.mode[0] == Mode.FLYING
        mass_kg, kf = fleet.state.mass[0], airframe.kf * fleet.motors.kf_factor[0]
    assert mass_kg == pytest.approx(airframe.mass_kg + load_build().deck_mass_g / 1000.0)
    expected = math.sqrt(mass_kg * settings.gravity_mps2 / (4 * kf))
    assert np.mean(rpms) == pytest.approx(expected, rel=0.01)
    bare = math.sqrt(airframe.mass_kg * settings.gravity_mps2 / (4 * airframe.kf))
    assert bare == pytest.approx(airframe.hover_rpm(settings.gravity_mps2), rel=1e-12)
    heights = np.array(heights)
    assert np.max(np.abs(heights - segment.cruise_altitude)) < 0.01


def test_one_metre_segment_lands_on_the_pad_and_holds_cruise_altitude(layout):
    edge = layout.edge("N3", "N5")
    assert 0.9 < edge.length < 1.1
    with Fleet(FleetSpec(layout, 1)) as fleet:
        fleet.pads.place(0, "N3")
        fleet.schedule(0, "N5", 0.0, speed=0.06, dst_pad=1)
        events = fleet.run()
        table = fleet.telemetry()
    assert [e.kind for e in events] == [EventKind.TAKEOFF, EventKind.LANDED]
    pad = layout.node("N5").pads[1].position
    final = np.array([table["x"][-1], table["y"][-1]])
    assert np.hypot(*(final - pad[:2])) < 0.02
    cruise = table["phase"] == "cruise"
    assert cruise.sum() > 100
    assert np.max(np.abs(table["z"][cruise] - edge.cruise_altitude)) < 0.02
    flight_time = events[1].time_s - events[0].time_s
    assert flight_time > edge.length / 0.06


def test_plan_through_a_building_crashes_naming_it(layout):
    edge = layout.edge("N1", "N7")
    assert edge.limiting_building == "F2"
    with Fleet(FleetSpec(layout, 1)) as fleet:
        fleet.pads.place(0, "N1")
        fleet.schedule(0, "N7", 0.0, cruise_altitude=0.45)
        events = fleet.run()
    crash = [e for e in events if e.kind == EventKind.CRASHED]
    assert len(crash) == 1
    assert "F2" in crash[0].detail
    assert crash[0].node == "N1-N7"


def test_several_drones_fly_at_once_and_share_pads_first_come_first_served(layout):
    orders = [RouteOrder(0, ("N1", "N2")), RouteOrder(1, ("N3", "N2")),
              RouteOrder(2, ("N5", "N2"), depart_s=1.0)]
    with Fleet(FleetSpec(layout, 3)) as fleet:
        results = fly_routes(fleet, orders)
        table = fleet.telemetry()
    assert [r.outcome for r in results] == ["delivered"] * 3
    takeoffs = [r.segments[0].takeoff_s for r in results]
    first_landing = min(results[0].arrival_s, results[1].arrival_s)
    assert takeoffs[0] == 0.0 and takeoffs[1] < first_landing
    assert results[2].segments[0].wait_s > 0
    assert takeoffs[2] >= first_landing
    both = [np.unique(table["time_ms"][table["drone_id"] == d]) for d in (0, 1)]
    assert len(np.intersect1d(*both)) > 100


def test_arrivals_at_one_node_keep_their_separation_in_its_airspace(layout):
    """Both drones use N2's airspace; wherever they are there at once, they stay more than
    a drone's span apart (the station rule keeps their reference paths 0.12 m apart)."""
    orders = [RouteOrder(0, ("N1", "N2")), RouteOrder(1, ("N3", "N2"))]
    with Fleet(FleetSpec(layout, 2)) as fleet:
        results = fly_routes(fleet, orders)
        zone = fleet.plan_settings.node_zone_radius_m
        table = fleet.telemetry()
    assert [r.outcome for r in results] == ["delivered"] * 2
    centre = np.array(layout.node("N2").position[:2])
    near = np.hypot(table["x"] - centre[0], table["y"] - centre[1]) < zone
    moving = near & np.isin(table["phase"], ["cruise", "hover", "descend"])
    rows = [{int(t): i for i, t in zip(np.flatnonzero(moving & (table["drone_id"] == d)),
                                       table["time_ms"][moving & (table["drone_id"] == d)])} for d in (0, 1)]
    assert rows[0] and rows[1]
    xyz = np.column_stack([table["x"], table["y"], table["z"]])
    for t in set(rows[0]) & set(rows[1]):
        assert np.linalg.norm(xyz[rows[0][t]] - xyz[rows[1][t]]) > 0.092, f"drones closer than their span at {t} ms"


def test_same_seed_gives_identical_telemetry_bytes(layout, tmp_path):
    def run(path):
        with Fleet(FleetSpec(layout, 2, seed=7)) as fleet:
            fly_routes(fleet, [RouteOrder(0, ("N4", "N5")), RouteOrder(1, ("N6", "N5"))])
            write_table(fleet.telemetry(), path)
        return path.read_bytes()

    first = run(tmp_path / "a.csv")
    assert first == run(tmp_path / "b.csv")
    assert first.splitlines()[0].decode() == ",".join(COLUMN_NAMES)
    assert run(tmp_path / "a.parquet") == run(tmp_path / "b.parquet")


def test_payload_over_the_maximum_is_refused(layout):
    with Fleet(FleetSpec(layout, 1)) as fleet:
        fleet.pads.place(0, "N1")
        with pytest.raises(ConfigError, match="maximum payload"):
            fleet.pads.set_payload(0, 16.0)


def test_the_pad_charger_ends_the_stay_when_the_backend_said_it_would(layout):
    """One recharge model: the stay the physics backend announces at touchdown is the time
    its charger takes, and the charger's end of charge is the ``charged`` event."""
    with Fleet(FleetSpec(layout, 1)) as fleet:
        backend = PhysicsBackend(fleet, {0: "N3"}, speed_mps=0.06)
        assert isinstance(backend, FlightBackend)
        backend.start_segment(0, "N3", "N5", 0.0, 0.0)
        arrived = backend.advance(float("inf"))
        assert arrived.kind == EventKind.ARRIVED
        backend.land(0, 0, arrived.time_s)
        landed = backend.advance(float("inf"))
        assert landed.kind == EventKind.LANDED and landed.energy_mah > 0
        estimate = backend.recharge_s(0, landed.energy_mah)
        stay = backend.charge(0, landed.energy_mah, landed.time_s)
        charged = backend.advance(float("inf"))
        assert charged.kind == EventKind.CHARGED and charged.dst == "N5"
        assert charged.time_s == pytest.approx(landed.time_s + stay, abs=1e-9)
        assert stay == pytest.approx(estimate, rel=0.05)
        assert stay == pytest.approx(landed.energy_mah * 3.6 / fleet.energy.charger.cc_current_a[0], rel=0.1)
        assert fleet.energy.bank.ocv()[0] >= fleet.energy.charger.params.full_voltage_v


def test_a_wind_that_pushes_the_drone_off_its_pad_fails_the_landing():
    # N4 -> N5 in a fan wind from the North. The paper's drone (33 g) settles into the roof's
    # sheltered layer as it descends: at 12 km/h it lands within the pad's 4 cm radius; at
    # 25 km/h it comes down on N5's roof beside the pad; at 37 km/h it is blown off the 24 cm
    # roof. None of the last two is a delivery.
    from skysim.campaign.studies import fly_route

    radius_cm = load_layout().pad_radius * 100
    calm = fly_route(["N4", "N5"], wind="N12")
    assert calm["outcome"] == "delivered" and calm["segments"][0]["outcome"] == Outcome.OK
    beside = fly_route(["N4", "N5"], wind="N25")
    assert beside["outcome"] == Outcome.OFF_PAD and beside["segments"][0]["outcome"] == Outcome.OFF_PAD
    missed_cm = float(beside["detail"].split(" cm ")[0].split()[-1])
    assert missed_cm > radius_cm and "on N5's roof" in beside["detail"]
    away = fly_route(["N4", "N5"], wind="N37")
    assert away["outcome"] == Outcome.BLOWN_AWAY and "off N5's roof" in away["detail"]
    assert float(away["detail"].split(" cm ")[0].split()[-1]) > missed_cm

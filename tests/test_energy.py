"""Energy in flight: wind, payload, charging pads and the sim-to-real replay, in real physics."""

from __future__ import annotations

import numpy as np
import pytest

from epds.core.drone import load_build
from epds.core.events import EventKind
from epds.core.layout import load_layout
from skysim.campaign.flight_bench import lanes_layout
from skysim.campaign.log_replay import read_log, replay_log
from skysim.campaign.routes import RouteOrder, fly_routes
from skysim.flight.fleet import Fleet
from skysim.flight.fleet_spec import FleetSpec
from skysim.energy.power import build_power
from skysim.vehicle.build import build_airframe
from skysim.world.wind import ConstantWind
from skysim.world.wind_spec import wind_from_spec

KMH = 1.0 / 3.6


@pytest.fixture(scope="module")
def layout():
    return load_layout()


def segment_energy(layout, src, dst, wind, payload_g=0.0, seed=3, cruise_altitude=None):
    with Fleet(FleetSpec(layout, 1, seed=seed, wind=wind)) as fleet:
        fleet.pads.place(0, src)
        fleet.pads.set_payload(0, payload_g)
        fleet.schedule(0, dst, 0.0, cruise_altitude=cruise_altitude)
        events = fleet.run(stop_on=frozenset({EventKind.LANDED, EventKind.CRASHED}))
        assert events[-1].kind == EventKind.LANDED, events
        return fleet.energy.since_takeoff_mah(0)


def course(layout, src, dst):
    a, b = np.array(layout.node(src).position[:2]), np.array(layout.node(dst).position[:2])
    return (b - a) / np.linalg.norm(b - a)


def along(u, speed_kmh):
    return ConstantWind((u[0] * speed_kmh * KMH, u[1] * speed_kmh * KMH, 0.0))


def test_wind_along_the_course_gives_translational_lift_that_outweighs_its_drag(layout):
    """At 6 cm/s in a 6-8 km/h wind the airspeed is nearly the wind's whichever way it blows:
    the rotors' induced power falls (translational lift, v/v_h about 0.4-0.5) by more than
    the drag adds, so a head and a tail wind both cost less than calm air, a stronger wind
    less again, and which way it blows matters far less than how strongly."""
    u = course(layout, "N1", "N2")
    calm = segment_energy(layout, "N1", "N2", along(u, 0.0))
    head = [segment_energy(layout, "N1", "N2", along(u, -s)) for s in (6.1, 7.6)]
    tail = segment_energy(layout, "N1", "N2", along(u, 7.6))
    assert head[1] < head[0] < calm
    assert tail < calm
    assert abs(head[1] - tail) < 0.5 * (calm - max(head[1], tail))


def test_calm_air_costs_the_same_both_ways():
    """Between two towers of equal height at one altitude (no return lane), so that climb
    and descent match both ways."""
    towers = lanes_layout(1, 5.0)
    calm = ConstantWind((0.0, 0.0, 0.0))
    altitude = towers.edge("A0", "B0").cruise_altitude
    there = segment_energy(towers, "A0", "B0", calm, cruise_altitude=altitude)
    back = segment_energy(towers, "B0", "A0", calm, cruise_altitude=altitude)
    assert there == pytest.approx(back, rel=0.005)


def test_payload_draws_more_current_and_energy(layout):
    light = segment_energy(layout, "N4", "N5", ConstantWind((0.0, 0.0, 0.0)))
    heavy = segment_energy(layout, "N4", "N5", ConstantWind((0.0, 0.0, 0.0)), payload_g=9.0)
    power = build_power(load_build())
    airframe = build_airframe(load_build())
    hover_n = np.array([[airframe.mass_kg * 9.81 / 4] * 4, [(airframe.mass_kg + 0.009) * 9.81 / 4] * 4])
    expected = power.current(hover_n, 3.9)
    assert heavy / light == pytest.approx(expected[1] / expected[0], rel=0.05)


def test_fan_preset_blows_in_the_named_direction_in_telemetry(layout):
    with Fleet(FleetSpec(layout, 1, wind=wind_from_spec("E7.6", layout.bounds(), 0))) as fleet:
        fleet.pads.place(0, "N2")
        fleet.schedule(0, "N5", 0.0)
        fleet.run(stop_on=frozenset({EventKind.LANDED}))
        table = fleet.telemetry()
    cruise = table["phase"] == "cruise"
    assert np.median(table["wind_speed_kmh"][cruise]) > 2.0
    direction = np.median(table["wind_dir_deg"][cruise])
    assert abs(direction - 90.0) < 20.0


def test_route_recharges_on_the_intermediate_pad_to_full(layout):
    with Fleet(FleetSpec(layout, 1)) as fleet:
        results = fly_routes(fleet, [RouteOrder(0, ("N1", "N4", "N7"))])
        table = fleet.telemetry()
        top_up_current_a = fleet.energy.charger.cc_current_a[0]
    assert results[0].outcome == "delivered"
    first = results[0].segments[0]
    # A top-up after one segment stays in the constant-current phase: charge over current.
    assert first.charge_s == pytest.approx(first.energy_mah * 3.6 / top_up_current_a, rel=0.1)
    charging = (table["phase"] == "charging") & (table["location"] == "N4")
    assert charging.sum() > 10
    assert np.all(table["current_a"][charging] < 0)
    assert set(table["loc_role"][charging]) == {"destination"}
    after = table["time_ms"] > table["time_ms"][charging].max()
    takeoff = after & (table["phase"] == "takeoff")
    before_takeoff = table["vbat"][charging][-1]
    assert before_takeoff >= 4.14
    assert table["loc_role"][takeoff][0] == "start"
    assert np.all(table["v_terminal"] <= 4.2 + 1e-9)
    assert np.all((table["soc"] >= 0) & (table["soc"] <= 1))


def test_replay_of_a_logged_hover_tracks_the_log(tmp_path):
    log = tmp_path / "hover.csv"
    t = np.arange(0, 40.0, 0.01)
    z = np.clip(t * 0.2, 0, 0.5)
    vbat = 4.05 - 0.3 * (t > 0.5) - 0.004 * t
    rows = ["x_estimate,y_estimate,z_estimate,battery_voltage"]
    rows += [f"0.1,0.2,{zi:.4f},{vi:.4f}" for zi, vi in zip(z, vbat)]
    log.write_text("\n".join(rows) + "\n")
    flight = read_log(log, dt=0.01)
    assert len(flight.times) == pytest.approx(400, abs=2)
    out = tmp_path / "cmp.csv"
    result = replay_log(log, dt=0.01, out=out)
    assert result["outcome"] == "ok"
    assert result["vbat_rmse_v"] < 0.15
    assert abs(result["drop_difference_v"]) < 0.15
    assert out.read_text().splitlines()[0].startswith("time_s,log_vbat,sim_vbat")

"""The controller update's shortcuts give the numbers of the straightforward computation, bit
for bit: motor power of a telemetry period worked out at once, the cells stepped without
re-checking their arguments, telemetry derived when it is read, Bullet stepped several times
per call, wind screened by slices."""

from __future__ import annotations

import numpy as np
import pytest

from epds.core.cell import load_cell_params
from epds.core.layout import load_layout
from skysim.energy.bank import CellBank
from skysim.energy.charger import Charger
from skysim.energy.power import load_power_model
from skysim.energy.system import EnergySystem
from skysim.flight.telemetry_log import TelemetryLog
from skysim.vehicle.airframe import load_airframe
from skysim.vehicle.control import matrix_to_euler
from skysim.vehicle.rotor import RotorAero, _glauert
from skysim.world.physics import World
from skysim.world.settings import load_physics_settings
from skysim.world.wind import relative_direction_deg, speed_and_direction
from skysim.world.wind_spec import wind_from_spec


@pytest.fixture(scope="module")
def rotor():
    return RotorAero(load_airframe(), load_physics_settings().air_density_kgpm3)


def _flows(rng, updates, drones, rotors):
    """Random rotor thrusts (N), speeds (rpm) and body-axis airspeeds over a range of flights."""
    thrust = rng.uniform(0.0, 0.2, (updates, drones, 4))
    thrust[rng.random(thrust.shape) < 0.05] = 0.0
    rpm = rng.uniform(0.0, 25000.0, (updates, drones, 4))
    air = rng.normal(0.0, rng.choice([0.05, 0.5, 3.0]), (updates, drones, rotors, 3))
    return thrust, rpm, air


def test_batched_inflow_takes_each_updates_own_newton_steps():
    rng = np.random.default_rng(3)
    for _ in range(300):
        shape = (int(rng.integers(1, 5)), int(rng.integers(1, 7)), 4)
        scale = rng.choice([0.01, 0.3, 1.0, 5.0])
        a = np.abs(rng.normal(size=shape)) * scale
        c = np.maximum(rng.normal(size=shape) * scale, 0.0)
        together = _glauert(a, c, updates=True)
        alone = np.array([_glauert(a[u], c[u]) for u in range(shape[0])])
        assert np.array_equal(together, alone)


def test_batched_power_ratio_is_the_ratio_of_each_update(rotor):
    rng = np.random.default_rng(4)
    for rotors in (1, 4):
        thrust, rpm, air = _flows(rng, 3, 5, rotors)
        together = rotor.power_ratio(thrust, rpm, air, updates=True)
        alone = np.array([rotor.power_ratio(thrust[u], rpm[u], air[u]) for u in range(3)])
        assert np.array_equal(together, alone)


def _energy(rotor, n):
    cell = load_cell_params()
    power = load_power_model()
    return EnergySystem(n, cell_params=cell, power=power, charger=Charger.for_pads(power.electronics_current_a),
                        rotor=rotor, cell_rng=np.random.default_rng(1), sensor_rng=np.random.default_rng(2),
                        initial_voltage=4.1, period_s=0.1)


def test_a_period_settled_at_once_matches_settling_each_update(rotor):
    """Three updates of all drones, then two of a subset (one landed), then one with per-rotor air."""
    rng = np.random.default_rng(5)
    at_once, one_by_one = _energy(rotor, 4), _energy(rotor, 4)
    everyone, some = np.arange(4), np.array([0, 2, 3])
    updates = [(everyone, 1), (everyone, 1), (everyone, 1), (some, 1), (some, 1), (some, 4)]
    for period in range(3):
        for drones, rotors in updates:
            thrust, rpm, air = (x[0] for x in _flows(rng, 1, len(drones), rotors))
            for energy in (at_once, one_by_one):
                energy.run_motors(drones, thrust, rpm, air, 8)
            one_by_one.settle_motors()
        unpowered = np.zeros(4, dtype=bool)
        for energy in (at_once, one_by_one):
            energy.advance(0.1 * len(updates), 8 * len(updates), unpowered)
        assert np.array_equal(at_once.motor_power_w, one_by_one.motor_power_w)
        assert np.array_equal(at_once.current, one_by_one.current)
        assert np.array_equal(at_once.v_terminal, one_by_one.v_terminal)
        assert np.array_equal(at_once.drawn_mah, one_by_one.drawn_mah)


def test_bank_step_is_the_cells_step_and_still_refuses_what_it_refused():
    cell = load_cell_params()
    rng = np.random.default_rng(6)
    bank = CellBank(cell, 5, np.random.default_rng(0))
    for dt in (0.1, np.array([0.1, 0.8, 0.1, 0.8, 0.1])):
        for _ in range(20):
            current = rng.normal(1.0, 1.5, 5)
            expected = bank.cells.step(bank.state, current, dt)
            bank.step(current, dt)
            assert np.array_equal(bank.state.soc, expected.soc)
            assert np.array_equal(bank.state.v_rc, expected.v_rc)
    with pytest.raises(ValueError, match="finite"):
        bank.step(np.array([1.0, np.nan, 1.0, 1.0, 1.0]), 0.1)
    with pytest.raises(ValueError, match="positive"):
        bank.step(np.ones(5), 0.0)


def test_telemetry_is_derived_on_reading_as_it_was_when_logged():
    rng = np.random.default_rng(7)
    log = TelemetryLog()
    chunks = []
    for k in range(5):
        drones = np.sort(rng.choice(4, size=int(rng.integers(1, 5)), replace=False))
        n = len(drones)
        angles = rng.normal(0.0, 0.3, (n, 3))
        rot = np.array([_rotation(*a) for a in angles])
        chunk = dict(flight_id=drones + 10, segment=np.zeros(n, dtype=int), pos=rng.normal(size=(n, 3)),
                     vel=rng.normal(size=(n, 3)), rot=rot, vbat=rng.uniform(3.5, 4.2, n),
                     v_terminal=rng.uniform(3.5, 4.2, n), current=rng.uniform(0.0, 2.0, n),
                     soc=rng.uniform(0.0, 1.0, n), charging=rng.random(n) < 0.5, payload_g=np.zeros(n),
                     wind=rng.normal(size=(n, 3)), course=rng.uniform(-3.0, 3.0, n),
                     distance=rng.uniform(0.0, 2.0, n), places=[("fly", "N1-N2", "cruise")] * n)
        log.record(0.1 * k, drones, **chunk)
        chunks.append((0.1 * k, drones, chunk))
    table = log.table()
    euler = np.concatenate([matrix_to_euler(c["rot"]) for _, _, c in chunks])
    speed, direction = zip(*(speed_and_direction(c["wind"]) for _, _, c in chunks))
    relative = np.concatenate([relative_direction_deg(d, c["course"]) for d, (_, _, c) in zip(direction, chunks)])
    assert np.array_equal(table["time_ms"], np.concatenate([np.full(len(d), round(t * 1000)) for t, d, _ in chunks]))
    assert np.array_equal(table["roll"], euler[:, 0]) and np.array_equal(table["yaw"], euler[:, 2])
    assert np.array_equal(table["wind_speed_kmh"], np.concatenate(speed))
    assert np.array_equal(table["wind_rel_deg"], relative)
    mine = log.since(2, 1)
    assert np.array_equal(mine["x"], np.concatenate([c["pos"][d == 1, 0] for _, d, c in chunks[2:]]))
    assert set(mine) == set(table)


def _rotation(roll, pitch, yaw):
    cr, sr, cp, sp, cy, sy = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def test_several_steps_per_call_move_the_bodies_as_one_step_per_call():
    layout = load_layout()
    airframe, settings = load_airframe(), load_physics_settings()
    worlds = [World(layout, airframe, settings, 2) for _ in range(2)]
    rng = np.random.default_rng(8)
    forces = (rng.normal(0.0, 0.05, (8, 2, 3)) + [0.0, 0.0, 0.3]).tolist()
    torques = rng.normal(0.0, 1e-5, (8, 2, 3)).tolist()
    try:
        for world in worlds:
            world.place(0, (0.5, 0.5, 1.0))
            world.place(1, (1.0, 0.5, 1.0))
        worlds[0].run_steps([0, 1], forces, torques)
        for k in range(8):
            worlds[1].step([0, 1], forces[k], torques[k])
        for a, b in zip(worlds[0].read([0, 1]), worlds[1].read([0, 1])):
            assert np.array_equal(a, b)
    finally:
        for world in worlds:
            world.close()


def test_city_flow_of_some_calm_points_is_that_of_the_moving_ones_alone():
    layout = load_layout()
    wind = wind_from_spec("N6.1", layout.bounds(), 0, buildings=layout.buildings.values())
    rng = np.random.default_rng(9)
    xmin, xmax, ymin, ymax = layout.bounds()
    points = np.column_stack([rng.uniform(xmin, xmax, 40), rng.uniform(ymin, ymax, 40), rng.uniform(0.1, 0.9, 40)])
    base = wind.base.velocity(2.0, points)
    calm = rng.random(40) < 0.3
    base[calm] = 0.0
    met = wind.meet(base, points)
    assert np.array_equal(met[calm], base[calm])
    for i in np.flatnonzero(~calm):
        assert np.array_equal(met[i], wind.meet(base[i:i + 1], points[i:i + 1])[0])


def test_the_bench_profile_counts_every_physics_step_and_bullets_share_of_the_window():
    """The profiled window makes one stepSimulation call per physics step and one force and one
    torque call per drone per step, and Bullet's share is a share of the window's own time."""
    from skysim.campaign.flight_bench import measure

    row = measure(2, 2.0, profile=True)
    profile = row["profile"]
    steps = round(2.0 * row["physics_hz"])
    calls = profile["bullet_calls"]
    assert calls["pybullet.stepSimulation"]["calls"] == steps
    assert calls["pybullet.applyExternalForce"]["calls"] == 2 * steps
    assert profile["control_updates"] == round(2.0 * row["control_hz"])
    shares = [c["share"] for c in calls.values()]
    assert 0.0 < profile["bullet_share"] < 1.0
    assert abs(profile["bullet_share"] - sum(shares)) < 1e-3
    assert all(0.0 <= f["own_share"] <= 1.0 for f in profile["top"])
    assert [f["own_share"] for f in profile["top"]] == sorted((f["own_share"] for f in profile["top"]), reverse=True)

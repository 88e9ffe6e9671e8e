"""Rotor aerodynamics: Glauert inflow, power ratio, surface effect, downwash, motor spread.

Every expected value is worked out here from the formula it models (closed forms where the
inflow equation has one), not copied from a run.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from epds.core.drone import load_build
from epds.core.errors import ConfigError
from epds.core.events import EventKind
from epds.core.flight_plan import load_plan_settings
from epds.core.layout import load_layout, parse_layout
from epds.core.paths import shipped
from skysim.vehicle.aero import RPM_TO_RAD_S
from skysim.vehicle.airframe import load_airframe
from skysim.vehicle.motors import MotorSpread, load_motor_spread
from skysim.vehicle.rotor import RotorAero, SurfaceBelow, glauert_inflow
from skysim.world.settings import load_physics_settings
from skysim.world.wake import RotorWakes
from skysim.world.wind import ConstantWind, NoWind


@pytest.fixture(scope="module")
def airframe():
    return load_airframe()


@pytest.fixture(scope="module")
def rho():
    return load_physics_settings().air_density_kgpm3


@pytest.fixture(scope="module")
def rotor(airframe, rho):
    return RotorAero(airframe, rho)


def _hover(airframe):
    """Per-rotor hover thrust (N) and rotor speed (rpm) of the bare airframe."""
    g = load_physics_settings().gravity_mps2
    return airframe.mass_kg * g / 4.0, airframe.hover_rpm(g)


def _v_h(thrust, rho, radius):
    return math.sqrt(thrust / (2.0 * rho * math.pi * radius**2))


def _axial_only(c):
    """x = 1 / (c + x) for edgewise flow 0: x^2 + c x - 1 = 0."""
    return (-c + math.sqrt(c * c + 4.0)) / 2.0


def _edgewise_only(a):
    """x = 1 / sqrt(a^2 + x^2) for axial flow 0: x^4 + a^2 x^2 - 1 = 0."""
    return math.sqrt((-a * a + math.sqrt(a**4 + 4.0)) / 2.0)


def _ratio_args(thrust, rpm, air):
    return np.full((1, 4), thrust), np.full((1, 4), rpm), np.asarray(air, dtype=float).reshape(1, 1, 3)


# -- Glauert inflow ----------------------------------------------------------------------------

def test_glauert_inflow_is_one_at_hover():
    assert glauert_inflow(np.array(0.0), np.array(0.0)) == pytest.approx(1.0, abs=1e-12)


def test_glauert_inflow_solves_its_equation():
    a, c = np.meshgrid(np.linspace(0.0, 6.0, 25), np.linspace(0.0, 4.0, 17))
    x = glauert_inflow(a, c)
    assert np.all(x > 0) and np.all(x <= 1.0 + 1e-12)
    np.testing.assert_allclose(x, 1.0 / np.sqrt(a * a + (c + x) ** 2), rtol=1e-10)


def test_glauert_inflow_matches_the_closed_forms():
    for c in (0.1, 0.5, 2.0):
        assert glauert_inflow(np.array(0.0), np.array(c)) == pytest.approx(_axial_only(c), rel=1e-10)
    for a in (0.2, 1.0, 3.0):
        assert glauert_inflow(np.array(a), np.array(0.0)) == pytest.approx(_edgewise_only(a), rel=1e-10)
    # Fast edgewise flow: x -> 1 / a (Glauert's high-speed limit).
    assert glauert_inflow(np.array(50.0), np.array(0.0)) == pytest.approx(1.0 / 50.0, rel=1e-3)


def test_glauert_inflow_holds_air_moving_up_through_the_disc_at_none():
    a = np.array([0.0, 0.5, 1.0])
    np.testing.assert_allclose(glauert_inflow(a, np.full(3, -0.7)), glauert_inflow(a, np.zeros(3)))


# -- power ratio -------------------------------------------------------------------------------

def test_power_ratio_is_one_in_still_air(rotor, airframe):
    thrust, rpm = _hover(airframe)
    assert rotor.power_ratio(*_ratio_args(thrust, rpm, (0, 0, 0))) == pytest.approx(np.ones((1, 4)))


def test_translational_lift_lowers_power_by_the_formula(rotor, airframe, rho):
    thrust, rpm = _hover(airframe)
    v_h = _v_h(thrust, rho, airframe.prop_radius_m)
    s = airframe.induced_power_factor * airframe.figure_of_merit
    tip = rpm * RPM_TO_RAD_S * airframe.prop_radius_m
    speeds = np.linspace(0.0, 2.0, 11)
    ratios = np.array([rotor.power_ratio(*_ratio_args(thrust, rpm, (v, 0.0, 0.0)))[0, 0] for v in speeds])
    expected = [s * _edgewise_only(v / v_h) + (1 - s) * (1 + airframe.profile_power_k * (v / tip) ** 2)
                for v in speeds]
    np.testing.assert_allclose(ratios, expected, rtol=1e-9)
    # At low speed the induced saving outweighs the profile growth: power falls steadily.
    assert np.all(np.diff(ratios) < 0)
    # The direction in the disc plane does not matter, only the edgewise speed.
    diagonal = rotor.power_ratio(*_ratio_args(thrust, rpm, (-2.0 / math.sqrt(2), 2.0 / math.sqrt(2), 0.0)))
    assert diagonal[0, 0] == pytest.approx(ratios[-1], rel=1e-12)


def test_downdraft_raises_power_by_the_formula(rotor, airframe, rho):
    """0.3 m/s of air moving down through the disc: the rotor's velocity relative to the air
    points up its own axis (body z +0.3)."""
    thrust, rpm = _hover(airframe)
    v_h = _v_h(thrust, rho, airframe.prop_radius_m)
    s = airframe.induced_power_factor * airframe.figure_of_merit
    c = 0.3 / v_h
    expected = s * _axial_only(c) + airframe.figure_of_merit * c + (1 - s)
    ratio = rotor.power_ratio(*_ratio_args(thrust, rpm, (0.0, 0.0, 0.3)))
    np.testing.assert_allclose(ratio, expected, rtol=1e-10)
    assert 1.0 < expected < 1.05
    # The induced velocity falls as the air comes in faster.
    v_i = rotor.induced_velocity(np.full((1, 4), thrust), np.array([[[0.0, 0.0, 0.3]]]))
    np.testing.assert_allclose(v_i, v_h * _axial_only(c), rtol=1e-10)


def test_updraft_is_clamped_at_hover_power(rotor, airframe, rho):
    thrust, rpm = _hover(airframe)
    for w in (0.1, 0.3, 1.0):
        ratio = rotor.power_ratio(*_ratio_args(thrust, rpm, (0.0, 0.0, -w)))
        np.testing.assert_allclose(ratio, 1.0, rtol=1e-12)
        v_i = rotor.induced_velocity(np.full((1, 4), thrust), np.array([[[0.0, 0.0, -w]]]))
        np.testing.assert_allclose(v_i, _v_h(thrust, rho, airframe.prop_radius_m), rtol=1e-10)


def test_profile_term_grows_with_advance_ratio(rotor, airframe):
    """Same thrust and edgewise speed, two rotor speeds: only the profile term differs."""
    thrust, rpm = _hover(airframe)
    s = airframe.induced_power_factor * airframe.figure_of_merit
    v = 1.5
    slow = rotor.power_ratio(*_ratio_args(thrust, rpm, (v, 0, 0)))[0, 0]
    fast = rotor.power_ratio(*_ratio_args(thrust, 2 * rpm, (v, 0, 0)))[0, 0]
    tip = rpm * RPM_TO_RAD_S * airframe.prop_radius_m
    mu_slow, mu_fast = v / tip, v / (2 * tip)
    assert slow - fast == pytest.approx((1 - s) * airframe.profile_power_k * (mu_slow**2 - mu_fast**2), rel=1e-9)
    assert slow > fast


def test_a_rotor_that_does_not_lift_has_ratio_one(rotor):
    ratio = rotor.power_ratio(np.zeros((1, 4)), np.zeros((1, 4)), np.array([[[1.0, 0.0, 0.5]]]))
    np.testing.assert_array_equal(ratio, 1.0)


def test_axial_loss_is_the_rotors_share_of_the_body_z_drag(airframe, rho):
    from skysim.vehicle.aero import BodyDrag

    drag = BodyDrag(airframe, rho)
    rpm = np.array([[15000.0, 15500.0, 14800.0, 15200.0]])
    for v_z in (0.3, -0.3):
        air_body = np.array([[0.0, 0.0, v_z]])
        loss = drag.rotor_axial_loss(np.array([[v_z]]), rpm)
        np.testing.assert_allclose(loss, airframe.rotor_drag_z * rpm * RPM_TO_RAD_S * v_z, rtol=1e-12)
        assert np.all(np.sign(loss) == np.sign(v_z))   # a climb or a downdraft costs thrust
        force_z = drag.force_body(air_body, rpm)[0, 2]
        parasitic = drag.parasitic * abs(v_z) * v_z
        assert force_z == pytest.approx(-(loss.sum() + parasitic), rel=1e-12)


def test_motor_power_scales_with_the_power_ratio():
    from skysim.energy.power import load_power_model

    power = load_power_model()
    thrust = np.array([[0.06, 0.065, 0.07, 0.0]])
    still = power.motor_power_w(thrust)
    per_motor = power.motor_power_w_per_g * thrust / power.gravity_m_s2 * 1000.0 + \
        power.motors_spinning_power_w / power.motor_count * (thrust > 0)
    assert still[0] == pytest.approx(per_motor.sum(), rel=1e-12)
    ratio = np.array([[1.02, 0.98, 1.0, 5.0]])    # a stopped motor draws nothing whatever its ratio
    assert power.motor_power_w(thrust, ratio)[0] == pytest.approx((per_motor * ratio).sum(), rel=1e-12)
    assert power.current_for_power(still, 3.7)[0] == pytest.approx(power.electronics_current_a + still[0] / 3.7)
    low = power.current_for_power(still, 0.5)[0]
    assert low == pytest.approx(power.electronics_current_a + still[0] / power.min_supply_voltage_v)


# -- surface effect ----------------------------------------------------------------------------

def test_surface_thrust_ratio_is_cheeseman_bennett_above_the_floor(rotor, airframe):
    radius = airframe.prop_radius_m
    floor = airframe.ground_effect_min_height_radii * radius
    heights = np.array([floor, 0.02, 0.05, 0.1, 0.3])
    np.testing.assert_allclose(rotor.surface_thrust_ratio(heights), 1.0 / (1.0 - (radius / (4 * heights)) ** 2),
                               rtol=1e-12)
    assert np.all(np.diff(rotor.surface_thrust_ratio(heights)) < 0)


def test_surface_thrust_ratio_is_held_below_the_floor(rotor, airframe):
    radius = airframe.prop_radius_m
    floor = airframe.ground_effect_min_height_radii * radius
    held = 1.0 / (1.0 - (radius / (4 * floor)) ** 2)
    below = rotor.surface_thrust_ratio(np.array([0.0, 0.2 * floor, 0.9 * floor, radius / 4]))
    np.testing.assert_allclose(below, held, rtol=1e-12)
    assert np.all(np.isfinite(below))


def test_surface_thrust_ratio_tends_to_one_far_away(rotor):
    far = rotor.surface_thrust_ratio(np.array([1.0, 10.0]))
    assert far[0] > 1.0
    np.testing.assert_allclose(far, 1.0, atol=1e-4)


def test_surface_below_picks_the_roof_under_a_drone():
    layout = load_layout()
    surfaces = SurfaceBelow(layout)
    b1 = layout.buildings["B1"]
    points = np.array([
        [b1.xmin + 0.01, b1.ymin + 0.01, 1.0],     # over B1's roof, near a corner
        [b1.xmax + 0.05, b1.ymin + 0.01, 1.0],     # just beside it
        [b1.xmin - 0.30, b1.ymin - 0.30, 0.5],     # over open ground
    ])
    np.testing.assert_allclose(surfaces.height(points), [b1.height, 0.0, 0.0])
    heights = {bid: b.height for bid, b in layout.buildings.items()}
    centres = np.array([[(b.xmin + b.xmax) / 2, (b.ymin + b.ymax) / 2] for b in layout.buildings.values()])
    np.testing.assert_allclose(surfaces.height(centres), list(heights.values()))


# -- downwash ----------------------------------------------------------------------------------

def _wake_case(airframe, rotor, positions):
    k = len(positions)
    pos = np.array(positions, dtype=float)
    rot = np.repeat(np.eye(3)[None], k, axis=0)
    airspeed = np.zeros((k, 3))
    thrust = np.full((k, 4), _hover(airframe)[0])
    return RotorWakes(airframe, rotor).rotor_airspeed(pos, rot, airspeed, thrust)


def test_one_drone_meets_no_wake(airframe, rotor):
    assert _wake_case(airframe, rotor, [(0.0, 0.0, 1.0)]) is None


def test_drone_beside_another_meets_no_wake(airframe, rotor):
    assert _wake_case(airframe, rotor, [(0.0, 0.0, 1.0), (1.0, 0.0, 1.0)]) is None
    assert _wake_case(airframe, rotor, [(0.0, 0.0, 1.0), (1.0, 0.0, 0.7)]) is None


def test_drone_below_another_meets_its_jet(airframe, rotor, rho):
    """Upper drone at 1.0 m, one 0.3 m directly below, one 1 m beside the lower one. Only the
    lower one's rotors get air moving down, at the round jet's speed at each hub: within the
    potential core the centreline speed is the far-wake speed 2 v_h, across the axis the
    (1 - eta^2)^2 profile of a cone of half-angle alpha from an outlet of radius sqrt(2) R."""
    gap = 0.3
    air = _wake_case(airframe, rotor, [(0.0, 0.0, 1.0), (0.0, 0.0, 1.0 - gap), (1.0, 0.0, 1.0 - gap)])
    assert air is not None and air.shape == (3, 4, 3)
    np.testing.assert_array_equal(air[0], 0.0)   # the upper drone: nothing from below
    np.testing.assert_array_equal(air[2], 0.0)   # beside: nothing
    radius = airframe.prop_radius_m
    outlet = math.sqrt(2.0) * radius
    assert gap < airframe.wake_core_length_diameters * 2 * outlet  # inside the potential core
    cone = outlet + gap * math.tan(math.radians(airframe.wake_spread_half_angle_deg))
    eta = airframe.arm_m / cone      # hubs lie one arm from the axis
    jet = 2.0 * _v_h(_hover(airframe)[0], rho, radius) * (1 - eta**2) ** 2
    # Air moving down at the rotors: the rotors move up relative to it (V_c > 0).
    np.testing.assert_allclose(air[1, :, 2], jet, rtol=1e-9)
    np.testing.assert_allclose(air[1, :, :2], 0.0, atol=1e-12)
    assert jet > 1.0


def test_wake_weakens_far_below(airframe, rotor):
    near = _wake_case(airframe, rotor, [(0.0, 0.0, 1.5), (0.0, 0.0, 1.2)])
    far = _wake_case(airframe, rotor, [(0.0, 0.0, 1.5), (0.0, 0.0, 0.2)])
    assert near is not None and far is not None
    assert 0.0 < far[1, 0, 2] < near[1, 0, 2]


# -- motor spread ------------------------------------------------------------------------------

def test_motor_spread_draws_are_seeded():
    spread = load_motor_spread()
    a = spread.draw(5, np.random.default_rng(7))
    b = spread.draw(5, np.random.default_rng(7))
    c = spread.draw(5, np.random.default_rng(8))
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])
    assert not np.array_equal(a[0], c[0])


def test_motor_spread_has_its_configured_sd_and_is_clipped():
    spread = MotorSpread(kf_relative_sd=0.02, power_relative_sd=0.05, clip_sd=3.0)
    kf, power = spread.draw(40_000, np.random.default_rng(1))
    # A normal clipped at 3 sd keeps 98.6 % of its sd; allow sampling error on top.
    assert np.std(kf) == pytest.approx(0.02, rel=0.03)
    assert np.std(power) == pytest.approx(0.05, rel=0.03)
    assert np.mean(kf) == pytest.approx(1.0, abs=1e-3)
    tight = MotorSpread(kf_relative_sd=0.02, power_relative_sd=0.05, clip_sd=1.0)
    kf, power = tight.draw(10_000, np.random.default_rng(2))
    assert np.max(np.abs(kf - 1)) <= 0.02 + 1e-12
    assert np.max(np.abs(power - 1)) <= 0.05 + 1e-12
    assert np.max(np.abs(kf - 1)) == pytest.approx(0.02)   # the clip is reached, not avoided


def test_shipped_motor_spread_loads():
    spread = load_motor_spread()
    assert 0 < spread.kf_relative_sd <= 0.2 and 0 < spread.power_relative_sd <= 0.2 and spread.clip_sd > 0


_GOOD_SPREAD = """
[kf]
relative_sd = 0.02
source = "s"
[power]
relative_sd = 0.02
source = "s"
[draw]
clip_sd = 3.0
source = "s"
"""


@pytest.mark.parametrize("bad, message", [
    (_GOOD_SPREAD.replace("[power]\nrelative_sd = 0.02\nsource = \"s\"\n", ""), "missing section"),
    (_GOOD_SPREAD.replace("relative_sd = 0.02", "relative_sd = -0.01", 1), "relative_sd"),
    (_GOOD_SPREAD.replace("relative_sd = 0.02", "relative_sd = 0.5", 1), "relative_sd"),
    (_GOOD_SPREAD.replace("clip_sd = 3.0", "clip_sd = \"three\""), "clip_sd"),
    (_GOOD_SPREAD.replace("source = \"s\"\n[power]", "[power]"), "source"),
    (_GOOD_SPREAD + "\n[extra]\nx = 1\n", "unknown section"),
    ("[kf\nrelative_sd = 0.02", "not valid TOML"),
])
def test_load_motor_spread_rejects_bad_files(tmp_path, bad, message):
    path = tmp_path / "spread.toml"
    path.write_text(bad)
    with pytest.raises(ConfigError, match=message) as info:
        load_motor_spread(path)
    assert str(path) in str(info.value)


def test_load_motor_spread_accepts_the_good_file(tmp_path):
    path = tmp_path / "spread.toml"
    path.write_text(_GOOD_SPREAD)
    assert load_motor_spread(path) == MotorSpread(0.02, 0.02, 3.0)


# -- airframe checks ---------------------------------------------------------------------------

def _urdf_with(tmp_path, name, value):
    text = shipped("assets", "drones", "cf21x.urdf").read_text()
    start = text.index(f'{name}="')
    end = text.index('"', start + len(name) + 2)
    path = tmp_path / "af.urdf"
    path.write_text(text[:start] + f'{name}="{value}' + text[end:])
    return path


def test_airframe_rejects_figure_of_merit_above_one(tmp_path):
    with pytest.raises(ConfigError, match="figure_of_merit"):
        load_airframe(_urdf_with(tmp_path, "figure_of_merit", "1.2"))


def test_airframe_rejects_induced_factor_below_one(tmp_path):
    with pytest.raises(ConfigError, match="induced_power_factor"):
        load_airframe(_urdf_with(tmp_path, "induced_power_factor", "0.9"))


def test_airframe_rejects_a_wide_wake(tmp_path):
    with pytest.raises(ConfigError, match="wake_spread_half_angle_deg"):
        load_airframe(_urdf_with(tmp_path, "wake_spread_half_angle_deg", "50"))


def test_edited_urdf_helper_keeps_a_valid_file(tmp_path):
    assert load_airframe(_urdf_with(tmp_path, "figure_of_merit", "0.5")).figure_of_merit == 0.5


# -- in PyBullet -------------------------------------------------------------------------------

def _two_towers():
    towers = [{"id": f"T{n}", "center": [x, 0.0], "size": [0.2, 0.2], "height": 0.3}
              for n, x in (("A", 0.0), ("B", 2.0))]
    nodes = [{"id": n, "building": f"T{n}", "pads": [[0.0, 0.0]]} for n in ("A", "B")]
    return parse_layout({"name": "hover", "description": "two towers", "source": "test",
                         "clearance_m": 0.15, "ceiling_m": 1.6, "ground": [-1.0, 3.0, -1.0, 1.0],
                         "buildings": towers, "nodes": nodes, "edges": [{"nodes": ["A", "B"]}]}, "test")


def _hover_current(wind, settle_s=6.0, measure_s=4.0):
    """Mean battery current of one bare drone hovering 0.7 m above its roof (1 m up)."""
    from skysim.flight.fleet import Fleet
    from skysim.flight.fleet_spec import FleetSpec

    plan = dataclasses.replace(load_plan_settings(), hover_s=60.0)
    with Fleet(FleetSpec(_two_towers(), 1, plan_settings=plan, wind=wind, build=load_build("cf21_bare"))) as fleet:
        fleet.pads.place(0, "A")
        fleet.schedule(0, "B", 0.0, cruise_altitude=1.0)
        events = fleet.run(until_s=settle_s + measure_s, stop_on=frozenset({EventKind.CRASHED}))
        assert not events or events[-1].kind != EventKind.CRASHED
        table = fleet.telemetry()
    steady = (table["phase"] == "hover") & (table["time_ms"] >= settle_s * 1000)
    assert steady.sum() >= 30
    return float(table["current_a"][steady].mean())


def test_hover_current_in_downdraft_and_side_wind():
    calm = _hover_current(NoWind())
    down = _hover_current(ConstantWind((0.0, 0.0, -0.3)))
    side = _hover_current(ConstantWind((2.0, 0.0, 0.0)))
    # Downdraft: about +1.3 % of motor power (formula above); well above the controller's
    # jitter (a few 0.01 %).
    assert down > calm * 1.005
    # A steady 2 m/s side wind: translational lift saves more than drag and profile cost.
    assert side <= calm * 1.001


def test_fidelity_hover_near_a_pad_saves_power_by_the_surface_ratio(airframe, rotor):
    """Feet 2 cm above the pad: the same lift for the OGE thrust T / (T_IGE / T_OGE), so the
    stand's affine power falls on its thrust-proportional part by that ratio."""
    from skysim.campaign.fidelity import TOWER_HEIGHT_M, hover_motor_power
    from skysim.energy.power import load_power_model

    far = hover_motor_power(measure_s=1.0)
    near = hover_motor_power(gap_m=0.02, measure_s=1.0)
    spinning = load_power_model().motors_spinning_power_w
    ratio = float(rotor.surface_thrust_ratio(np.array(near["mean_z_m"] + airframe.rotor_plane_height_m
                                                      - TOWER_HEIGHT_M)))
    assert ratio > 1.01
    expected = (far["motor_power_w"] - spinning) / ratio + spinning
    assert near["motor_power_w"] == pytest.approx(expected, rel=3e-3)
    assert near["motor_power_w"] < far["motor_power_w"]

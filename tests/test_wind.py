"""Behaviour of the wind fields, the direction helpers and the paper's presets."""

from pathlib import Path

import numpy as np
import pytest

from epds.core.errors import ConfigError
from epds.core.layout import Building, load_layout
from epds.core.paths import shipped
from skysim.world.city_flow import CityFlow, load_city_flow_settings
from skysim.world.wind import (
    CompositeWind,
    ConstantWind,
    FanWind,
    Gusts,
    NoWind,
    relative_direction_deg,
    speed_and_direction,
)
from skysim.world.wind_spec import load_presets, wind_from_spec

CITY = (-1.0, 1.5, 0.0, 2.0)
CENTRE = np.array([[0.25, 1.0, load_presets().fan.outlet_height_m]])


def make_fan(gusts=None, speed=3.0):
    """A fan at the origin blowing East."""
    return FanWind([0, 0, 0], [1, 0, 0], speed, 0.15, 10.0, core_length_diameters=5.8, gusts=gusts)


def make_gusts(seed, intensity=0.2):
    return Gusts(intensity, modes=6, band_hz=(0.2, 5.0), convective_speed=2.0, seed=seed)


def angle_between(a_deg, b_deg):
    """Signed smallest difference of two bearings, so 359.9 and 0 are 0.1 apart."""
    return (a_deg - b_deg + 180.0) % 360.0 - 180.0


def time_series(field, point, times):
    return np.stack([field.velocity(t, point)[0] for t in times])


def test_fan_speed_decays_along_axis_beyond_core():
    fan = make_fan()
    core = 5.8 * 0.3
    x = np.linspace(core, 6.0, 20)
    speed = np.linalg.norm(fan.velocity(0.0, np.column_stack([x, 0 * x, 0 * x])), axis=1)
    assert np.all(np.diff(speed) < 0)
    assert speed[0] == pytest.approx(3.0)
    assert speed[-1] == pytest.approx(3.0 * core / 6.0)


def test_fan_blows_along_its_axis_and_falls_off_radially():
    fan = make_fan()
    radii = np.linspace(0.0, 0.4, 9)
    pts = np.column_stack([np.full_like(radii, 2.0), radii, np.zeros_like(radii)])
    vel = fan.velocity(0.0, pts)
    assert np.all(vel[:, 0] >= 0) and np.allclose(vel[:, 1:], 0)
    assert np.all(np.diff(vel[:, 0]) < 0)


def test_fan_is_still_outside_its_cone_and_behind_it():
    fan = make_fan()
    pts = np.array([[2.0, 1.5, 0.0], [2.0, 0.0, -1.5], [-0.5, 0.0, 0.0], [0.5, 0.5, 0.5]])
    assert np.array_equal(fan.velocity(3.0, pts), np.zeros((4, 3)))


def test_fan_cone_edge_widens_with_distance():
    fan = make_fan()
    off_axis = np.array([[1.0, 0.4, 0.0], [3.0, 0.4, 0.0]])
    speed = np.linalg.norm(fan.velocity(0.0, off_axis), axis=1)
    assert speed[0] == 0.0 and speed[1] > 0.0


def test_gusts_are_seeded_and_stateless():
    pts = np.array([[2.0, 0.0, 0.0], [2.5, 0.1, 0.05]])
    a, b, c = make_fan(make_gusts(7)), make_fan(make_gusts(7)), make_fan(make_gusts(8))
    later_first = a.velocity(12.3, pts)
    a.velocity(0.4, pts)
    assert np.array_equal(a.velocity(12.3, pts), later_first)
    assert np.array_equal(b.velocity(12.3, pts), later_first)
    assert not np.allclose(c.velocity(12.3, pts), later_first)


def test_gusts_vary_in_time_and_space():
    fan = make_fan(make_gusts(3))
    pts = np.array([[2.0, 0.0, 0.0], [2.0, 0.2, 0.0]])
    mean = fan.mean_velocity(pts)
    now, later = fan.velocity(1.0, pts) - mean, fan.velocity(1.7, pts) - mean
    assert not np.allclose(now, later)
    assert not np.allclose(now[0] / np.linalg.norm(mean[0]), now[1] / np.linalg.norm(mean[1]))


def test_gusts_are_zero_mean_with_the_stated_intensity():
    intensity = 0.2
    fan = make_fan(make_gusts(11, intensity))
    point = np.array([[2.5, 0.05, 0.0]])
    mean = fan.mean_velocity(point)[0]
    series = time_series(fan, point, np.arange(0.0, 600.0, 0.05)) - mean
    local_speed = np.linalg.norm(mean)
    assert np.all(np.abs(series.mean(axis=0)) < 0.02 * local_speed)
    assert np.allclose(series.std(axis=0), intensity * local_speed, rtol=0.1)


@pytest.mark.parametrize(
    "spec, toward, from_deg",
    [("N6.1", (0, -1), 0.0), ("E6.1", (-1, 0), 90.0), ("S6.1", (0, 1), 180.0),
     ("N7.6", (0, -1), 0.0), ("E7.6", (-1, 0), 90.0), ("S7.6", (0, 1), 180.0)],
)
def test_presets_give_named_speed_and_direction_at_city_centre(spec, toward, from_deg):
    wind = wind_from_spec(spec, CITY, seed=5)
    named_kmh = float(spec[1:])
    series = time_series(wind, CENTRE, np.arange(0.0, 200.0, 0.05))
    speed_kmh, direction = speed_and_direction(series.mean(axis=0, keepdims=True))
    assert speed_kmh[0] == pytest.approx(named_kmh, rel=0.03)
    assert abs(angle_between(direction[0], from_deg)) < 1.0
    mean = wind.mean_velocity(CENTRE)[0]
    assert np.allclose(mean[:2] / np.linalg.norm(mean), toward)
    assert np.linalg.norm(mean) * 3.6 == pytest.approx(named_kmh, rel=1e-9)
    assert np.std(np.linalg.norm(series, axis=1)) > 0.05 * np.linalg.norm(mean)


@pytest.mark.parametrize("spec, inside", [("N6.1", lambda p: p[1] > CITY[3]),
                                          ("S6.1", lambda p: p[1] < CITY[2]),
                                          ("E6.1", lambda p: p[0] > CITY[1])])
def test_preset_fan_stands_outside_the_city_on_its_side(spec, inside):
    assert inside(wind_from_spec(spec, CITY, seed=0).position)


def test_spec_forms_are_equivalent():
    a = wind_from_spec("N6.1", CITY, seed=2)
    pts = np.array([[0.3, 1.2, 0.5], [0.0, 0.5, 0.4]])
    for spec in ("n6.1", "N:6.1", " n:6.1 "):
        same = wind_from_spec(spec, CITY, seed=2)
        assert np.array_equal(same.velocity(4.0, pts), a.velocity(4.0, pts))


def test_none_and_const_specs():
    pts = np.array([[0.0, 0.0, 0.0], [5.0, -3.0, 1.0]])
    assert np.array_equal(wind_from_spec("none", CITY, seed=0).velocity(1.0, pts), np.zeros((2, 3)))
    const = wind_from_spec("const:1.5,-0.5,0", CITY, seed=0).velocity(1.0, pts)
    assert np.array_equal(const, np.tile([1.5, -0.5, 0.0], (2, 1)))


def test_paper_preset_names():
    assert load_presets().names() == ["none", "N6.1", "S6.1", "E6.1", "N7.6", "S7.6", "E7.6"]


def test_composite_sums_fields_and_plus_builds_one():
    fan = make_fan(make_gusts(1))
    draught = ConstantWind([0.0, 0.3, -0.1])
    pts = np.array([[2.0, 0.0, 0.0], [3.0, 0.1, 0.0], [-2.0, 0.0, 0.0]])
    expected = fan.velocity(2.5, pts) + draught.velocity(2.5, pts)
    assert np.allclose(CompositeWind([fan, draught]).velocity(2.5, pts), expected)
    combined = fan + draught + NoWind()
    assert isinstance(combined, CompositeWind) and len(combined.fields) == 3
    assert np.allclose(combined.velocity(2.5, pts), expected)


def test_speed_and_direction_reports_where_wind_comes_from():
    wind = np.array([[0.0, -1.0, 0.0], [-2.0, 0.0, 0.5], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0],
                     [0.0, 0.0, 0.0], [-1.0, -1.0, 0.0]])
    speed, direction = speed_and_direction(wind)
    assert np.allclose(speed, [3.6, 7.2, 3.6, 3.6, 0.0, 3.6 * np.sqrt(2)])
    assert np.allclose(direction, [0.0, 90.0, 180.0, 270.0, 0.0, 45.0])


def test_relative_direction_head_tail_and_side_winds():
    east, north = 0.0, np.pi / 2
    from_deg = np.array([90.0, 270.0, 0.0, 180.0, 90.0, 270.0])
    course = np.array([east, east, north, north, north, north])
    assert np.allclose(relative_direction_deg(from_deg, course), [0.0, 180.0, 0.0, 180.0, 90.0, 270.0])


def test_relative_direction_of_a_drone_flying_into_a_fan():
    wind = np.array([[-1.5, 0.0, 0.0], [1.5, 0.0, 0.0]])
    _, from_deg = speed_and_direction(wind)
    rel = relative_direction_deg(from_deg, np.array([0.0, 0.0]))
    assert np.allclose(rel, [0.0, 180.0])
    assert np.all((rel >= 0) & (rel < 360))


@pytest.mark.parametrize("spec, hint", [("X6.1", "unknown side"), ("north", "unknown preset"),
                                        ("N6.1km", "unknown preset"), ("N-6.1", "must lie in 0-100 km/h"),
                                        ("N500", "must lie in 0-100 km/h"), ("const:1e9,0,0", "beyond the 100 km/h"),
                                        ("const:1,2", "three numbers"), ("", "unknown preset")])
def test_bad_specs_say_what_is_valid(spec, hint):
    with pytest.raises(ConfigError) as err:
        wind_from_spec(spec, CITY, seed=0)
    message = str(err.value)
    assert hint in message
    assert "N6.1" in message and "E7.6" in message and "const:vx,vy,vz" in message


def _presets_with(tmp_path: Path, old: str, new: str) -> Path:
    text = shipped("assets", "wind", "presets.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "presets.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    return path


@pytest.mark.parametrize("old, new, named", [
    ("outlet_radius_m = 0.5", "outlet_radius_m = -0.5", "fan.outlet_radius_m"),
    ("turbulence_intensity = 0.15", "turbulence_intensity = 0.15\nswirl = 2", "swirl"),
    ("gust_modes = 6", "", "gust_modes"),
    ("speeds_kmh = [6.1, 7.6]", "speeds_kmh = [6.1, -7.6]", "paper.speeds_kmh"),
    ('from = ["N", "S", "E"]', 'from = ["N", "Q"]', "paper.from"),
    ("[fan]", "[fan", "not valid TOML"),
])
def test_bad_presets_file_names_the_problem(tmp_path, old, new, named):
    path = _presets_with(tmp_path, old, new)
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        load_presets(path)
    with pytest.raises(ConfigError):
        wind_from_spec("N6.1", CITY, seed=0, presets_path=path)


def test_bad_fan_geometry_is_rejected():
    with pytest.raises(ConfigError, match="spread half-angle"):
        FanWind([0, 0, 0], [1, 0, 0], 2.0, 0.15, 95.0, core_length_diameters=5.8)
    with pytest.raises(ConfigError, match="direction"):
        FanWind([0, 0, 0], [0, 0, 0], 2.0, 0.15, 10.0, core_length_diameters=5.8)


# -- the wind meeting the city ------------------------------------------------------------------

CUBE = Building("C", (0.0, 0.0), (0.3, 0.3), 0.3)
"""A cube, so its scaling length R is its height."""
NORTH_WIND = ConstantWind([0.0, -2.0, 0.0])
"""2 m/s from North: the cube's north face is windward, its wake lies to the South."""


def cube_flow(base=NORTH_WIND, buildings=(CUBE,)):
    return CityFlow(base, buildings)


def column(x, y, z):
    """Points (N, 3) from scalars or equal-length sequences."""
    x, y, z = np.broadcast_arrays(np.atleast_1d(x), np.atleast_1d(y), np.atleast_1d(z))
    return np.column_stack([x, y, z]).astype(float)


def horizontal_speed(vel):
    return np.hypot(vel[:, 0], vel[:, 1])


def test_upwash_in_front_of_the_windward_face_and_over_its_roof_edge():
    flow, settings = cube_flow(), load_city_flow_settings()
    front = column(0.0, 0.15 + 0.02, [0.22, 0.26, 0.30, 0.36])
    roof_edge = column(0.0, 0.15 - 0.02, [0.32, 0.40])
    w = flow.velocity(0.0, np.vstack([front, roof_edge]))[:, 2]
    assert np.all(w > 0)
    assert w.max() <= settings.upwash.share * 2.0 + 1e-12
    at_face = flow.velocity(0.0, column(0.0, 0.15, 0.3))[0, 2]
    assert at_face == pytest.approx(settings.upwash.share * 2.0)


def test_below_the_stagnation_height_the_flow_turns_down():
    w = cube_flow().velocity(0.0, column(0.0, 0.17, [0.05, 0.1, 0.15]))[:, 2]
    assert np.all(w < 0)


def test_upwash_fades_with_distance_upstream_and_is_zero_far_away():
    distances = np.linspace(0.0, 0.25, 6)
    w = cube_flow().velocity(0.0, column(0.0, 0.15 + distances, 0.3))[:, 2]
    assert np.all(np.diff(w) < 0) and w[-1] > 0
    far = column([0.0, 3.0, -2.0], [1.0, 0.0, 0.0], [0.3, 0.3, 0.3])
    assert np.array_equal(cube_flow().velocity(0.0, far)[:, 2], np.zeros(3))


def test_upwash_follows_the_wind_to_the_other_face():
    south_wind = ConstantWind([0.0, 2.0, 0.0])
    north_face = column(0.0, 0.17, 0.28)
    assert cube_flow().velocity(0.0, north_face)[0, 2] > 0
    assert cube_flow(south_wind).velocity(0.0, north_face)[0, 2] <= 0
    assert cube_flow(south_wind).velocity(0.0, column(0.0, -0.17, 0.28))[0, 2] > 0


def test_shelter_lowers_the_speed_behind_a_building_and_recovers_downstream():
    behind = np.array([0.1, 0.3, 0.6, 0.9, 1.2])
    pts = column(0.0, -0.15 - behind, 0.2)
    speed = horizontal_speed(cube_flow().velocity(0.0, pts))
    depth = load_city_flow_settings().wake.shelter_depth
    assert speed[0] == pytest.approx(2.0 * (1 - depth))
    assert np.all(speed < 2.0) and np.all(np.diff(speed) >= 0) and speed[-1] > speed[0]
    assert horizontal_speed(cube_flow().velocity(0.0, column(0.0, -3.0, 0.2)))[0] == 2.0


def test_no_shelter_beside_the_wake_or_well_above_the_roof():
    beside = column([0.6, -0.6], -0.4, 0.2)
    above = column(0.0, -0.4, 0.8)
    flow = cube_flow()
    assert np.array_equal(flow.velocity(0.0, beside), NORTH_WIND.velocity(0.0, beside))
    assert np.array_equal(flow.velocity(0.0, above), NORTH_WIND.velocity(0.0, above))


def test_flow_descends_into_the_cavity():
    w = cube_flow().velocity(0.0, column(0.0, -0.15 - np.array([0.1, 0.2, 0.3]), 0.28))[:, 2]
    assert np.all(w < 0)


def test_far_from_buildings_the_fan_and_its_gusts_are_unchanged():
    fan = make_fan(make_gusts(4))
    flow = cube_flow(fan, [Building("far", (2.0, 3.0), (0.2, 0.2), 0.3)])
    pts = np.array([[2.0, 0.0, 0.0], [2.5, 0.1, 0.05], [4.0, -0.2, 0.1]])
    for t in (0.0, 1.3, 7.7):
        assert np.array_equal(flow.velocity(t, pts), fan.velocity(t, pts))
    assert np.array_equal(flow.mean_velocity(pts), fan.mean_velocity(pts))


def test_still_air_stays_still_among_buildings():
    pts = column([0.0, 0.0, 0.0], [0.17, -0.3, 0.1], [0.28, 0.2, 0.35])
    assert np.array_equal(cube_flow(NoWind()).velocity(3.0, pts), np.zeros((3, 3)))
    assert np.array_equal(wind_from_spec("none", CITY, 0, buildings=[CUBE]).velocity(3.0, pts),
                          np.zeros((3, 3)))
    behind_the_fan = cube_flow(make_fan(make_gusts(2)), [Building("B", (-0.5, 0.0), (0.2, 0.2), 0.3)])
    assert np.array_equal(behind_the_fan.velocity(1.0, column(-0.5, 0.12, 0.25)), np.zeros((1, 3)))


def test_a_sheltered_building_gets_less_upwash():
    lone = cube_flow()
    upstream_beyond_its_cavity = Building("T", (0.0, 1.0), (0.3, 0.3), 0.5)
    behind_a_tower = cube_flow(buildings=(CUBE, upstream_beyond_its_cavity))
    front = column(0.0, 0.17, 0.3)
    assert 0 < behind_a_tower.velocity(0.0, front)[0, 2] < lone.velocity(0.0, front)[0, 2]


def test_city_flow_is_vectorised_and_seeded():
    layout = load_layout()
    rng = np.random.default_rng(1)
    lo, hi = layout.bounds()[::2], layout.bounds()[1::2]
    pts = np.column_stack([rng.uniform(lo[0], hi[0], 200), rng.uniform(lo[1], hi[1], 200),
                           rng.uniform(0.0, 0.9, 200)])
    a = wind_from_spec("N6.1", layout.bounds(), 3, buildings=layout.buildings.values())
    b = wind_from_spec("N6.1", layout.bounds(), 3, buildings=layout.buildings.values())
    c = wind_from_spec("N6.1", layout.bounds(), 4, buildings=layout.buildings.values())
    together = a.velocity(2.5, pts)
    one_by_one = np.vstack([a.velocity(2.5, p[None]) for p in pts])
    assert np.allclose(together, one_by_one, rtol=1e-12, atol=1e-15)
    assert np.array_equal(b.velocity(2.5, pts), together)
    assert not np.allclose(c.velocity(2.5, pts), together)
    bare = wind_from_spec("N6.1", layout.bounds(), 3)
    assert not np.allclose(together, bare.velocity(2.5, pts))


@pytest.mark.parametrize("old, new, named", [
    ("shelter_depth = 0.75", "shelter_depth = 1.0", "shelter_depth"),
    ("share = 0.44", "share = 0.44\nswirl = 1", "swirl"),
    ("cavity_length_in_R = 1.5", "", "cavity_length_in_R"),
    ("[wake]", "[wakes]", "wake"),
])
def test_bad_city_flow_file_names_the_problem(tmp_path, old, new, named):
    text = shipped("assets", "wind", "city_flow.toml").read_text(encoding="utf-8")
    assert old in text
    path = tmp_path / "city_flow.toml"
    path.write_text(text.replace(old, new, 1), encoding="utf-8")
    with pytest.raises(ConfigError, match=named):
        load_city_flow_settings(path)
    with pytest.raises(ConfigError):
        wind_from_spec("N6.1", CITY, 0, buildings=[CUBE], city_flow_path=path)


def test_upwash_at_the_windward_roof_edge_is_the_share_of_the_local_jet_speed():
    fan = FanWind([0.0, 2.0, 0.3], [0, -1, 0], 2.5, 0.3, 10.0, core_length_diameters=5.8)
    flow, share = cube_flow(fan), load_city_flow_settings().upwash.share
    edge = column([0.0, 0.05], 0.15, 0.3)
    approach = horizontal_speed(fan.mean_velocity(edge))
    assert np.all(approach > 0) and approach[0] != approach[1]
    assert np.allclose(flow.mean_velocity(edge)[:, 2], share * approach, rtol=1e-12)


def test_wake_recovers_by_the_decay_law_and_ends():
    wake = load_city_flow_settings().wake
    cavity = wake.cavity_length_in_R * 0.3
    behind = cavity * np.array([1.0, 1.5, 2.0, 2.5])
    speed = horizontal_speed(cube_flow().velocity(0.0, column(0.0, -0.15 - behind, 0.2)))
    recovered = (1.0 / wake.length_in_cavities) ** wake.decay_exponent
    deficit = ((cavity / behind) ** wake.decay_exponent - recovered) / (1.0 - recovered)
    assert np.allclose(speed, 2.0 * (1.0 - wake.shelter_depth * deficit), rtol=1e-12)
    beyond = column(0.0, -0.15 - cavity * wake.length_in_cavities - 1e-6, 0.2)
    assert np.array_equal(cube_flow().velocity(0.0, beyond), NORTH_WIND.velocity(0.0, beyond))


def rotate_quarter(xyz, turns):
    """Rotate points or vectors (N, 3) by quarter turns counter-clockwise about the z axis."""
    out = np.array(xyz, dtype=float)
    for _ in range(turns % 4):
        out[:, 0], out[:, 1] = -out[:, 1].copy(), out[:, 0].copy()
    return out


def test_zones_turn_with_the_wind():
    rng = np.random.default_rng(7)
    pts = np.column_stack([rng.uniform(-0.8, 0.8, 400), rng.uniform(-1.2, 1.2, 400),
                           rng.uniform(0.0, 0.7, 400)])
    pts = pts[(np.abs(pts[:, 0]) > 0.15) | (np.abs(pts[:, 1]) > 0.15) | (pts[:, 2] > 0.3)]
    north = cube_flow().velocity(0.0, pts)
    assert np.any(north[:, 2] > 0.1) and np.any(horizontal_speed(north) < 1.0)
    for turns in (1, 2, 3):
        wind = ConstantWind(rotate_quarter([[0.0, -2.0, 0.0]], turns)[0])
        turned = cube_flow(wind).velocity(0.0, rotate_quarter(pts, turns))
        assert np.allclose(turned, rotate_quarter(north, turns), atol=1e-12)


def test_an_opposite_wind_swaps_windward_and_lee():
    south_wind = ConstantWind([0.0, 2.0, 0.0])
    north_side, south_side = column(0.0, 0.15 + 0.1, 0.2), column(0.0, -0.15 - 0.1, 0.2)
    assert horizontal_speed(cube_flow().velocity(0.0, south_side))[0] < 1.0
    assert horizontal_speed(cube_flow().velocity(0.0, north_side))[0] == pytest.approx(2.0)
    assert horizontal_speed(cube_flow(south_wind).velocity(0.0, north_side))[0] < 1.0
    assert horizontal_speed(cube_flow(south_wind).velocity(0.0, south_side))[0] == pytest.approx(2.0)


def test_gusts_pass_through_the_cavity_scaled_by_its_shelter():
    fan = FanWind([0.0, 2.0, 0.2], [0, -1, 0], 2.5, 0.3, 10.0, core_length_diameters=5.8,
                  gusts=make_gusts(5, intensity=0.1))
    flow, depth = cube_flow(fan), load_city_flow_settings().wake.shelter_depth
    in_cavity = column(0.0, -0.15 - 0.1, 0.15)
    for t in (0.0, 0.7, 2.9):
        base = fan.velocity(t, in_cavity)
        assert np.allclose(flow.velocity(t, in_cavity)[0, :2], (1 - depth) * base[0, :2], rtol=1e-12)


def test_the_mean_flow_has_no_step_at_any_face():
    """Along lines through every zone edge, the largest change between neighbouring samples
    shrinks with their spacing, as a continuous field's does and a step's would not."""
    flow = cube_flow()

    def largest_jump(line, step):
        pts = line(np.arange(-0.6, 0.6, step))
        vel = flow.velocity(0.0, pts)
        outside = ~((np.abs(pts[:, 0]) < 0.15) & (np.abs(pts[:, 1]) < 0.15) & (pts[:, 2] < 0.3))
        return np.abs(np.diff(vel, axis=0))[outside[1:] & outside[:-1]].max()

    lines = [lambda s: column(0.2, s, 0.2),    # beside the cube, through its windward and lee planes
             lambda s: column(0.17, s, 0.32),  # just above roof height, off to the side
             lambda s: column(s, 0.16, 0.25),  # along the windward face, past its side edges
             lambda s: column(s, -0.3, 0.2),   # across the cavity
             lambda s: column(0.0, s, 0.34)]   # over the roof along the wind
    for line in lines:
        coarse, fine = largest_jump(line, 1e-3), largest_jump(line, 1e-4)
        assert 0 < coarse < 0.2 and fine < 0.3 * coarse

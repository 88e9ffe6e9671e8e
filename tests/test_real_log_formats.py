"""Real Crazyflie log formats through the one reader (epds.core.logs) into flight segments.

Each format is built synthetically in tmp_path with the real header: a ground part, a flight
whose vbat sags from 3.9 to 3.8 V, a ground part. The tests check how many flights come out,
that the ground rows before take-off and after landing are left out (the first and last kept
sample times) and the one-line errors for logs that cannot be used.
"""

from __future__ import annotations

import csv
import json
import re
from dataclasses import replace

import numpy as np
import pytest

from epds.cli import main
from epds.core.errors import ConfigError
from epds.core.logs import column_name, read_columns, standardise_columns
from epds.core.paths import shipped
from epds.ecp.data import load_config, load_dataset, load_logs
from test_ecp_support import tiny_config_text

REST_V, LANDED_V = 3.95, 3.85
"""Resting vbat before take-off and after landing (the cell recovers once the motors stop)."""


@pytest.fixture(scope="module")
def config():
    return load_config()


def _sag(count: int) -> list[float]:
    """A flight's vbat: 3.9 V at take-off down to 3.8 V at landing."""
    return [round(3.9 - 0.1 * i / (count - 1), 5) for i in range(count)]


def _write(path, header, rows):
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        writer.writerows(rows)
    return path


def _cf20_log(path, ground=150, flying=2000, landed=100, z0=-0.22):
    """A Crazyflie 2.0 battery-flight log: no time column, 10 ms, z_estimate offset on the ground."""
    rows = [[0.1, 1.1, z0, REST_V] for _ in range(ground)]
    rows += [[0.1 + 1e-4 * i, 1.1, z0 + 0.8, v] for i, v in enumerate(_sag(flying))]
    rows += [[0.3, 1.1, z0 + 0.01, LANDED_V] for _ in range(landed)]
    return _write(path, ["x_estimate", "y_estimate", "z_estimate", "battery_voltage"], rows)


def _hover_test(name, start_s, off_before, on, off_after, thrust=40000, idle_before=0):
    """One hover test's rows: motors off (the last ``idle_before`` of them at a command of 500,
    below motors_off_thrust), ``on`` rows at ``thrust`` whose last five ramp down, motors off."""
    ramp = [36000, 28000, 20000, 12000, 4000]
    commands = [0] * (off_before - idle_before) + [500] * idle_before
    commands += [thrust] * (on - len(ramp)) + ramp + [0] * off_after
    vbat = [REST_V] * off_before + _sag(on) + [LANDED_V] * off_after
    return [[round(start_s + 0.1 * i, 3), v, c, name] for i, (v, c) in enumerate(zip(vbat, commands))]


HOVER_HEADER = ["timestamp (s)", "battery_voltage (V)", "thrust", "source_file"]
TEST_A = "battery_thrust_test_40000_20250702_150000.csv"
TEST_B = "battery_thrust_test_35000_20250702_151000.csv"
TEST_GROUND = "battery_thrust_test_32000_20250702_150500.csv"


def _hover_file(path):
    """Three tests in one file, in the order A, a motors-off test, B; B's clock overlaps A's and
    its name sorts before A's, so only the order of first appearance gives A flight 0."""
    rows = _hover_test(TEST_A, 100.0, 10, 105, 20, idle_before=2)
    rows += [[round(50.0 + 0.1 * i, 3), 3.99, 0, TEST_GROUND] for i in range(115)]
    rows += _hover_test(TEST_B, 100.5, 5, 80, 10, thrust=35000)
    return _write(path, HOVER_HEADER, rows)


def _mission_log(path, ground=20, flying=200, landed=30):
    """A mission log: t (s), x, y, z, vbat every 100 ms, on the floor before and after."""
    rows = [[round(0.1 * i, 2), 0.0, 0.0, 0.0, REST_V] for i in range(ground)]
    rows += [[round(0.1 * (ground + i), 2), 0.01 * i, 0.0, 0.5, v] for i, v in enumerate(_sag(flying))]
    rows += [[round(0.1 * (ground + flying + i), 2), 2.0, 0.0, 0.02, LANDED_V] for i in range(landed)]
    return _write(path, ["t", "x", "y", "z", "vbat"], rows)


# -- the formats -------------------------------------------------------------------------------

def test_crazyflie_2_0_battery_flight_is_trimmed_to_its_flight_at_both_ends(tmp_path, config):
    ds = load_logs([_cf20_log(tmp_path / "Real_path_1.csv")], config, dt=0.01)
    assert ds.report["flights"] == 1 and len(ds.segments) == 1
    seg = ds.segments[0]
    assert seg.time_s[0] == pytest.approx(1.50)  # row 150, the first above -0.22 + 0.1 m
    assert 21.49 - 0.1 < seg.time_s[-1] <= 21.49 + 1e-9  # row 2149, the last airborne one
    assert len(seg) == 200
    assert seg.vbat.max() <= 3.9 + 1e-9 and seg.vbat.min() >= 3.8 - 1e-9  # no resting reading kept
    assert seg.vbat[0] > seg.vbat[-1]


def test_hover_test_csv_gives_one_flight_per_source_file_in_order_of_appearance(tmp_path, config):
    ds = load_logs([_hover_file(tmp_path / "combined_data.csv")], config)
    assert ds.report["flights"] == 2 and ds.report["skipped_ground"] == 1
    by_id = {s.flight_id: s for s in ds.segments}
    assert sorted(by_id) == [0, 2]  # ids follow the tests' first appearance; the motors-off test is 1
    a, b = by_id[0], by_id[2]
    assert TEST_A in a.source and TEST_B in b.source
    # A: 8 rows at 0 and 2 at 500 (below motors_off_thrust) left out; 100 at 40000 and the
    # ramp-down to 4000 kept; 20 motors-off recovery rows left out
    assert a.time_s[0] == pytest.approx(101.0) and a.time_s[-1] == pytest.approx(111.4)
    assert len(a) == 105
    assert b.time_s[0] == pytest.approx(101.0) and b.time_s[-1] == pytest.approx(108.9)
    for seg in (a, b):
        assert seg.vbat[0] == pytest.approx(3.9) and seg.vbat[-1] == pytest.approx(3.8)
        assert seg.vbat.max() <= 3.9 + 1e-9


def test_hover_tests_keep_their_ids_when_a_later_test_restarts_the_clock(tmp_path, config):
    rows = _hover_test(TEST_A, 100.0, 10, 105, 20)
    rows += _hover_test(TEST_B, 0.0, 5, 80, 10)  # B's clock restarts: each test's own clock rises
    ds = load_logs([_write(tmp_path / "tests.csv", HOVER_HEADER, rows)], config)
    first = {s.flight_id: (s.time_s[0], s.time_s[-1]) for s in ds.segments}
    assert first[0] == pytest.approx((101.0, 111.4)) and first[1] == pytest.approx((0.5, 8.4))


def test_rows_of_one_test_out_of_time_order_are_refused_at_the_first_row_back(tmp_path, config):
    rows = _hover_test(TEST_A, 100.0, 10, 105, 20)
    rows = rows[60:] + rows[:60]  # the file's row 76 (line 77) goes back to the test's start
    rows += _hover_test(TEST_B, 0.0, 5, 80, 10)
    with pytest.raises(ConfigError, match=r"the time runs back to 100 s at row 76 \(line 77 of a CSV\) after "
                                          r"113\.4 s at row 75 \(line 76 of a CSV\)"):
        load_logs([_write(tmp_path / "tests.csv", HOVER_HEADER, rows)], config)


def test_motors_off_threshold_is_a_setting(tmp_path, config):
    path = _write(tmp_path / "one.csv", HOVER_HEADER, _hover_test(TEST_A, 100.0, 10, 105, 20, idle_before=2))
    strict = replace(config, data={**config.data, "motors_off_thrust": 0.0})
    seg = load_logs([path], strict).segments[0]
    assert seg.time_s[0] == pytest.approx(100.8)  # the two rows at 500 now count as motors on
    for bad in ("-1.0", "70000.0", '"low"'):
        text = re.sub(r"(?m)^motors_off_thrust = .*$", f"motors_off_thrust = {bad}", tiny_config_text())
        file = tmp_path / "ecp.toml"
        file.write_text(text)
        with pytest.raises(ConfigError, match="motors_off_thrust"):
            load_config(file)


def test_mission_log_with_t_x_y_z_vbat_leaves_out_the_floor(tmp_path, config):
    seg, = load_logs([_mission_log(tmp_path / "mission.csv")], config).segments
    assert seg.time_s[0] == pytest.approx(2.0) and seg.time_s[-1] == pytest.approx(21.9)
    assert len(seg) == 200 and seg.vbat.max() <= 3.9 + 1e-9


@pytest.mark.parametrize("style", ["byte-order mark", "semicolons, decimal commas", "tabs", "mark and semicolons"])
def test_a_mission_log_as_a_spreadsheet_writes_it_reads_as_the_plain_one(tmp_path, config, style):
    """Excel's "CSV UTF-8" starts with a byte-order mark; in many locales it separates fields with
    semicolons and writes decimal commas; loggers often write tabs. Each reads to the same flight."""
    plain = _mission_log(tmp_path / "plain.csv")
    lines = plain.read_text().splitlines()
    if "semicolons" in style:
        lines = [line.replace(",", ";") for line in lines]
        lines = [lines[0]] + [re.sub(r"(\d)\.(\d)", r"\1,\2", line) for line in lines[1:]]
    if style == "tabs":
        lines = [line.replace(",", "\t") for line in lines]
    text = "\r\n".join(lines) + "\r\n"
    styled = tmp_path / "styled.csv"
    styled.write_bytes(("\ufeff" if "mark" in style else "").encode() + text.encode())
    assert "3,9" in styled.read_text(encoding="utf-8-sig") or "semicolons" not in style
    ours, theirs = read_columns(styled), read_columns(plain)
    assert list(ours) == ["t", "x", "y", "z", "vbat"]
    for name in ours:
        np.testing.assert_array_equal(ours[name], theirs[name])
    seg, = load_logs([styled], config).segments
    reference, = load_logs([plain], config).segments
    np.testing.assert_array_equal(seg.vbat, reference.vbat)


def test_a_millisecond_mission_clock_is_refused_with_how_to_name_its_unit(tmp_path, config):
    plain = _mission_log(tmp_path / "plain.csv")
    rows = list(csv.reader(plain.read_text().splitlines()))
    in_ms = [[str(int(round(float(r[0]) * 1000)))] + r[1:] for r in rows[1:]]
    with pytest.raises(ConfigError, match=re.escape("e.g. 't (ms)'")):
        load_logs([_write(tmp_path / "ms.csv", rows[0], in_ms)], config)
    named = load_logs([_write(tmp_path / "named.csv", ["t (ms)"] + rows[0][1:], in_ms)], config).segments
    reference = load_logs([plain], config).segments
    np.testing.assert_allclose(named[0].time_s, reference[0].time_s)


def _two_hop_mission(path, stay=60, stay_v=REST_V):
    """A mission with a stop: 20 rows on the floor, 200 flying, ``stay`` rows back on the floor
    reading ``stay_v``, 150 flying again, 30 on the floor; t (s), x, y, z, vbat every 100 ms."""
    rows, t = [], 0
    for count, z, volts in ((20, 0.0, [REST_V] * 20), (200, 0.5, _sag(200)), (stay, 0.01, [stay_v] * stay),
                            (150, 0.5, _sag(150)), (30, 0.02, [LANDED_V] * 30)):
        rows += [[round(0.1 * (t + i), 2), 0.01 * (t + i), 0.0, z, v] for i, v in enumerate(volts)]
        t += count
    return _write(path, ["t", "x", "y", "z", "vbat"], rows)


def test_a_mission_with_a_stop_gives_one_segment_per_hop_without_the_stop(tmp_path, config):
    """The drone lands, its motors stop (vbat recovers to its rest) and it takes off again."""
    first, second = load_logs([_two_hop_mission(tmp_path / "mission.csv")], config).segments
    assert (first.flight_id, first.segment, second.flight_id, second.segment) == (0, 0, 0, 1)
    assert first.time_s[0] == pytest.approx(2.0) and first.time_s[-1] == pytest.approx(21.9)
    assert second.time_s[0] == pytest.approx(28.0) and second.time_s[-1] == pytest.approx(42.9)
    assert len(first) == 200 and len(second) == 150 and max(first.vbat.max(), second.vbat.max()) <= 3.9 + 1e-9


@pytest.mark.parametrize("stay, stay_v", [(60, 3.8), (15, REST_V)])
def test_a_height_dip_with_the_motors_running_or_a_brief_touch_stays_one_segment(tmp_path, config, stay, stay_v):
    """Without a thrust column, a stay below the airborne height whose vbat does not rise (the
    motors ran: a height estimate's dip), or one shorter than ground_stop_s, is part of the flight."""
    seg, = load_logs([_two_hop_mission(tmp_path / "mission.csv", stay=stay, stay_v=stay_v)], config).segments
    assert seg.segment == 0 and seg.time_s[0] == pytest.approx(2.0)
    assert len(seg) == 200 + stay + 150


def test_a_hover_log_whose_motors_stop_and_start_again_gives_two_segments(tmp_path, config):
    """By the thrust command: 2 s with the motors off between two runs at 40000 split the test."""
    rows = _hover_test(TEST_A, 100.0, 10, 105, 20)
    rows += [[round(113.5 + 0.1 * i, 3), v, 40000, TEST_A] for i, v in enumerate(_sag(60))]
    rows += [[round(119.5 + 0.1 * i, 3), LANDED_V, 0, TEST_A] for i in range(10)]
    first, second = load_logs([_write(tmp_path / "hover.csv", HOVER_HEADER, rows)], config).segments
    assert (first.segment, second.segment) == (0, 1) and first.flight_id == second.flight_id
    assert first.time_s[-1] < 111.5 and second.time_s[0] == pytest.approx(113.5)


def test_crazyflie_client_names_and_its_millisecond_timestamp(tmp_path, config):
    header = ["timestamp", "pm.vbat", "stateEstimate.x", "stateEstimate.y", "stateEstimate.z", "stateEstimate.yaw"]
    rows = [[123450 + 10 * i, REST_V, 0.0, 0.0, 0.01, 90.0] for i in range(100)]
    rows += [[123450 + 10 * (100 + i), v, 0.0, 0.0, 0.6, 90.0] for i, v in enumerate(_sag(1500))]
    rows += [[123450 + 10 * (1600 + i), LANDED_V, 0.0, 0.0, 0.02, 90.0] for i in range(50)]
    seg, = load_logs([_write(tmp_path / "cflib.csv", header, rows)], config).segments
    assert seg.time_s[0] == pytest.approx(124.45) and seg.time_s[-1] == pytest.approx(124.45 + 14.9)
    assert seg.columns["yaw"] == pytest.approx(np.full(len(seg), np.pi / 2))  # degrees become radians
    seconds = [[round(0.01 * i, 2), v, 0.0, 0.0, 0.6, 0.0] for i, v in enumerate(_sag(200))]
    with pytest.raises(ConfigError, match=r"column 'timestamp' steps by 0.01 .*name the column 'timestamp \(s\)'"):
        load_logs([_write(tmp_path / "seconds.csv", header, seconds)], config)


def test_units_in_parentheses_are_read_and_converted(tmp_path, config):
    rows = [[100 * i, 3950.0, 0.0] for i in range(20)]
    rows += [[100 * (20 + i), 1000 * v, 50.0] for i, v in enumerate(_sag(100))]
    rows += [[100 * (120 + i), 3850.0, 1.0] for i in range(10)]
    seg, = load_logs([_write(tmp_path / "units.csv", ["Time (ms)", "vbat [mV]", "z (cm)"], rows)], config).segments
    assert seg.time_s[0] == pytest.approx(2.0) and seg.time_s[-1] == pytest.approx(11.9)
    assert seg.vbat[0] == pytest.approx(3.9) and seg.columns["z"] == pytest.approx(np.full(len(seg), 0.5))
    assert column_name("battery_voltage (V)") == ("vbat", 1.0)
    assert column_name("stateEstimate.z (mm)") == ("z", 1e-3)
    with pytest.raises(ConfigError, match=r"column 'z \(ft\)' is in 'ft', not one of m, cm, mm; convert it to m"):
        column_name("z (ft)", "log.csv")


def test_simulator_telemetry_keeps_its_phases(tmp_path, config):
    """With a phase column the phases decide, even where z would call the rows ground."""
    phases = ["landed"] * 10 + ["hover"] * 60 + ["landed"] * 10
    rows = [[round(0.1 * i, 1), 0, 0, p, 0.0, 0.0, 0.0, 4.0 - 0.001 * i] for i, p in enumerate(phases)]
    path = _write(tmp_path / "telemetry.csv", ["time_s", "flight_id", "segment", "phase", "x", "y", "z", "vbat"], rows)
    seg, = load_dataset(path, config).segments
    assert seg.time_s[0] == pytest.approx(1.0) and seg.time_s[-1] == pytest.approx(6.9)


# -- the errors --------------------------------------------------------------------------------

def test_a_log_without_vbat_is_refused(tmp_path, config):
    rows = [[0.1 * i, 0, 0, 0, 20] for i in range(50)]
    path = _write(tmp_path / "novbat.csv", ["t", "x", "y", "z", "temperature"], rows)
    with pytest.raises(ConfigError, match=r"novbat.csv has no vbat column \(recognised: the schema's names and "
                                          r"battery_voltage, pm.vbat"):
        load_logs([path], config)


def test_a_log_without_time_needs_dt(tmp_path, config):
    with pytest.raises(ConfigError, match=r"has no time column .*give its sampling interval with --dt"):
        load_logs([_cf20_log(tmp_path / "Real_path_2.csv")], config)


def test_a_log_that_never_leaves_the_ground_says_so(tmp_path, config):
    rows = [[0.1, 1.1, -0.22 + 0.001 * (i % 3), REST_V] for i in range(500)]
    path = _write(tmp_path / "floor.csv", ["x_estimate", "y_estimate", "z_estimate", "battery_voltage"], rows)
    with pytest.raises(ConfigError, match=r"floor.csv never rises more than 0.1 m above its first height "
                                          r"\(-0.22 m\); is it a flight log\?"):
        load_logs([path], config, dt=0.01)
    motors_off = [[round(0.1 * i, 1), 3.99, 0, name] for name in (TEST_A, TEST_B) for i in range(100)]
    path = _write(tmp_path / "off.csv", HOVER_HEADER, motors_off)
    with pytest.raises(ConfigError, match=rf"none of its 2 tests \(source_file\) leaves the ground; the first, "
                                          rf"{re.escape(TEST_A)}, never runs its motors .*is it a flight log\?"):
        load_logs([path], config)


def test_text_in_a_numeric_column_is_refused_with_its_row(tmp_path, config):
    rows = [[0.1 * i, 0.0, 0.0, 0.5, 3.9] for i in range(50)]
    rows[4][4] = "3.9V"
    with pytest.raises(ConfigError, match=r"column 'vbat' holds a non-numeric value '3.9V' \(row 5\); fix or drop"):
        load_logs([_write(tmp_path / "text.csv", ["t", "x", "y", "z", "vbat"], rows)], config)
    hover = _hover_test(TEST_A, 0.0, 10, 105, 20)
    hover[30][2] = "full"
    with pytest.raises(ConfigError, match=r"column 'thrust' holds a non-numeric value 'full' \(row 31\)"):
        load_logs([_write(tmp_path / "thrust.csv", HOVER_HEADER, hover)], config)
    hover[30][2] = 70000
    with pytest.raises(ConfigError, match=r"thrust 70000 \(row 31, one of 1\) is not a Crazyflie thrust command"):
        load_logs([_write(tmp_path / "thrust.csv", HOVER_HEADER, hover)], config)
    hover[30][2] = 40000
    hover[40][3] = ""
    with pytest.raises(ConfigError, match=r"row 41 \(one of 1\) names no source_file"):
        load_logs([_write(tmp_path / "thrust.csv", HOVER_HEADER, hover)], config)


def test_standardise_keeps_the_hover_columns_for_the_battery_fit(tmp_path):
    """skysim's cell fit reads the same file through the same reader: its columns stay there."""
    path = _write(tmp_path / "c.csv", HOVER_HEADER, _hover_test(TEST_A, 0.0, 10, 105, 20))
    table = standardise_columns(read_columns(path), str(path))
    assert {"time_s", "vbat", "thrust", "source_file"} <= set(table)
    assert table["time_s"][1] == pytest.approx(0.1)


# -- the command line --------------------------------------------------------------------------

MODEL = shipped("data", "models", "default")


def test_evaluate_reads_a_crazyflie_2_0_log(tmp_path, capsys):
    path = _cf20_log(tmp_path / "Real_path_1.csv")
    assert main(["evaluate", "--model", str(MODEL), "--csv", str(path), "--dt", "0.01", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["segments"] == 1 and out["flights"] == 1 and "1 file(s)" in out["evaluated_on"]


def test_predict_reads_a_hover_test_csv(tmp_path, capsys):
    path = _hover_file(tmp_path / "combined_data.csv")
    assert main(["predict", "--model", str(MODEL), "--telemetry", str(path), "--flight", "0",
                 "--segment-s", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["flight_id"] == 0 and out["observed_samples"] == 105 and out["predicted_samples"] == 95


def test_the_command_line_refuses_a_ground_log_in_one_line(tmp_path, capsys):
    rows = [[0.1, 1.1, -0.22, REST_V] for _ in range(300)]
    path = _write(tmp_path / "floor.csv", ["x_estimate", "y_estimate", "z_estimate", "battery_voltage"], rows)
    assert main(["evaluate", "--model", str(MODEL), "--csv", str(path), "--dt", "0.01"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "never rises more than 0.1 m above its first height" in err

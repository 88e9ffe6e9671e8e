"""The skysim command line: summaries, outputs read back, and one-line errors for bad input."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from epds.core.layout import DEFAULT_LAYOUT
from epds.core.paths import shipped
from epds.core.telemetry import read_table
from skysim.output.recording import read_recording_summary

SKYSIM = [sys.executable, "-m", "skysim.cli"]


def run_cli(*args, cwd=None):
    return subprocess.run([*SKYSIM, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_fly_writes_telemetry_and_a_recording_that_reads_back(tmp_path):
    telemetry = tmp_path / "fly.parquet"
    record = tmp_path / "fly.rrd"
    proc = run_cli("fly", "--route", "N4,N5,N6", "--telemetry", str(telemetry),
                   "--record", str(record), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["outcome"] == "delivered"
    assert [(s["src"], s["dst"]) for s in summary["segments"]] == [("N4", "N5"), ("N5", "N6")]
    for seg in summary["segments"]:
        assert seg["outcome"] == "ok"
        assert seg["flight_s"] > 0 and seg["energy_mah"] > 0

    table = read_table(telemetry)
    assert len(table["time_ms"]) == summary["telemetry_rows"]
    assert set(table["loc_role"]) == {"start", "fly", "destination"}
    assert {"N4-N5", "N5-N6", "N5"} <= set(table["location"])

    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    verify = subprocess.run([rerun, "rrd", "verify", str(record)], capture_output=True,
                            text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    contents = read_recording_summary(record)
    entities = set(contents["entities"])
    assert {"world/city", "world/nodes", "world/skyways", "world/drones/drone_0"} <= entities
    assert contents["rows"]["world/drones/drone_0"] == len(table["time_ms"])
    assert "sim_time" in contents["timelines"]


@pytest.mark.parametrize("route, message", [
    ("N1,N99", "unknown node 'N99'"),
    ("N1,N6", "no skyway edge between N1 and N6"),
    ("N1", "at least two nodes"),
])
def test_bad_routes_fail_with_one_clear_line(route, message):
    proc = run_cli("fly", "--route", route)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
    assert "Traceback" not in proc.stderr


def test_malformed_layout_fails_with_one_clear_line(tmp_path):
    bad = tmp_path / "bad.toml"
    text = shipped(*DEFAULT_LAYOUT).read_text().replace('building = "B3"', 'building = "B99"', 1)
    bad.write_text(text)
    proc = run_cli("fly", "--route", "N1,N2", "--layout", str(bad))
    assert proc.returncode == 2
    assert "B99" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


def test_bad_output_suffix_leaves_nothing_behind(tmp_path):
    target = tmp_path / "out.txt"
    proc = run_cli("fly", "--route", "N1,N2", "--telemetry", str(target))
    assert proc.returncode == 2 and ".parquet or .csv" in proc.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("program, argv, flag", [
    ("epds", ["simulate", "--drones=--"], "--drones"),
    ("epds", ["bench-planning", "--seed=--"], "--seed"),
    ("epds", ["experiments", "--workers=--"], "--workers"),
    ("skysim", ["fly", "--speed=--"], "--speed"),
])
def test_an_option_given_the_end_of_options_marker_as_its_value_is_refused_by_name(program, argv, flag, capsys):
    """``--flag=--`` hands argparse's option an empty list past its type check unless the parser
    treats ``--`` as the value it is."""
    from epds.cli import main as epds_main
    from skysim.cli import main as skysim_main

    assert {"epds": epds_main, "skysim": skysim_main}[program](argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and flag in err[0] and "'--'" in err[0], err

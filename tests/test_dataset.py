"""Dataset campaigns in real physics: validation, outputs, determinism, resuming, refusals."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from epds.core.errors import ConfigError
from epds.core.paths import project_root
from epds.core.telemetry import read_table
from skysim.campaign.dataset import (
    FLIGHT_COLUMNS, campaign_recording, load_campaign, plan_sessions, read_flights,
    run_campaign,
)
from skysim.output.recording import read_recording_summary

SMALL = """
seed = 11
layout = "cbd7"
drones = 2
flights = 4
winds = ["none", "E7.6"]
intermediate_stops = [1]
speed_mps = 0.08
payload_g = 0.0
start_nodes = ["N1", "N3"]
initial_voltage_v = 4.15
"""


def write_config(tmp_path: Path, text: str = SMALL, name: str = "campaign.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    base = tmp_path_factory.mktemp("campaign")
    config = load_campaign(write_config(base))
    out = base / "out"
    manifest = run_campaign(config, out, csv=True, workers=1, show_progress=False)
    return config, out, manifest


def test_default_campaign_is_the_papers(tmp_path):
    config = load_campaign(project_root() / "configs" / "campaign.toml")
    assert (config.drones, config.flights) == (3, 70)
    assert set(config.intermediate_stops) == {1, 2}
    assert set(config.winds) == {"none", "N6.1", "S6.1", "E6.1", "N7.6", "S7.6", "E7.6"}
    sessions = plan_sessions(config, config.load_layout())
    orders = [o for s in sessions for o in s.orders]
    assert len(orders) == 70 and len({o.flight_id for o in orders}) == 70
    assert {len(o.route) - 2 for o in orders} == {1, 2}
    for s in sessions:
        by_drone = {}
        for o in s.orders:
            by_drone.setdefault(o.drone, []).append(o.route)
        for routes in by_drone.values():
            assert all(a[-1] == b[0] for a, b in zip(routes, routes[1:]))


@pytest.mark.parametrize("edit, field", [
    (("drones = 2", "drones = 0"), "drones"),
    (("speed_mps = 0.08", "speed_mps = 3.0"), "speed_mps"),
    (('winds = ["none", "E7.6"]', 'winds = ["none", "Q9"]'), "Q9"),
    (('start_nodes = ["N1", "N3"]', 'start_nodes = ["N1"]'), "start_nodes"),
    (("payload_g = 0.0", "payload_g = 40.0"), "payload_g"),
    (("seed = 11", "seed = 11\nfans = 2"), "fans"),
    (("flights = 4", 'flights = "four"'), "flights"),
])
def test_every_field_is_validated_with_a_message_naming_it(tmp_path, edit, field):
    path = write_config(tmp_path, SMALL.replace(*edit))
    with pytest.raises(ConfigError, match=field):
        load_campaign(path)


def test_outputs_hold_every_flight_with_consistent_tables(small):
    config, out, manifest = small
    flights = read_flights(out / "flights.parquet")
    telemetry = read_table(out / "telemetry.parquet")
    assert list(flights) == [name for name, _ in FLIGHT_COLUMNS]
    assert sorted(set(flights["flight_id"].tolist())) == list(range(config.flights))
    assert set(flights["outcome"]) == {"ok"}
    assert np.all(flights["energy_mah"] > 1.0)
    assert np.all(flights["end_s"] > flights["start_s"])
    assert np.all(flights["recharge_s"] > 0)
    for fid, seg in zip(flights["flight_id"], flights["segment"]):
        rows = (telemetry["flight_id"] == fid) & (telemetry["segment"] == seg)
        assert rows.sum() > 50
    assert manifest["rows"] == {"telemetry": len(telemetry["time_ms"]),
                                "flights": len(flights["flight_id"])}
    assert manifest["seed"] == config.seed and manifest["config"] == config.to_dict()
    assert set(manifest["energy_by_wind"]) == set(config.winds)
    csv_rows = (out / "flights.csv").read_text().strip().splitlines()
    assert len(csv_rows) == len(flights["flight_id"]) + 1
    assert not (out / ".campaign").exists()


def test_same_config_and_seed_give_identical_tables_in_parallel_too(small, tmp_path):
    config, out, _ = small
    again = tmp_path / "again"
    run_campaign(config, again, csv=False, workers=2, show_progress=False)
    for name in ("telemetry.parquet", "flights.parquet"):
        assert (again / name).read_bytes() == (out / name).read_bytes()


def test_interrupted_campaign_resumes_with_no_flight_lost_or_duplicated(small, tmp_path):
    config, out, _ = small
    resumed = tmp_path / "resumed"
    partial = run_campaign(config, resumed, workers=1, show_progress=False, stop_after=1)
    assert partial["complete"] is False
    assert not (resumed / "manifest.json").exists()
    run_campaign(config, resumed, workers=1, show_progress=False)
    for name in ("telemetry.parquet", "flights.parquet"):
        assert (resumed / name).read_bytes() == (out / name).read_bytes()
    again = run_campaign(config, resumed, workers=1, show_progress=False)
    assert again["checksums"] == json.loads((resumed / "manifest.json").read_text())["checksums"]


def test_sessions_flown_as_ray_tasks_give_the_same_dataset_byte_for_byte(small, tmp_path):
    """A local Ray instance flies the sessions; the tables are the one-process run's, byte for byte,
    and an interruption under Ray is finished by the process pool with nothing lost."""
    pytest.importorskip("ray")
    config, out, manifest = small
    ray_out = tmp_path / "ray"
    ray_manifest = run_campaign(config, ray_out, csv=True, workers=2, show_progress=False, engine="ray")
    for name in ("telemetry.parquet", "flights.parquet", "telemetry.csv", "flights.csv"):
        assert (ray_out / name).read_bytes() == (out / name).read_bytes(), name
    assert ray_manifest["checksums"] == manifest["checksums"]
    resumed = tmp_path / "resumed"
    partial = run_campaign(config, resumed, workers=1, show_progress=False, stop_after=1, engine="ray")
    assert partial == {"complete": False, "sessions_saved": 1}
    assert not (resumed / "manifest.json").exists()
    run_campaign(config, resumed, workers=2, show_progress=False)
    for name in ("telemetry.parquet", "flights.parquet"):
        assert (resumed / name).read_bytes() == (out / name).read_bytes(), name


def test_a_campaign_backend_is_checked_before_the_folder_is_touched(small, tmp_path):
    config, _, _ = small
    with pytest.raises(ConfigError, match="unknown"):
        run_campaign(config, tmp_path / "never", workers=1, show_progress=False, engine="dask")
    with pytest.raises(ConfigError, match="add --backend ray"):
        run_campaign(config, tmp_path / "never", workers=1, show_progress=False, address="127.0.0.1:6379")
    assert not (tmp_path / "never").exists()


def test_foreign_damaged_or_other_config_folders_are_refused(small, tmp_path):
    config, out, _ = small
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="notes.txt, which this project did not write there"):
        run_campaign(config, foreign, workers=1, show_progress=False)
    assert (foreign / "notes.txt").read_text() == "mine"

    damaged = tmp_path / "damaged"
    shutil.copytree(out, damaged)
    (damaged / "flights.parquet").write_bytes(b"garbage")
    with pytest.raises(ConfigError, match="damaged"):
        run_campaign(config, damaged, workers=1, show_progress=False)
    assert (damaged / "flights.parquet").read_bytes() == b"garbage"

    other = load_campaign(write_config(tmp_path, SMALL.replace("seed = 11", "seed = 12")))
    with pytest.raises(ConfigError, match="another configuration"):
        run_campaign(other, out, workers=1, show_progress=False)


def test_campaign_recording_reads_back_with_every_drone_and_row(small, tmp_path):
    config, out, _ = small
    record = campaign_recording(out, tmp_path / "campaign.rrd", config)
    rerun = shutil.which("rerun") or str(Path(sys.executable).with_name("rerun"))
    verify = subprocess.run([rerun, "rrd", "verify", str(record)], capture_output=True,
                            text=True, timeout=120)
    assert verify.returncode == 0, verify.stderr
    summary = read_recording_summary(record)
    telemetry = read_table(out / "telemetry.parquet")
    assert "sim_time" in summary["timelines"]
    for drone in range(config.drones):
        rows = int((telemetry["drone_id"] == drone).sum())
        assert summary["rows"][f"world/drones/drone_{drone}"] == rows
        assert summary["rows"][f"plots/vbat/drone_{drone}"] == rows
    assert {"world/city", "world/pads", "world/skyways"} <= set(summary["entities"])


def test_a_campaign_records_failed_landings_as_failures_never_as_training_data(tmp_path):
    from epds.ecp.data import load_dataset
    from epds.network import load_measurements
    from epds.simulation import load_settings

    text = SMALL.replace('winds = ["none", "E7.6"]', 'winds = ["none", "N20"]').replace(
        'start_nodes = ["N1", "N3"]', 'start_nodes = ["N4", "N3"]')
    out = tmp_path / "out"
    run_campaign(load_campaign(write_config(tmp_path, text)), out, workers=1, show_progress=False)
    flights = read_flights(out / "flights.parquet")
    rows = list(zip(flights["flight_id"].tolist(), flights["wind"].tolist(), flights["outcome"].tolist()))
    failed = {fid for fid, _, outcome in rows if outcome != "ok"}
    assert {outcome for _, wind, outcome in rows if wind == "none"} == {"ok"}
    assert failed and {outcome for _, wind, outcome in rows if outcome != "ok"} <= {"off_pad", "blown_away"}
    assert all(wind == "N20" for fid, wind, _ in rows if fid in failed)
    measured = load_measurements(out, load_settings().drone)
    kept = {r.flight_id for rs in measured.by_segment.values() for r in rs}
    assert kept.isdisjoint(failed) and kept
    assert {r.outcome for rs in measured.crashes.values() for r in rs} <= {"off_pad", "blown_away"}
    dataset = load_dataset(out, min_samples=10)
    assert set(dataset.flight_ids()).isdisjoint(failed) and dataset.report["skipped_outcome"] >= len(failed)

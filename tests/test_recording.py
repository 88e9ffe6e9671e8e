"""Rerun recordings: a real file, checked by Rerun's own CLI and reader."""

from __future__ import annotations

import argparse
import math
import shutil
import socket
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from epds.core.errors import ConfigError
from epds.core.events import EventKind
from epds.core.layout import load_layout
from epds.core.telemetry import concat_tables, validate_table
from epds.simulation import ScheduleEvent
from skysim.operation.run import ApproachRun, record_approach, recording_path, run_application_id
from skysim.output import viewer
from skysim.output.recording import (
    PAD_LABELS,
    PAD_STATUSES,
    STYLE,
    Event,
    PadStatusChange,
    _quaternions,
    read_recording_summary,
    write_recording,
)
from skysim.output.viewer import RecordingTarget, add_recording_options, recording_target, viewer_url

CRUISE_ROWS = {0: 40, 1: 55}
"""Different cruise lengths so each drone has its own row count."""


def _flight(layout, drone_id: int, flight_id: int, a: str, b: str, start_ms: int) -> dict:
    """A schema-valid flight a -> b: parked, climb, cruise, descent, landed, then charging."""
    edge = layout.edge(a, b)
    start = np.array(layout.nodes[a].position)
    end = np.array(layout.nodes[b].position)
    cruise_z = edge.cruise_altitude
    parked, climb, cruise, descent, landed, charging = 5, 20, CRUISE_ROWS[drone_id], 20, 10, 15
    phases = (
        ["landed"] * parked + ["takeoff"] * climb + ["cruise"] * cruise
        + ["descend"] * descent + ["landed"] * landed + ["charging"] * charging
    )
    rows = len(phases)
    along = np.concatenate((
        np.zeros(parked + climb),
        np.linspace(0.0, 1.0, cruise),
        np.ones(descent + landed + charging),
    ))
    height = np.concatenate((
        np.full(parked, start[2]),
        np.linspace(start[2], cruise_z, climb),
        np.full(cruise, cruise_z),
        np.linspace(cruise_z, end[2], descent), np.full(landed + charging, end[2]),
    ))
    xy = start[:2] + along[:, None] * (end[:2] - start[:2])
    time_ms = start_ms + 100 * np.arange(rows, dtype=np.int64)
    velocity = np.gradient(np.column_stack((xy, height)), 0.1, axis=0)
    flying = np.isin(phases, ["takeoff", "cruise", "descend"])
    on_charger = np.array(phases) == "charging"
    current = np.where(flying, 1.1, np.where(on_charger, -0.5, 0.05))
    soc = np.clip(0.9 - np.cumsum(current) * 0.001, 0.0, 1.0)
    course = math.atan2(end[1] - start[1], end[0] - start[0])
    location = np.array(
        [a] * (parked + climb) + [f"{a}-{b}"] * cruise + [b] * (descent + landed + charging),
        dtype=object,
    )
    role = np.where(location == a, "start", np.where(location == b, "destination", "fly"))
    step = np.linalg.norm(np.diff(np.column_stack((xy, height)), axis=0), axis=1)
    table = {
        "time_ms": time_ms,
        "drone_id": np.full(rows, drone_id, dtype=np.int32),
        "flight_id": np.full(rows, flight_id, dtype=np.int32),
        "segment": np.zeros(rows, dtype=np.int32),
        "x": xy[:, 0], "y": xy[:, 1], "z": height,
        "vx": velocity[:, 0], "vy": velocity[:, 1], "vz": velocity[:, 2],
        "roll": np.zeros(rows),
        "pitch": np.where(np.array(phases) == "cruise", 0.08, 0.0),
        "yaw": np.full(rows, course),
        "vbat": 3.7 + 0.5 * soc,
        "v_terminal": 3.72 + 0.5 * soc,
        "current_a": current,
        "soc": soc,
        "charging": on_charger,
        "payload_g": np.full(rows, 5.0),
        "wind_speed_kmh": np.full(rows, 3.0 + drone_id),
        "wind_dir_deg": np.full(rows, 90.0),
        "wind_rel_deg": np.full(rows, 45.0),
        "distance_m": np.concatenate(([0.0], np.cumsum(step))),
        "loc_role": role.astype(object),
        "location": location,
        "phase": np.array(phases, dtype=object),
    }
    validate_table(table)
    return table


@pytest.fixture(scope="module")
def layout():
    return load_layout()


@pytest.fixture(scope="module")
def telemetry(layout):
    return concat_tables([
        _flight(layout, 0, 0, "N1", "N2", start_ms=0),
        _flight(layout, 1, 1, "N4", "N5", start_ms=1500),
    ])


@pytest.fixture(scope="module")
def events():
    return [
        Event(500, 0, EventKind.TAKEOFF, "N1 -> N2"),
        Event(9000, 0, EventKind.LANDED, "at N2"),
        Event(1500, 1, EventKind.RESERVATION, "pad N5/0 held"),
        Event(2000, 1, EventKind.HOVER_EARLY, "waits 0.4 s over N5"),
        Event(11000, 1, EventKind.CRASHED, "lost thrust over N5"),
    ]


@pytest.fixture(scope="module")
def predictions(telemetry):
    times = telemetry["time_ms"][telemetry["drone_id"] == 0][::5]
    return {0: (times, np.full(times.size, 4.0))}


@pytest.fixture(scope="module")
def recording(tmp_path_factory, layout, telemetry, events, predictions):
    path = tmp_path_factory.mktemp("rec") / "flights.rrd"
    return write_recording(path, layout, telemetry, events=events, predictions=predictions)


def _rows_per_drone(telemetry) -> dict[int, int]:
    ids, counts = np.unique(telemetry["drone_id"], return_counts=True)
    return dict(zip(ids.tolist(), counts.tolist()))


def _rerun_cli() -> str | None:
    beside_python = Path(sys.executable).parent / "rerun"
    return str(beside_python) if beside_python.exists() else shutil.which("rerun")


def _final_pad_colors(path: Path) -> dict[str, tuple[int, int, int]]:
    """Pad label -> RGB at the last status row: each pad's class id coloured by the file's
    annotation context, as the viewer shows it, decoded with Rerun's reader."""
    from rerun.chunk import RrdReader

    classes = read_recording_summary(path)["annotations"]["world/pads"]
    labels, last_time, last_ids = None, None, None
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path != "/world/pads":
            continue
        batch = chunk.to_record_batch().to_pydict()
        if chunk.is_static:
            labels = batch.get("Points3D:labels", [labels])[0]
            continue
        for time, ids in zip(batch["sim_time"], batch["Points3D:class_ids"]):
            if last_time is None or time >= last_time:
                last_time, last_ids = time, ids
    return {label: classes[class_id][1] for label, class_id in zip(labels, last_ids)}


def _event_levels(path: Path, entity: str) -> list[str]:
    from rerun.chunk import RrdReader

    levels = []
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path == f"/{entity}":
            levels += [row[0] for row in chunk.to_record_batch().to_pydict()["TextLog:level"]]
    return levels


def test_rerun_cli_verifies_the_file(recording):
    cli = _rerun_cli()
    if cli is None:
        pytest.skip("the rerun CLI is not installed")
    result = subprocess.run(
        [cli, "rrd", "verify", str(recording)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0, result.stdout + result.stderr


def test_summary_holds_scene_drones_plots_and_events(recording):
    summary = read_recording_summary(recording)
    expected = {"world/city", "world/nodes", "world/pads", "world/skyways"}
    for drone in ("drone_0", "drone_1"):
        expected |= {
            f"world/drones/{drone}",
            f"world/drones/{drone}/body",
            f"world/drones/{drone}/heading",
            f"world/trails/{drone}",
            f"plots/vbat/{drone}",
            f"plots/current_a/{drone}",
            f"plots/wind_speed_kmh/{drone}",
            f"events/{drone}",
        }
    expected.add("plots/vbat/drone_0_predicted")
    assert expected <= set(summary["entities"])
    assert "plots/vbat/drone_1_predicted" not in summary["entities"]
    assert summary["timelines"] == ["sim_time"]
    assert summary["application_id"] == "skysim"
    assert summary["has_blueprint"]
    assert {"world/city", "world/nodes", "world/skyways"} <= set(summary["static_entities"])


def test_row_counts_match_telemetry_per_drone(recording, telemetry, events, predictions):
    rows = read_recording_summary(recording)["rows"]
    for drone_id, count in _rows_per_drone(telemetry).items():
        drone = f"drone_{drone_id}"
        for entity in (
            f"world/drones/{drone}", f"world/trails/{drone}", f"plots/vbat/{drone}",
            f"plots/current_a/{drone}", f"plots/wind_speed_kmh/{drone}",
        ):
            assert rows[entity] == count, entity
        assert rows[f"events/{drone}"] == sum(e.drone_id == drone_id for e in events)
    assert rows["plots/vbat/drone_0_predicted"] == predictions[0][0].size
    assert rows["world/city"] == 0


def test_crash_events_are_errors(recording):
    assert _event_levels(recording, "events/drone_1") == ["INFO", "WARN", "ERROR"]
    assert _event_levels(recording, "events/drone_0") == ["INFO", "INFO"]


def test_pads_follow_landed_and_charging_drones(recording):
    final = _final_pad_colors(recording)
    charging, free = STYLE.pad_charging_color, STYLE.pad_free_color
    assert final["N1/0"] == free
    assert final["N4/0"] == free and final["N4/1"] == free
    assert [final["N2/0"], final["N2/1"]].count(charging) == 1
    assert [final["N5/0"], final["N5/1"]].count(charging) == 1
    assert sum(color == charging for color in final.values()) == 2


def test_explicit_pad_status_is_recorded_as_given(tmp_path, layout, telemetry):
    changes = [
        PadStatusChange(0, "N5", 0, "reserved"),
        PadStatusChange(4000, "N5", 0, "charging"),
        PadStatusChange(4000, "N2", 1, "reserved"),
        PadStatusChange(9000, "N2", 1, "free"),
    ]
    path = write_recording(tmp_path / "pads.rrd", layout, telemetry, pad_status=changes)
    assert read_recording_summary(path)["rows"]["world/pads"] == 3
    final = _final_pad_colors(path)
    assert final["N5/0"] == STYLE.pad_charging_color
    assert final["N2/1"] == STYLE.pad_free_color


def test_recordings_in_one_process_do_not_mix(tmp_path, layout, telemetry):
    only_drone_1 = {name: values[telemetry["drone_id"] == 1] for name, values in telemetry.items()}
    first = write_recording(tmp_path / "both.rrd", layout, telemetry)
    second = write_recording(tmp_path / "one.rrd", layout, only_drone_1)
    assert "world/drones/drone_0" in read_recording_summary(first)["entities"]
    second_summary = read_recording_summary(second)
    assert "world/drones/drone_0" not in second_summary["entities"]
    assert second_summary["rows"]["world/drones/drone_1"] == _rows_per_drone(telemetry)[1]


def _missing_column(table):
    return {name: values for name, values in table.items() if name != "vbat"}


def _nan_position(table):
    broken = dict(table)
    broken["z"] = table["z"].copy()
    broken["z"][7] = np.nan
    return broken


def _short_column(table):
    broken = dict(table)
    broken["yaw"] = table["yaw"][:-1]
    return broken


@pytest.mark.parametrize("break_table", [_missing_column, _nan_position, _short_column])
def test_malformed_telemetry_leaves_existing_file_untouched(
    tmp_path, layout, telemetry, break_table
):
    path = write_recording(tmp_path / "keep.rrd", layout, telemetry)
    before = path.read_bytes()
    with pytest.raises(ConfigError):
        write_recording(path, layout, break_table(telemetry))
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.rrd"]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"pad_status": [PadStatusChange(0, "N9", 0, "free")]},
        {"pad_status": [PadStatusChange(0, "N1", 0, "broken")]},
        {"predictions": {0: (np.arange(3), np.ones(4))}},
    ],
)
def test_bad_pads_or_predictions_raise_before_writing(tmp_path, layout, telemetry, kwargs):
    path = tmp_path / "never.rrd"
    with pytest.raises(ConfigError):
        write_recording(path, layout, telemetry, **kwargs)
    assert list(tmp_path.iterdir()) == []


def test_summary_of_missing_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError):
        read_recording_summary(tmp_path / "absent.rrd")


def test_attitude_quaternions_rotate_body_axes():
    quarter = math.pi / 2
    yawed = _quaternions(np.array([0.0]), np.array([0.0]), np.array([quarter]))[0]
    assert np.allclose(yawed, [0.0, 0.0, math.sin(quarter / 2), math.cos(quarter / 2)])
    rolled = _quaternions(np.array([quarter]), np.array([0.0]), np.array([0.0]))[0]
    assert np.allclose(rolled, [math.sin(quarter / 2), 0.0, 0.0, math.cos(quarter / 2)])


def _texts(path: Path, entity: str) -> list[str]:
    from rerun.chunk import RrdReader

    texts = []
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path == f"/{entity}":
            texts += [row[0] for row in chunk.to_record_batch().to_pydict()["TextLog:text"]]
    return texts


def test_a_compare_run_is_one_z_up_app_with_labelled_pad_states(tmp_path, layout, telemetry):
    """The files `skysim run --compare --save run.rrd` writes, each approach through the run's
    own recording code, read back from disk."""
    log = [
        ScheduleEvent(0.1, 0, EventKind.RESERVATION, "pad N2/0 reserved, take-off at 0.5 s", "N2", 0),
        ScheduleEvent(0.5, 0, EventKind.TAKEOFF, "take-off N1 -> N2", "N1"),
        ScheduleEvent(3.0, 0, EventKind.PREDICTION, "predicted 1.20 mAh on arrival at N2", "N2", 0),
        ScheduleEvent(8.0, 0, EventKind.LANDED, "landed on N2/0", "N2", 0),
    ]
    summaries, paths = {}, {}
    for name in ("epds", "astar/pad-free"):
        flown = ApproachRun(name, SimpleNamespace(log=log, forecasts=[]), telemetry, 10.0, 1.0, ())
        target = RecordingTarget(save=recording_path(tmp_path / "run.rrd", name, 2))
        paths[name] = record_approach(target, layout, flown, "tiny city")
        summaries[name] = read_recording_summary(paths[name])
    epds, astar = summaries["epds"], summaries["astar/pad-free"]
    assert paths["astar/pad-free"].name == "run_astar_pad-free.rrd"

    assert epds["application_id"] == astar["application_id"] == run_application_id("tiny city")
    assert epds["application_id"] == "skysim-run-tiny_city"
    assert epds["recording_id"] != astar["recording_id"]
    assert (epds["recording_name"], astar["recording_name"]) == ("tiny city: epds", "tiny city: astar/pad-free")
    for summary in (epds, astar):
        assert summary["view_coordinates"] == {"/": "RFU"}
        assert summary["up_axis"] == "+Z"
        assert summary["annotations"]["world/pads"] == {
            0: (PAD_LABELS["free"], STYLE.pad_free_color),
            1: (PAD_LABELS["charging"], STYLE.pad_charging_color),
            2: (PAD_LABELS["reserved"], STYLE.pad_reserved_color),
        }
    assert [PAD_LABELS[status] for status in PAD_STATUSES] == [
        "free", "recharging (drone on the pad)", "reserved (pad granted, drone not landed yet)"]
    assert _final_pad_colors(paths["epds"])["N2/0"] == STYLE.pad_charging_color

    texts = _texts(paths["epds"], "events/drone_0")
    assert texts[0] == "recharging pad reserved: pad N2/0 reserved, take-off at 0.5 s"
    assert texts[2].startswith("energy consumption prediction (ECP): ")
    assert [text.split(":")[0] for text in texts] == [
        "recharging pad reserved", "takeoff", "energy consumption prediction (ECP)", "landing"]


def test_the_scene_opens_on_the_city_and_plots_hold_five_drones_each(tmp_path, layout, telemetry):
    fleet = concat_tables([
        {**telemetry, "drone_id": telemetry["drone_id"] + 2 * copy} for copy in range(6)
    ])
    summary = read_recording_summary(write_recording(tmp_path / "fleet.rrd", layout, fleet))
    plots = [name for kind, name, origin in summary["views"] if origin == "plots/vbat"]
    assert plots == ["battery voltage (V), drones 0-4", "battery voltage (V), drones 10-11",
                     "battery voltage (V), drones 5-9"]
    assert sum(kind == "TimeSeries" for kind, _, _ in summary["views"]) == 9

    xmin, xmax, ymin, ymax = layout.bounds()
    roofs = max(b.height for b in layout.buildings.values())
    eye = summary["eye"]
    assert eye["eye_up"] == [0.0, 0.0, 1.0]
    assert xmin <= eye["look_target"][0] <= xmax and ymin <= eye["look_target"][1] <= ymax
    assert eye["position"][2] > roofs


def _options(*argv: str):
    parser = argparse.ArgumentParser()
    add_recording_options(parser, "the flight")
    return parser, parser.parse_args(list(argv))


def test_recording_options_state_defaults_and_record_is_save(tmp_path):
    parser, args = _options("--record", str(tmp_path / "a.rrd"))
    assert args.save == tmp_path / "a.rrd" and not args.spawn and args.connect is None
    for action in parser._actions:
        if action.dest in ("save", "spawn", "connect"):
            assert "default" in action.help, action.dest
    with pytest.raises(SystemExit):
        _options("--spawn", "--connect", "127.0.0.1:9876")
    assert recording_target(_options()[1]) == RecordingTarget()
    with pytest.raises(ConfigError, match="must end in .rrd"):
        recording_target(_options("--save", str(tmp_path / "a.mp4"))[1])


def test_viewer_addresses_are_grpc_urls():
    assert viewer_url("127.0.0.1:9876") == "rerun+http://127.0.0.1:9876/proxy"
    assert viewer_url("rerun+https://viewer.example:443/proxy") == "rerun+https://viewer.example:443/proxy"
    for bad in ("127.0.0.1", "http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1:9876/", "host:port"):
        with pytest.raises(ConfigError, match="not a viewer address"):
            viewer_url(bad)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_connect_streams_to_a_listening_viewer_and_refuses_a_silent_one(tmp_path, layout, telemetry):
    import rerun as rr

    port = _free_port()
    listener = rr.RecordingStream("viewer-stand-in")
    listener.serve_grpc(grpc_port=port)
    try:
        target = recording_target(_options("--connect", f"127.0.0.1:{port}", "--save", str(tmp_path / "b.rrd"))[1])
        assert target == RecordingTarget(save=tmp_path / "b.rrd", url=f"rerun+http://127.0.0.1:{port}/proxy")
        assert write_recording(target, layout, telemetry) == tmp_path / "b.rrd"
        assert write_recording(RecordingTarget(url=target.url), layout, telemetry) is None
    finally:
        listener.disconnect()
    assert read_recording_summary(tmp_path / "b.rrd")["up_axis"] == "+Z"
    with pytest.raises(ConfigError, match="no Rerun Viewer answers"):
        recording_target(_options("--connect", f"127.0.0.1:{_free_port()}")[1])


def test_spawn_starts_a_viewer_once_and_streams_to_it(monkeypatch):
    import rerun as rr

    calls = []
    monkeypatch.setattr(rr, "spawn", lambda **kwargs: calls.append(kwargs))
    target = recording_target(_options("--spawn")[1])
    assert target == RecordingTarget(url=f"rerun+http://127.0.0.1:{viewer.VIEWER_PORT}/proxy")
    assert len(calls) == 1 and calls[0]["connect"] is False and calls[0]["port"] == viewer.VIEWER_PORT

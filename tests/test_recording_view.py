"""A picture of a recording, drawn from what the recording holds."""

from __future__ import annotations

import struct

import numpy as np
import pytest
import rerun as rr

from epds.core.errors import ConfigError
from epds.core.figures import PNG_DPI, figure_path
from epds.core.layout import load_layout
from epds.core.telemetry import concat_tables
from skysim.cli import main as skysim_main
from skysim.output.recording import PAD_LABELS, STYLE, PadStatusChange, write_recording
from skysim.output.recording_view import FIGURE_SIZE_IN, draw_recording, read_recording_scene
from test_recording import _flight

CHANGES = [PadStatusChange(0, "N5", 0, "reserved"), PadStatusChange(4000, "N5", 0, "charging"),
           PadStatusChange(4000, "N2", 1, "reserved"), PadStatusChange(9000, "N2", 1, "free"),
           PadStatusChange(9500, "N1", 0, "reserved")]
"""Last statuses: N5/0 charging, N1/0 reserved, every other pad free."""


@pytest.fixture(scope="module")
def layout():
    return load_layout()


@pytest.fixture(scope="module")
def telemetry(layout):
    return concat_tables([_flight(layout, 0, 0, "N1", "N2", start_ms=0),
                          _flight(layout, 1, 1, "N4", "N5", start_ms=1500)])


@pytest.fixture(scope="module")
def recording(tmp_path_factory, layout, telemetry):
    path = tmp_path_factory.mktemp("view") / "flights.rrd"
    return write_recording(path, layout, telemetry, pad_status=CHANGES, name="demo: epds")


def _png_size(path) -> tuple[int, int]:
    header = path.read_bytes()[:24]
    assert header[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", header[16:24])


def test_the_scene_is_what_was_written(recording, layout, telemetry):
    scene = read_recording_scene(recording)
    assert scene.name == "demo: epds"
    assert sorted(scene.trails) == [0, 1]
    for drone_id, trail in scene.trails.items():
        mine = telemetry["drone_id"] == drone_id
        order = np.argsort(telemetry["time_ms"][mine], kind="stable")
        written = np.column_stack([telemetry[axis][mine][order] for axis in ("x", "y", "z")])
        assert len(trail.positions) == mine.sum()
        np.testing.assert_allclose(trail.positions, written, atol=1e-6)
        np.testing.assert_array_equal(trail.time_ms, telemetry["time_ms"][mine][order])
        assert trail.rgb == STYLE.drone_palette[drone_id]
    assert len(scene.buildings) == len(layout.buildings)
    assert scene.ground is not None and scene.ground.upper[2] == pytest.approx(0.0)
    heights = sorted(round(block.upper[2], 4) for block in scene.buildings)
    assert heights == sorted(round(b.height, 4) for b in layout.buildings.values())
    assert set(scene.nodes) == set(layout.nodes)
    assert len(scene.skyways) == len(layout.edges)


def test_pads_show_their_last_status(recording, layout):
    statuses = {pad.label: pad.status for pad in read_recording_scene(recording).pads}
    pads = {f"{node.id}/{pad.index}" for node in layout.nodes.values() for pad in node.pads}
    assert set(statuses) == pads
    assert statuses.pop("N5/0") == PAD_LABELS["charging"]
    assert statuses.pop("N1/0") == PAD_LABELS["reserved"]
    assert set(statuses.values()) == {PAD_LABELS["free"]}


def test_the_picture_is_a_png_of_the_figure_size(recording, tmp_path):
    path = draw_recording(read_recording_scene(recording), tmp_path / "view.png")
    assert _png_size(path) == tuple(round(inches * PNG_DPI) for inches in FIGURE_SIZE_IN)


def test_the_command_writes_the_format_asked_for(recording, tmp_path, capsys):
    assert skysim_main(["view-recording", str(recording), "--out", str(tmp_path / "view"), "--format", "svg"]) == 0
    assert (tmp_path / "view.svg").read_text().lstrip().startswith("<?xml")
    assert "recording picture:" in capsys.readouterr().out
    assert skysim_main(["view-recording", str(recording), "--out", str(tmp_path / "view.png"), "--format", "pdf"]) == 2
    assert "--format is pdf" in capsys.readouterr().err
    assert not (tmp_path / "view.png").exists()


def test_figure_path_adds_or_checks_the_format(tmp_path):
    assert figure_path(tmp_path / "a.pdf") == tmp_path / "a.pdf"
    assert figure_path(tmp_path / "a", "svg") == tmp_path / "a.svg"
    assert figure_path(tmp_path / "a.PNG", "png") == tmp_path / "a.PNG"
    with pytest.raises(ConfigError, match="leave --format out"):
        figure_path(tmp_path / "a.svg", "png")


def test_missing_foreign_and_droneless_files_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(ConfigError, match="does not exist"):
        read_recording_scene(tmp_path / "none.rrd")
    (tmp_path / "text.rrd").write_text("not a recording\n")
    with pytest.raises(ConfigError, match="not a readable Rerun recording|no recording store"):
        read_recording_scene(tmp_path / "text.rrd")
    stream = rr.RecordingStream("other")
    stream.save(tmp_path / "points.rrd")
    stream.log("points", rr.Points3D([[0.0, 0.0, 0.0]]), static=True)
    stream.disconnect()
    with pytest.raises(ConfigError, match="holds no drone trails"):
        read_recording_scene(tmp_path / "points.rrd")
    assert skysim_main(["view-recording", str(tmp_path / "points.rrd"), "--out", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "no drone trails" in err
    assert not (tmp_path / "p.png").exists()

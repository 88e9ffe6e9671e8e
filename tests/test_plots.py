"""Current-profile plots drawn from a real simulated flight, and what every figure shares:
its file types, print resolution, cell text colours and intervals over folds."""

from __future__ import annotations

import re
import struct

import numpy as np
import pytest
from matplotlib.image import imread

from epds.core.errors import ConfigError
from epds.core.figures import FORMATS, PNG_DPI, figure_suffix, text_colour_on
from epds.core.telemetry import PHASES, TELEMETRY_PERIOD_S, empty_table, read_table
from skysim.output.plots import (
    PHASE_STYLE,
    _draw,
    flight_route,
    phase_spans,
    plot_current_profile,
    select_flight,
)
from skysim.campaign.studies import fly_route
from skysim.cli import main as skysim_main

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def flight_path(tmp_path_factory):
    """Telemetry file of one real N4 -> N5 delivery, which ends charging on the destination pad."""
    path = tmp_path_factory.mktemp("flight") / "n4_n5.parquet"
    summary = fly_route(["N4", "N5"], telemetry_path=path)
    assert summary["outcome"] == "delivered"
    return path


@pytest.fixture(scope="module")
def flight_table(flight_path):
    return read_table(flight_path)


def png_dpi(path) -> tuple[float, float]:
    """The resolution a PNG records in its pHYs chunk, in dots per inch."""
    data = path.read_bytes()
    at = data.index(b"pHYs") + 4
    x, y, unit = struct.unpack(">IIB", data[at:at + 9])
    assert unit == 1, "pHYs is not in pixels per metre"
    return x * 0.0254, y * 0.0254


def test_every_phase_has_a_style():
    assert set(PHASE_STYLE) == set(PHASES)


def test_plot_is_a_readable_png_of_sensible_size(flight_table, tmp_path):
    out = plot_current_profile(flight_table, tmp_path / "plots" / "profile.png")
    assert out == tmp_path / "plots" / "profile.png"
    assert out.read_bytes()[:8] == PNG_MAGIC
    pixels = imread(out)
    height, width = pixels.shape[:2]
    assert 1000 <= height <= 2500 and 2400 <= width <= 4500
    assert pixels.std() > 0.05, "the image is nearly blank"
    assert [p.name for p in out.parent.iterdir()] == ["profile.png"], "a temp file was left"


def test_plot_replaces_an_existing_file(flight_table, tmp_path):
    out = tmp_path / "profile.png"
    out.write_bytes(b"old")
    plot_current_profile(flight_table, out, title="custom title")
    assert out.read_bytes()[:8] == PNG_MAGIC


def test_phase_spans_are_ordered_and_tile_the_flight(flight_table):
    flight = select_flight(flight_table)
    spans = phase_spans(flight)
    times_s = flight["time_ms"] / 1000.0
    assert spans[0][1] == pytest.approx(times_s[0])
    assert spans[-1][2] == pytest.approx(times_s[-1] + TELEMETRY_PERIOD_S)
    assert all(t0 < t1 for _, t0, t1 in spans)
    for (_, _, end), (_, next_start, _) in zip(spans, spans[1:]):
        assert end == pytest.approx(next_start)
    assert all(a[0] != b[0] for a, b in zip(spans, spans[1:])), "adjacent spans must differ"
    names = [phase for phase, _, _ in spans]
    assert {"takeoff", "cruise", "descend", "charging"} <= set(names)
    assert names.index("takeoff") < names.index("cruise") < names.index("descend")


def test_phase_spans_agree_with_the_rows(flight_table):
    flight = select_flight(flight_table)
    times_s = flight["time_ms"] / 1000.0
    for phase, t0, t1 in phase_spans(flight):
        inside = (times_s >= t0) & (times_s < t1)
        assert set(flight["phase"][inside]) == {phase}


def test_route_comes_from_the_location_column(flight_table):
    assert flight_route(select_flight(flight_table)) == ["N4", "N5"]


def test_charging_current_is_drawn_below_zero(flight_table):
    flight = select_flight(flight_table)
    charging_current = flight["current_a"][flight["phase"] == "charging"]
    assert charging_current.size and (charging_current < 0).all()
    current_axis = _draw(flight, phase_spans(flight), "t").axes[0]
    assert current_axis.get_ylim()[0] < charging_current.min()


def test_select_flight_defaults_to_the_first_flight_of_the_first_drone(flight_table):
    flight = select_flight(flight_table)
    assert set(flight["drone_id"]) == {0} and set(flight["flight_id"]) == {0}
    assert (np.diff(flight["time_ms"]) > 0).all()


def test_empty_table_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="empty"):
        plot_current_profile(empty_table(), tmp_path / "p.png")


def test_unknown_drone_and_flight_are_refused(flight_table, tmp_path):
    with pytest.raises(ConfigError, match="no telemetry for drone 7"):
        plot_current_profile(flight_table, tmp_path / "p.png", drone_id=7)
    with pytest.raises(ConfigError, match="has no flight 9"):
        plot_current_profile(flight_table, tmp_path / "p.png", drone_id=0, flight_id=9)
    assert not list(tmp_path.iterdir())


def test_missing_columns_are_named(flight_table, tmp_path):
    partial = {k: v for k, v in flight_table.items() if k not in ("current_a", "vbat")}
    with pytest.raises(ConfigError, match="current_a, vbat"):
        plot_current_profile(partial, tmp_path / "p.png")


def test_phase_spans_refuse_a_mixed_table(flight_table):
    mixed = {k: np.concatenate([v, v]) for k, v in flight_table.items()}
    mixed["drone_id"][len(flight_table["drone_id"]):] = 1
    with pytest.raises(ConfigError, match="one flight"):
        phase_spans(mixed)


def test_non_png_path_is_refused(flight_table, tmp_path):
    with pytest.raises(ConfigError, match=r"\.png"):
        plot_current_profile(flight_table, tmp_path / "p.jpg")


def test_png_is_written_at_print_resolution(flight_table, tmp_path):
    out = plot_current_profile(flight_table, tmp_path / "p.png")
    assert png_dpi(out) == pytest.approx((PNG_DPI, PNG_DPI), abs=0.5)


@pytest.mark.parametrize(("suffix", "magic"), [(".pdf", (b"%PDF",)), (".svg", (b"<?xml", b"<svg "))])
def test_the_suffix_picks_a_vector_file_type(flight_table, tmp_path, suffix, magic):
    out = plot_current_profile(flight_table, tmp_path / f"profile{suffix.upper()}")
    head = out.read_bytes().lstrip()[:len(magic[0])]
    assert head in magic, head
    assert [p.name for p in tmp_path.iterdir()] == [out.name], "a temp file was left"


def test_an_unknown_suffix_is_refused_naming_the_file_types(flight_table, tmp_path):
    with pytest.raises(ConfigError, match=r"plot file .*p\.eps must end in \.png or \.pdf or \.svg"):
        plot_current_profile(flight_table, tmp_path / "p.eps")
    assert not list(tmp_path.iterdir())


def test_plot_current_command_writes_pdf_svg_and_png_and_refuses_others(flight_path, tmp_path, capsys):
    for suffix, magic in ((".pdf", b"%PDF"), (".svg", b"<?xml"), (".png", PNG_MAGIC)):
        out = tmp_path / f"c{suffix}"
        assert skysim_main(["plot-current", "--telemetry", str(flight_path), "--out", str(out)]) == 0
        assert out.read_bytes().startswith(magic)
    assert skysim_main(["plot-current", "--telemetry", str(flight_path), "--out", str(tmp_path / "c.gif")]) == 2
    assert ".png or .pdf or .svg" in capsys.readouterr().err


def test_figure_formats_are_named_in_one_place():
    assert FORMATS == (".png", ".pdf", ".svg")
    assert [figure_suffix(name) for name in (None, "png", "PDF", ".svg")] == [".png", ".png", ".pdf", ".svg"]
    with pytest.raises(ConfigError, match="not one of png, pdf, svg"):
        figure_suffix("jpeg")


def test_cell_text_is_white_on_dark_cells_and_black_on_light_ones():
    from matplotlib import colormaps

    assert text_colour_on((0.55, 0.0, 0.0, 1.0)) == "white"
    assert text_colour_on(colormaps["RdBu_r"](1.0)) == "white"
    assert text_colour_on(colormaps["viridis"](0.0)) == "white"
    assert text_colour_on(colormaps["viridis"](1.0)) == "black"
    assert text_colour_on((1.0, 1.0, 1.0, 1.0)) == "black"


@pytest.mark.parametrize("folds", [[0.0009, 0.0197], [0.001, 0.002, 0.03], [0.004, 0.0041]])
def test_a_fold_interval_never_prints_a_negative_bound(folds):
    from epds.ecp.energy_report import confidence_interval, interval_text

    ci = confidence_interval(folds)
    assert ci["low"] >= 0.0 and ci["high"] >= ci["mean"] >= ci["low"]
    text = interval_text(ci, 1000, 2, "mV")
    assert not re.search(r"-\d", text), text
    if len(folds) == 2:
        assert "2 folds:" in text and "95 % CI" not in text
    else:
        assert f"{len(folds)} folds" in text


def test_a_share_over_folds_stays_within_zero_and_one():
    from epds.ecp.energy_report import confidence_interval

    ci = confidence_interval([0.99, 1.0, 0.9], highest=1.0)
    assert 0.0 <= ci["low"] <= ci["high"] <= 1.0

"""Current-draw profile of one flight, after the paper's "Typical Current Draw Profiles" figure.

The plot shows the current drawn from the cell against time with each flight phase shaded, so
the energy cost of take-off, hover, cruise, landing and recharging can be told apart at a
glance, and the reported battery voltage on a second axis to show how the cell responds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from epds.core.errors import ConfigError
from epds.core.figures import check_figure_path, save_figure
from epds.core.telemetry import PHASES, TELEMETRY_PERIOD_S

PHASE_STYLE: dict[str, tuple[str, str]] = {
    "takeoff": ("take-off", "#f4a259"),
    "hover": ("hover", "#b39ddb"),
    "cruise": ("cruise", "#8ecae6"),
    "descend": ("descent / landing", "#a5d6a7"),
    "landed": ("landed", "#cfcfcf"),
    "charging": ("recharging", "#fff59d"),
    "crashed": ("crashed", "#ef9a9a"),
}
"""Legend label and band colour of each telemetry phase."""

CURRENT_COLOUR = "#1d3557"
VBAT_COLOUR = "#c1121f"
ZERO_LINE_COLOUR = "#555555"
BAND_ALPHA = 0.55

REQUIRED_COLUMNS = ("time_ms", "drone_id", "flight_id", "current_a", "vbat", "phase", "location")
"""Columns the plot reads; any telemetry table of the shared schema has them."""

PhaseSpan = tuple[str, float, float]


def _check_columns(table, needed: tuple[str, ...]) -> None:
    if not hasattr(table, "keys"):
        raise ConfigError(f"expected a telemetry table (dict of columns), got {type(table).__name__}")
    missing = [name for name in needed if name not in table]
    if missing:
        raise ConfigError(
            f"telemetry table lacks the column(s) {', '.join(missing)}; "
            "read it with epds.core.telemetry.read_table or build it from the telemetry schema"
        )
    if len(np.asarray(table[needed[0]])) == 0:
        raise ConfigError("telemetry table is empty: there is no flight to plot")


def select_flight(table: dict[str, np.ndarray], *, drone_id: int | None = None,
                  flight_id: int | None = None) -> dict[str, np.ndarray]:
    """The rows of one flight, in time order, so a mixed multi-drone table can be plotted.

    Without ``drone_id`` the lowest drone id is used; without ``flight_id`` that drone's first
    flight (by time) is used.
    """
    _check_columns(table, REQUIRED_COLUMNS)
    drones = np.asarray(table["drone_id"])
    flights = np.asarray(table["flight_id"])
    times = np.asarray(table["time_ms"])
    if drone_id is None:
        drone_id = int(drones.min())
    of_drone = drones == drone_id
    if not of_drone.any():
        known = ", ".join(str(d) for d in np.unique(drones))
        raise ConfigError(f"no telemetry for drone {drone_id}; drones in the table: {known}")
    if flight_id is None:
        first_row = np.flatnonzero(of_drone)[np.argmin(times[of_drone])]
        flight_id = int(flights[first_row])
    chosen = of_drone & (flights == flight_id)
    if not chosen.any():
        known = ", ".join(str(f) for f in np.unique(flights[of_drone]))
        raise ConfigError(
            f"drone {drone_id} has no flight {flight_id}; its flights in the table: {known}"
        )
    order = np.flatnonzero(chosen)[np.argsort(times[chosen], kind="stable")]
    return {name: np.asarray(column)[order] for name, column in table.items()}


def phase_spans(flight: dict[str, np.ndarray]) -> list[PhaseSpan]:
    """Consecutive runs of one phase as ``(phase, t0_s, t1_s)``, in time order.

    Each sample stands for the interval until the next one (the last for one telemetry period),
    so a span ends where the next starts and the spans tile the flight without gaps.
    """
    _check_columns(flight, ("time_ms", "phase"))
    if {"drone_id", "flight_id"} <= set(flight.keys()):
        pairs = set(zip(np.asarray(flight["drone_id"]).tolist(),
                        np.asarray(flight["flight_id"]).tolist()))
        if len(pairs) > 1:
            raise ConfigError(
                f"phase_spans needs the rows of one flight, got {len(pairs)} drone/flight pairs; "
                "pick one with select_flight"
            )
    times_ms = np.asarray(flight["time_ms"])
    order = np.argsort(times_ms, kind="stable")
    times_s = times_ms[order] / 1000.0
    phases = np.asarray(flight["phase"]).astype(str)[order]
    unknown = sorted(set(phases) - set(PHASES))
    if unknown:
        raise ConfigError(f"unknown phase(s) {unknown}; expected one of {', '.join(PHASES)}")
    starts = np.flatnonzero(np.r_[True, phases[1:] != phases[:-1]])
    boundaries = np.r_[times_s[starts], times_s[-1] + TELEMETRY_PERIOD_S]
    return [(str(phases[s]), float(t0), float(t1))
            for s, t0, t1 in zip(starts, boundaries[:-1], boundaries[1:])]


def flight_route(flight: dict[str, np.ndarray]) -> list[str]:
    """The nodes the flight visited, in order, read from the ``location`` column.

    Locations are a node id while on a node and ``A-B`` while flying from A to B.
    """
    locations = np.asarray(flight["location"]).astype(str)
    changes = np.r_[True, locations[1:] != locations[:-1]] if len(locations) else []
    route: list[str] = []
    for location in locations[changes]:
        for node in location.split("-") if location else []:
            if not route or route[-1] != node:
                route.append(node)
    return route


def plot_current_profile(table: dict[str, np.ndarray], out_png: str | Path, *,
                         drone_id: int | None = None, flight_id: int | None = None,
                         title: str | None = None) -> Path:
    """Draw the current profile of one flight to ``out_png``; return its path.

    The suffix picks the file type (.png, .pdf or .svg); the file is written atomically, so a
    reader never sees a half-written image.
    """
    out_png = check_figure_path(out_png)
    flight = select_flight(table, drone_id=drone_id, flight_id=flight_id)
    spans = phase_spans(flight)
    drone = int(flight["drone_id"][0])
    flight_number = int(flight["flight_id"][0])
    if title is None:
        route = " \u2192 ".join(flight_route(flight)) or "unknown route"
        title = f"Current draw \u2014 drone {drone}, flight {flight_number}: {route}"
    figure = _draw(flight, spans, title)
    return save_figure(figure, out_png)


def _draw(flight: dict[str, np.ndarray], spans: list[PhaseSpan], title: str) -> Figure:
    times_s = np.asarray(flight["time_ms"]) / 1000.0
    current = np.asarray(flight["current_a"], dtype=float)
    vbat = np.asarray(flight["vbat"], dtype=float)

    figure = Figure(figsize=(11, 5.2), dpi=120, layout="constrained")
    FigureCanvasAgg(figure)
    current_axis = figure.add_subplot()
    for phase, t0, t1 in spans:
        current_axis.axvspan(t0, t1, color=PHASE_STYLE[phase][1], alpha=BAND_ALPHA,
                             linewidth=0, zorder=0)
    current_axis.axhline(0.0, color=ZERO_LINE_COLOUR, linewidth=0.8, linestyle="--", zorder=1)
    current_line, = current_axis.plot(times_s, current, color=CURRENT_COLOUR, linewidth=1.3,
                                      zorder=3, label="current (A)")
    current_axis.set_xlim(spans[0][1], spans[-1][2])
    low, high = min(current.min(), 0.0), max(current.max(), 0.0)
    margin = 0.08 * (high - low or 1.0)
    current_axis.set_ylim(low - margin, high + margin)
    current_axis.set_xlabel("time since start of run (s)")
    current_axis.set_ylabel("current drawn from battery (A)\nnegative = charging")
    current_axis.grid(True, axis="y", alpha=0.3, zorder=1)
    current_axis.set_title(title)

    vbat_axis = current_axis.twinx()
    vbat_line, = vbat_axis.plot(times_s, vbat, color=VBAT_COLOUR, linewidth=1.0, alpha=0.85,
                                label="vbat (V)")
    vbat_axis.set_ylabel("reported battery voltage vbat (V)", color=VBAT_COLOUR)
    vbat_axis.tick_params(axis="y", colors=VBAT_COLOUR)
    spread = float(vbat.max() - vbat.min()) or 0.1
    vbat_axis.set_ylim(vbat.min() - 0.1 * spread, vbat.max() + 0.1 * spread)

    present = {phase for phase, _, _ in spans}
    bands = [Patch(facecolor=PHASE_STYLE[p][1], alpha=BAND_ALPHA, label=PHASE_STYLE[p][0])
             for p in PHASE_STYLE if p in present]
    handles = [current_line, vbat_line, *bands]
    figure.legend(handles=handles, loc="outside lower center", ncols=len(handles),
                  frameon=False, handlelength=1.6, columnspacing=1.4)
    return figure



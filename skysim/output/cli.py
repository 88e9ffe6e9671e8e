"""The output wing's command: a flight's current draw drawn from its telemetry."""

from __future__ import annotations

from pathlib import Path

from epds.core.commands import add_force, add_out, whole


def register(subparsers) -> None:
    """Add ``plot-current``, with its handler, to ``subparsers``."""
    plot = subparsers.add_parser("plot-current", help="current draw profile of a flight as PNG, PDF or SVG")
    plot.add_argument("--telemetry", type=Path, required=True,
                      help="telemetry file, .parquet or .csv (skysim fly --telemetry, a dataset's telemetry.parquet)")
    add_out(plot, "figure to write; its suffix (.png, .pdf, .svg) picks the file type", required=True)
    plot.add_argument("--drone", type=whole(0), default=None,
                      help="drone id in the telemetry (default: the first drone in the file)")
    plot.add_argument("--flight", type=whole(0), default=None,
                      help="flight id of that drone (default: the drone's first flight)")
    add_force(plot)
    plot.set_defaults(handler=_plot_current)


def _plot_current(args) -> int:
    from epds.core.figures import check_figure_path
    from epds.core.telemetry import read_table
    from skysim.output.plots import plot_current_profile

    check_figure_path(args.out, inputs=[args.telemetry])
    path = plot_current_profile(read_table(args.telemetry), args.out, drone_id=args.drone,
                                flight_id=args.flight)
    print(f"current profile: {path}")
    return 0

"""The planners' command: ``epds bench-planning`` (:mod:`epds.planning.latency_bench`)."""

from __future__ import annotations

from epds.planning import latency_bench


def register(subparsers) -> None:
    """Add ``bench-planning`` to an ``argparse`` subparsers object."""
    p = subparsers.add_parser("bench-planning", help="time to plan one request on a network, median and 99th "
                                                     "percentile per planner",
                              description=latency_bench.__doc__.splitlines()[0])
    latency_bench.add_arguments(p)
    p.set_defaults(handler=latency_bench.run)

"""Planning latency: how long one planner takes to plan one request on a network.

``epds bench-planning [--network city:500] [--requests 1000] [--planners LIST] [--seed S]
[--day-drones 2000] [--day-requests 20000] [--dataset DIR] [--config FILE] [--json] [--quiet]``
(also ``python -m epds.planning.latency_bench``).

Requests are origin-destination pairs (and payloads from the configuration's range) drawn from
a seeded generator, each planned alone on an idle network, as the control center plans a new
request before any pad is reserved. Per planner: the median, 99th percentile and largest time of
one ``plan`` call, from its start to its result, over the requests; and how many of its paths
are Dijkstra's. The network's segment table at the run's speed is built once before timing, as
a simulation builds it once. Target on a 500-node city: median <= 5 ms, 99th percentile <= 20 ms.

The planners of the pads' timelines (``pad-aware``, ``pad-aware-promised``; named with
``--planners``, not run by default) are timed as the scheduler runs them, over the stations of
a day in progress as the control center expects them: ``--day-drones`` serving
``--day-requests`` released over the day of ``epds bench-day`` are flown with ``pad-aware`` and
the landing report up to half the day (:func:`epds.simulation.day_bench.day_in_progress`), and
every request is then planned leaving at that moment (the promising planner promises each
plan, as in a day). Their target is the issue's, median <= 5 ms
and 99th percentile <= 50 ms: a search in time over hours of queues settles more states.

Brute force enumerates simple paths, whose number grows exponentially with the network: above
its node limit (:data:`epds.planning.brute_force.PRUNED_MAX_NODES`) it is reported as not run.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from epds import planning
from epds.core.file_io import json_text
from epds.core.commands import add_json, add_network, add_quiet, add_seed, bench_main, whole
from epds.core.limits import MAX_BENCH_REQUESTS, MAX_DRONES, MAX_REQUESTS

PLANNERS = ("epds", "astar", "dijkstra", "bellman-ford", "brute-force")
TIMELINE_PLANNERS = tuple(sorted(planning.TIMELINE_PLANNERS))
"""Timed over a day in progress (module docstring), only when named."""
TARGET_MEDIAN_MS = 5.0
TARGET_P99_MS = 20.0
TIMELINE_TARGET_P99_MS = 50.0
DAY_DRONES, DAY_REQUESTS = 2000, 20000
"""The day of ``epds bench-day`` whose timelines the timeline planners are timed over."""


def draw_requests(nodes: Sequence[str], count: int, seed: int, payload_min_g: float,
                  payload_max_g: float) -> list[tuple[str, str, float]]:
    """``count`` (origin, destination, payload) triples, two different nodes each."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        a, b = rng.choice(len(nodes), size=2, replace=False)
        out.append((nodes[int(a)], nodes[int(b)], float(rng.uniform(payload_min_g, payload_max_g))))
    return out


def time_planner(network, name: str, requests: Sequence[tuple[str, str, float]], *, speed: float,
                 recharge_rate: float, tick: Callable[[int], None] | None = None,
                 timelines: tuple[float, dict] | None = None) -> tuple[list[float], list]:
    """Seconds of each ``plan`` call and its path (None where no feasible path exists);
    ``timelines``: (departure, the control center's stations) a timeline planner plans over."""
    from epds.planning import NoFeasiblePath, planner
    from epds.planning.pad_promised import promised_stays

    plan = planner(name)
    extra = {}
    if timelines is not None:
        extra = {"depart_s": timelines[0], "nodes": timelines[1]}
        promised = promised_stays(network, name)
        if promised is not None:
            extra["promised"] = promised
    seconds, paths = [], []
    for src, dst, payload in requests:
        started = time.perf_counter()
        try:
            path = plan(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload, **extra).path
        except NoFeasiblePath:
            path = None
        seconds.append(time.perf_counter() - started)
        paths.append(path)
        if tick is not None:
            tick(1)
    return seconds, paths


def latency_row(name: str, seconds: Sequence[float], paths: Sequence, reference: Sequence | None) -> dict:
    """One planner's figures, in milliseconds."""
    ms = np.array(seconds) * 1000.0
    median, p99 = float(np.median(ms)), float(np.percentile(ms, 99))
    p99_target = TIMELINE_TARGET_P99_MS if name in TIMELINE_PLANNERS else TARGET_P99_MS
    return {"planner": name, "run": True, "requests": len(ms), "median_ms": median, "p99_ms": p99,
            "max_ms": float(ms.max()), "mean_ms": float(ms.mean()),
            "feasible": sum(p is not None for p in paths),
            "same_path_as_dijkstra": None if reference is None else sum(a == b for a, b in zip(paths, reference)),
            "meets_target": median <= TARGET_MEDIAN_MS and p99 <= p99_target}


def run_planning_bench(network_name: str, requests: int, seed: int, planners: Sequence[str],
                       dataset: str | Path | None = None, config: str | Path | None = None,
                       tick: Callable[[int], None] | None = None, day_drones: int = DAY_DRONES,
                       day_requests: int = DAY_REQUESTS) -> dict:
    """Build the network, draw the requests, and time every planner on them (a timeline planner
    over a day in progress of ``day_requests`` served by ``day_drones``); ``tick(n)`` is told
    of every ``n`` plans done (or left out)."""
    from epds.planning.brute_force import PRUNED_MAX_NODES
    from epds.simulation import load_run, load_settings

    settings = load_settings(config)
    started = time.perf_counter()
    settings, network = load_run(network_name, settings, dataset)
    build_s = time.perf_counter() - started
    speed, rate = settings.speed_mps, settings.drone.recharge_rate_mah_per_s
    started = time.perf_counter()
    network.adjacency(speed)
    network.min_energy_per_m(speed)
    table_s = time.perf_counter() - started
    drawn = draw_requests(network.nodes, requests, seed, settings.payload_min_g, settings.payload_max_g)
    timed = {}
    skipped = {}
    timelines = None
    if any(name in TIMELINE_PLANNERS for name in planners):
        from epds.simulation.day_bench import day_in_progress

        timelines = day_in_progress(network, settings, day_drones, day_requests)
    for name in planners:
        if name == "brute-force" and len(network.nodes) > PRUNED_MAX_NODES:
            skipped[name] = (f"not run: it enumerates simple paths, exponentially many in the network's size; "
                             f"refused above {PRUNED_MAX_NODES} nodes")
            if tick is not None:
                tick(requests)
            continue
        timed[name] = time_planner(network, name, drawn, speed=speed, recharge_rate=rate, tick=tick,
                                   timelines=timelines if name in TIMELINE_PLANNERS else None)
    reference = timed["dijkstra"][1] if "dijkstra" in timed else None
    rows = []
    for name in planners:
        if name in skipped:
            rows.append({"planner": name, "run": False, "reason": skipped[name]})
        else:
            rows.append(latency_row(name, *timed[name], reference if name != "dijkstra" else None))
    return {"network": network.name, "nodes": len(network.nodes), "segments": network.graph.number_of_edges(),
            "build_s": build_s, "segment_table_s": table_s, "requests": requests, "seed": seed,
            "speed_mps": speed, "target_median_ms": TARGET_MEDIAN_MS, "target_p99_ms": TARGET_P99_MS,
            **({} if timelines is None else {"day_drones": day_drones, "day_requests": day_requests,
                                              "timelines_at_s": timelines[0],
                                              "timeline_target_p99_ms": TIMELINE_TARGET_P99_MS}),
            "planners": rows}


def report_lines(result: dict) -> list[str]:
    """The table of :func:`run_planning_bench`."""
    lines = [f"{result['network']}: {result['nodes']} nodes, {result['segments']} directed segments, built in "
             f"{result['build_s']:.2f} s; {result['requests']} requests (seed {result['seed']}) at "
             f"{result['speed_mps']:g} m/s; target median <= {result['target_median_ms']:g} ms, "
             f"99th percentile <= {result['target_p99_ms']:g} ms",
             f"{'planner':<20}{'median ms':>11}{'p99 ms':>10}{'max ms':>10}{'feasible':>10}{'as dijkstra':>13}"
             f"{'target':>8}"]
    if "timelines_at_s" in result:
        lines.insert(1, f"{', '.join(TIMELINE_PLANNERS)}: leaving at {result['timelines_at_s']:g} s of a day of "
                        f"{result['day_requests']} requests served by {result['day_drones']} drones (pad-aware, "
                        f"landing report), over its stations as expected then; their 99th percentile target <= "
                        f"{result['timeline_target_p99_ms']:g} ms")
    for row in result["planners"]:
        if not row["run"]:
            lines.append(f"{row['planner']:<20}{row['reason']}")
            continue
        same = "" if row["same_path_as_dijkstra"] is None else str(row["same_path_as_dijkstra"])
        lines.append(f"{row['planner']:<20}{row['median_ms']:>11.3f}{row['p99_ms']:>10.3f}{row['max_ms']:>10.3f}"
                     f"{row['feasible']:>10}{same:>13}{'met' if row['meets_target'] else 'missed':>8}")
    return lines


def planner_list(text: str) -> tuple[str, ...]:
    """``--planners``: comma-separated names, each known and given once."""
    names = tuple(n.strip() for n in text.split(","))
    known = PLANNERS + TIMELINE_PLANNERS
    unknown = [n for n in names if n not in known]
    if unknown or not names or len(set(names)) != len(names):
        raise argparse.ArgumentTypeError(f"{text!r} must name planners from {','.join(known)}, each once")
    return names


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``epds bench-planning`` and of ``python -m epds.planning.latency_bench``."""
    from epds.network import NETWORK_KINDS

    add_network(parser, NETWORK_KINDS, default="city:500")
    parser.add_argument("--requests", type=whole(1, MAX_BENCH_REQUESTS), default=1000,
                        help=f"requests to plan, each by every planner (at most {MAX_BENCH_REQUESTS})")
    parser.add_argument("--planners", type=planner_list, default=",".join(PLANNERS),
                        help="comma-separated planners to time (also: " + ",".join(TIMELINE_PLANNERS)
                             + ", timed over a day in progress)")
    parser.add_argument("--day-drones", type=whole(1, MAX_DRONES), default=DAY_DRONES,
                        help="drones of the day whose timelines the timeline planners plan over")
    parser.add_argument("--day-requests", type=whole(1, MAX_REQUESTS), default=DAY_REQUESTS,
                        help="requests of that day, released over epds bench-day's day")
    add_seed(parser, "seed of the requests")
    parser.add_argument("--dataset", type=Path, default=None,
                        help="dataset folder the energies come from (default: the config's, data/sample_dataset)")
    parser.add_argument("--config", type=Path, default=None,
                        help="simulation configuration (default: configs/simulation.toml)")
    add_json(parser, "print the numbers as one JSON object")
    add_quiet(parser)


def run(args: argparse.Namespace) -> int:
    from epds.core.progress import ProgressBar

    with ProgressBar(args.requests * len(args.planners), "plans", enabled=not args.quiet) as bar:
        result = run_planning_bench(args.network, args.requests, args.seed, args.planners, args.dataset,
                                    args.config, tick=bar.advance, day_drones=args.day_drones,
                                    day_requests=args.day_requests)
    if args.json:
        print(json_text(result, indent=1, sort_keys=False))
    else:
        for line in report_lines(result):
            print(line)
    return 0


def main(argv: list[str] | None = None) -> int:
    return bench_main("python -m epds.planning.latency_bench", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())

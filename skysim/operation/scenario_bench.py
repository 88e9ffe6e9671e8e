"""Scenario runs measured: physics against replay, EPDS against A*, and the real-time factor.

For each seed, the demo scenario's requests are flown in physics with EPDS and A*, and the
same requests are simulated on the replay backend (the paper's method). Printed: the average
delivery times, how far physics lies above the replay (the station's airspace rules and the
real flights the replay does not model), EPDS's reduction against A* on each backend, the
real-time factor of the physics runs and the prediction error of energy on arrival.

``skysim bench-operation [--scenario FILE] [--seeds N] [--json] [--quiet]`` (also
``python -m skysim.operation.scenario_bench``, the same options); about 21 s a seed on a laptop core.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from epds.core.file_io import json_text
from epds.core.commands import add_json, add_quiet, bench_main, whole
from epds.core.paths import resolve

DEFAULT_SCENARIO = Path("configs/scenarios/demo.toml")
APPROACHES = ("epds", "astar")
MAX_SEEDS = 1000


def measure(scenario_path: Path, seeds: int, progress: Callable[[int, str], None] | None = None) -> dict:
    """The report over seeds 0 to ``seeds - 1``; ``progress`` is told the physics runs flown and
    where the current one is."""
    from epds.composition import load_ecp_predictor
    from epds.simulation import load_network, simulate
    from skysim.operation.run import approach_entry, fly_approach, scenario_requests, scenario_settings
    from skysim.operation.scenario import load_scenario

    base = load_scenario(resolve(scenario_path))
    predictor = load_ecp_predictor(resolve(base.model)) if base.model else None
    rows = []
    flown_runs = 0
    for seed in range(seeds):
        scenario = dataclasses.replace(base, seed=seed)
        settings = scenario_settings(scenario)
        network = load_network(scenario.city, settings, scenario.dataset)
        requests = scenario_requests(scenario, network)
        row = {"seed": seed}
        for name in APPROACHES:
            def watch(done: int, now_s: float, where: str = f"seed {seed} {name}") -> None:
                progress(flown_runs, f"{where}: {done}/{len(requests)} requests done, {now_s:.0f} s simulated")

            flown = fly_approach(scenario, name, network=network, settings=settings,
                                 predictor=predictor if name == "epds" else None,
                                 watch=None if progress is None else watch)
            entry = approach_entry(flown, timings=True)["summary"]
            replay = simulate(network, requests, approach_name=name, settings=settings).summary
            flown_runs += 1
            if progress is not None:
                progress(flown_runs, f"seed {seed} {name} flown")
            row[name] = {"physics_s": entry["average_delivery_s"], "replay_s": replay["average_delivery_s"],
                         "delivered": entry["delivered"], "failed": entry["failed"],
                         "real_time_factor": entry["real_time_factor"],
                         "prediction_error_pct": entry["prediction_error"]["mean_abs_pct"]}
        rows.append(row)
    return {"scenario": str(scenario_path), "seeds": seeds, "rows": rows, "means": _means(rows)}


def _means(rows: list[dict]) -> dict:
    def mean(name: str, key: str) -> float | None:
        values = [r[name][key] for r in rows if r[name][key] is not None]
        return statistics.fmean(values) if values else None

    out = {name: {key: mean(name, key) for key in ("physics_s", "replay_s", "real_time_factor",
                                                 "prediction_error_pct")} for name in APPROACHES}
    for backend in ("physics_s", "replay_s"):
        out[f"epds_reduction_vs_astar_{backend[:-2]}_pct"] = 100.0 * (1 - out["epds"][backend] / out["astar"][backend])
    for name in APPROACHES:
        out[name]["physics_above_replay_pct"] = 100.0 * (out[name]["physics_s"] / out[name]["replay_s"] - 1)
    return out


def format_lines(report: dict) -> list[str]:
    lines = [f"{'seed':>4} {'epds phys s':>11} {'epds replay s':>13} {'A* phys s':>9} {'A* replay s':>11}"
             f" {'RTF epds':>8} {'pred err %':>10} {'failed':>6}"]
    for r in report["rows"]:
        e, a = r["epds"], r["astar"]
        err = "-" if e["prediction_error_pct"] is None else f"{e['prediction_error_pct']:.1f}"
        lines.append(f"{r['seed']:>4} {e['physics_s']:>11.1f} {e['replay_s']:>13.1f} {a['physics_s']:>9.1f}"
                     f" {a['replay_s']:>11.1f} {e['real_time_factor']:>8.1f} {err:>10} {e['failed'] + a['failed']:>6}")
    m = report["means"]
    lines.append(f"mean {m['epds']['physics_s']:>11.1f} {m['epds']['replay_s']:>13.1f} {m['astar']['physics_s']:>9.1f}"
                 f" {m['astar']['replay_s']:>11.1f} {m['epds']['real_time_factor']:>8.1f}"
                 f" {_one_decimal(m['epds']['prediction_error_pct']):>10}")
    lines.append(f"physics above replay: EPDS {m['epds']['physics_above_replay_pct']:+.1f} %, "
                 f"A* {m['astar']['physics_above_replay_pct']:+.1f} %")
    lines.append(f"EPDS reduction of average delivery time against A*: physics "
                 f"{m['epds_reduction_vs_astar_physics_pct']:.1f} %, replay {m['epds_reduction_vs_astar_replay_pct']:.1f} %")
    return lines


def _one_decimal(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``skysim bench-operation`` and of ``python -m skysim.operation.scenario_bench``."""
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                        help="scenario TOML whose requests are flown; its seed is replaced by each bench seed")
    parser.add_argument("--seeds", type=whole(1, MAX_SEEDS), default=8,
                        help=f"number of seeds (0 to N-1, each new requests, gusts and noise; at most {MAX_SEEDS})")
    add_json(parser, "print the numbers as one JSON object")
    add_quiet(parser)


def run(args: argparse.Namespace) -> int:
    """Measure and print; a progress bar counts the physics runs on stderr."""
    from epds.core.progress import ProgressBar

    start = time.perf_counter()
    with ProgressBar(args.seeds * len(APPROACHES), "physics runs", enabled=not args.quiet) as bar:
        report = measure(args.scenario, args.seeds, progress=lambda done, note: bar.update(done, note=note))
    if args.json:
        print(json_text(report, indent=1, sort_keys=False))
    else:
        for line in format_lines(report):
            print(line)
        print(f"wall time {time.perf_counter() - start:.1f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    return bench_main("python -m skysim.operation.scenario_bench", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())

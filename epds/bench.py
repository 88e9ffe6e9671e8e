"""Delivery-time and planning-time benchmarks of the composition approaches.

- *Average delivery time* of EPDS against A* and Dijkstra for 10, 30 and 50 drones on cbd7
  and cbd36, over seeds (each seed draws new requests and new replayed flights): mean, 95 %
  interval (Student t), and EPDS's reduction, paired by seed. EPDS runs with the dataset's
  per-segment means as predictions, with the recorded energies (a perfect predictor), and
  with a trained model when ``--model`` names one.
- *Planning time* (paths plus the initial FCFS time plan) of every planner for 50 drones on
  cbd36, and for 1,000 drones on a 200-node random network.

- With ``--model``: EPDS reserving each pad for the model's predicted energy or for the upper
  end of its calibrated interval, 30 drones on cbd7 (``--reservation-only`` runs just that).

``python -m epds.bench [--dataset DIR] [--seeds N] [--model MODEL] [--reservation-only] [--json]``;
:func:`run_bench` is what a ``make bench`` target calls.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from scipy import stats

from epds.replay import ReplayBackend
from epds.composition import (
    RecordedEnergyPredictor,
    SegmentPredictor,
    load_ecp_predictor,
)
from epds.core.errors import SkywayError
from epds.simulation import (
    SimulationSettings,
    dispatch_requests,
    load_run,
    load_settings,
    simulate,
)

BASELINES = ("astar", "dijkstra")
PLANNERS = ("epds", "astar", "dijkstra", "bellman-ford", "brute-force")
SCALE_PLANNERS = ("epds", "astar", "dijkstra", "bellman-ford")


def interval95(values: Sequence[float]) -> tuple[float, float]:
    """Mean and half-width of its 95 % confidence interval (Student t)."""
    mean = statistics.fmean(values)
    if len(values) < 2:
        return mean, math.nan
    half = stats.t.ppf(0.975, len(values) - 1) * statistics.stdev(values) / math.sqrt(len(values))
    return mean, float(half)


def _requests(network, settings: SimulationSettings, drones: int, seed: int):
    return dispatch_requests(network, drones, seed=seed, payload_min_g=settings.payload_min_g,
                             payload_max_g=settings.payload_max_g, release_interval_s=settings.release_interval_s)


def _run(network, settings: SimulationSettings, drones: int, seed: int, approach_name: str,
         predictor: str = "segment-mean", model: SegmentPredictor | None = None) -> dict:
    """One simulation; ``predictor`` is segment-mean, recorded (noise-free lookup) or model."""
    run_settings = settings.with_values(seed=seed)
    backend = ReplayBackend(network, speed_mps=run_settings.speed_mps, seed=seed)
    chosen = {"segment-mean": None, "recorded": RecordedEnergyPredictor(backend), "model": model}[predictor]
    return simulate(network, _requests(network, settings, drones, seed), approach_name=approach_name,
                    settings=run_settings, backend=backend, predictor=chosen).summary


def delivery_comparison(settings: SimulationSettings, dataset: str | Path | None, *, networks=("cbd7", "cbd36"),
                        drones=(10, 30, 50), seeds: int = 10, model: SegmentPredictor | None = None) -> list[dict]:
    """One row per (network, drones, variant): delivery time and its parts over the seeds.

    Variants: EPDS predicting from the dataset's per-segment means (``epds``), from the
    recorded energies themselves (``epds[recorded]``, the best any predictor could do), from a
    trained model when one is given (``epds[model]``), the no-prediction baselines (the
    landing report), and A* with the pad-free rule and with the oracle. Each EPDS variant's
    reduction against A* and Dijkstra is paired by seed. The pads run at the settings'
    recharge per stop on each network (:func:`epds.simulation.load_run`).
    """
    variants = [("epds", "epds", "segment-mean"), ("epds[recorded]", "epds", "recorded")]
    if model is not None:
        variants.append(("epds[model]", "epds", "model"))
    variants += [(name, name, "segment-mean") for name in (*BASELINES, "astar/pad-free", "astar/oracle")]
    rows = []
    for name in networks:
        net_settings, network = load_run(name, settings, dataset)
        for count in drones:
            runs = {label: [_run(network, net_settings, count, seed, approach_name, predictor, model)
                            for seed in range(seeds)]
                    for label, approach_name, predictor in variants}
            for label, summaries in runs.items():
                row = {"network": name, "drones": count, "variant": label, "seeds": seeds}
                for key in ("average_delivery_s", "average_ground_wait_s", "average_hover_s", "average_flight_s",
                            "average_charging_s", "makespan_s"):
                    row[key], row[key + "_ci95"] = interval95([s[key] for s in summaries])
                row["hovers"] = statistics.fmean(s["hovers"] for s in summaries)
                row["delivered"] = sum(s["delivered"] for s in summaries)
                row["requests"] = sum(s["requests"] for s in summaries)
                if label.startswith("epds"):
                    for baseline in BASELINES:
                        reductions = [100.0 * (1.0 - e["average_delivery_s"] / b["average_delivery_s"])
                                      for e, b in zip(summaries, runs[baseline], strict=True)]
                        row[f"reduction_vs_{baseline}_pct"], row[f"reduction_vs_{baseline}_pct_ci95"] = \
                            interval95(reductions)
                rows.append(row)
    return rows


def reservation_comparison(settings: SimulationSettings, dataset: str | Path | None, model: str | Path, *,
                           network_name: str = "cbd7", drones: int = 30, seeds: int = 10) -> list[dict]:
    """EPDS with a trained model reserving each pad for the predicted energy (``point``) or for
    the upper end of the model's calibrated interval (``upper``), paired by seed.

    Per variant: average delivery time, hovers (arrivals that found their pad still held), the
    legs that left later than first granted (late against the plan they were given: a stay that
    ran past its reservation pushed them), and the take-offs moved later and earlier.
    """
    from epds.core.events import EventKind

    net_settings, network = load_run(network_name, settings, dataset)
    predictors = {reserve: load_ecp_predictor(model, reserve=reserve) for reserve in ("point", "upper")}
    rows = []
    for reserve, predictor in predictors.items():
        summaries, later, earlier, late_legs = [], [], [], []
        for seed in range(seeds):
            run_settings = net_settings.with_values(seed=seed)
            backend = ReplayBackend(network, speed_mps=run_settings.speed_mps, seed=seed)
            result = simulate(network, _requests(network, net_settings, drones, seed), approach_name="epds",
                              settings=run_settings, backend=backend, predictor=predictor)
            summaries.append(result.summary)
            moves = [e for e in result.log if e.kind == EventKind.TAKEOFF_MOVED]
            later.append(sum(1 for e in moves if " later:" in e.text))
            earlier.append(sum(1 for e in moves if " earlier:" in e.text))
            late_legs.append(len({(e.drone, e.node) for e in moves if " later:" in e.text}))
        row = {"network": network_name, "drones": drones, "reserve": reserve, "seeds": seeds,
               "predictor": predictor.name}
        for key in ("average_delivery_s", "average_hover_s", "average_ground_wait_s", "hovers"):
            row[key], row[key + "_ci95"] = interval95([float(s[key]) for s in summaries])
        for key, values in (("takeoffs_moved_later", later), ("takeoffs_moved_earlier", earlier),
                            ("late_legs", late_legs)):
            row[key], row[key + "_ci95"] = interval95([float(v) for v in values])
        row["per_seed_delivery_s"] = [s["average_delivery_s"] for s in summaries]
        row["delivered"] = sum(s["delivered"] for s in summaries)
        row["predictions"] = sum(s["predictions"] for s in summaries)
        rows.append(row)
    point, upper = rows
    change = [100.0 * (u / p - 1.0) for u, p in zip(upper["per_seed_delivery_s"], point["per_seed_delivery_s"],
                                                     strict=True)]
    upper["delivery_change_vs_point_pct"], upper["delivery_change_vs_point_pct_ci95"] = interval95(change)
    return rows


def print_reservation(rows: list[dict], out: Callable[[str], None] = print) -> None:
    """The table of :func:`reservation_comparison`."""
    out("")
    out(f"EPDS with {rows[0]['predictor']}, {rows[0]['network']}, {rows[0]['drones']} drones, {rows[0]['seeds']} "
        "seeds: each pad reserved for the predicted energy or for the upper end of its interval "
        "(mean +- 95 % interval over seeds)")
    out(f"{'reserve':<9}{'delivery s':>18}{'hovers':>14}{'hover s':>15}{'legs late vs grant':>22}"
        f"{'moved later':>16}{'moved earlier':>16}")
    for row in rows:
        out(f"{row['reserve']:<9}{row['average_delivery_s']:>9.1f} +- {row['average_delivery_s_ci95']:5.1f}"
            f"{row['hovers']:>6.1f} +- {row['hovers_ci95']:4.1f}{row['average_hover_s']:>8.2f} +- "
            f"{row['average_hover_s_ci95']:4.2f}{row['late_legs']:>13.1f} +- {row['late_legs_ci95']:4.1f}"
            f"{row['takeoffs_moved_later']:>8.1f} +- {row['takeoffs_moved_later_ci95']:4.1f}"
            f"{row['takeoffs_moved_earlier']:>8.1f} +- {row['takeoffs_moved_earlier_ci95']:4.1f}")
    upper = rows[1]
    out(f"upper against point: delivery {upper['delivery_change_vs_point_pct']:+.2f} +- "
        f"{upper['delivery_change_vs_point_pct_ci95']:.2f} % (paired by seed)")


def planning_times(settings: SimulationSettings, dataset: str | Path | None, network_name: str, drones: int,
                   planners: Sequence[str], seeds: int) -> list[dict]:
    """Planning time (paths + initial time plan) of each planner, median and max over seeds."""
    settings, network = load_run(network_name, settings, dataset)
    rows = []
    for approach_name in planners:
        times, scheduling = [], []
        for seed in range(seeds):
            summary = _run(network, settings, drones, seed, approach_name)
            times.append(summary["planning_s"])
            scheduling.append(summary["scheduling_s"])
        rows.append({"network": network.name, "drones": drones, "approach": approach_name, "seeds": seeds,
                     "planning_ms_median": 1000 * statistics.median(times), "planning_ms_max": 1000 * max(times),
                     "scheduling_ms_median": 1000 * statistics.median(scheduling)})
    return rows


def run_bench(dataset: str | Path | None = None, seeds: int = 10, out: Callable[[str], None] = print,
              settings: SimulationSettings | None = None, model: str | Path | None = None) -> dict:
    """Run every benchmark, print a table of each, and return the numbers."""
    settings = settings or load_settings()
    source = dataset or settings.dataset
    pace = (f"a stop recharging {settings.stop_recharge_s:g} s on average over each network's segments"
            if settings.stop_recharge_s is not None else f"pads at {settings.charge_time_scale:g}x real time")
    out(f"dataset {source}; speed {settings.speed_mps} m/s, {pace}, "
        f"prediction after {100 * settings.prediction_share:g} % of a segment; {seeds} seeds")
    predictor = load_ecp_predictor(model) if model is not None else None
    delivery = delivery_comparison(settings, dataset, seeds=seeds, model=predictor)
    out("")
    out("average delivery time, s (mean +- 95 % interval over seeds); gain = EPDS's reduction against A*")
    out(f"{'network':<8}{'drones':>7}  {'variant':<15}{'delivery':>18}{'ground wait':>14}{'hover':>8}"
        f"{'flight':>9}{'charging':>10}{'makespan':>10}{'gain %':>16}")
    for row in delivery:
        gain = "" if "reduction_vs_astar_pct" not in row else \
            f"{row['reduction_vs_astar_pct']:6.1f} +- {row['reduction_vs_astar_pct_ci95']:4.1f}"
        out(f"{row['network']:<8}{row['drones']:>7}  {row['variant']:<15}"
            f"{row['average_delivery_s']:>9.1f} +- {row['average_delivery_s_ci95']:5.1f}"
            f"{row['average_ground_wait_s']:>14.1f}{row['average_hover_s']:>8.2f}{row['average_flight_s']:>9.1f}"
            f"{row['average_charging_s']:>10.1f}{row['makespan_s']:>10.1f}{gain:>16}")
    reservation = []
    if model is not None:
        reservation = reservation_comparison(settings, dataset, model, seeds=seeds)
        print_reservation(reservation, out)
    planning = planning_times(settings, dataset, "cbd36", 50, PLANNERS, seeds)
    scale = planning_times(settings, dataset, "random:200", 1000, SCALE_PLANNERS, max(1, min(seeds, 3)))
    for title, rows in (("planning time, 50 drones on cbd36", planning),
                        ("planning time, 1,000 drones on random:200", scale)):
        out("")
        out(f"{title} (paths + initial FCFS time plan), ms")
        out(f"{'approach':<14}{'median':>10}{'max':>10}{'execution scheduling':>22}")
        for row in rows:
            out(f"{row['approach']:<14}{row['planning_ms_median']:>10.2f}{row['planning_ms_max']:>10.2f}"
                f"{row['scheduling_ms_median']:>22.2f}")
    return {"dataset": str(source), "seeds": seeds, "delivery": delivery, "reservation": reservation,
            "planning_cbd36_50": planning,
            "planning_random200_1000": scale}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m epds.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", type=Path, default=None, help="dataset folder (default data/sample_dataset)")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--model", type=Path, default=None, help="trained energy model to add an EPDS variant with")
    parser.add_argument("--reservation-only", action="store_true",
                        help="only the comparison of reserving from the point or the interval's upper end "
                             "(needs --model)")
    parser.add_argument("--json", action="store_true", help="print the numbers as one JSON object at the end")
    args = parser.parse_args(argv)
    try:
        if args.seeds < 1:
            raise SkywayError(f"--seeds must be at least 1, got {args.seeds}")
        out = (lambda line: None) if args.json else print
        if args.reservation_only:
            if args.model is None:
                raise SkywayError("--reservation-only compares two uses of a trained model; give --model")
            rows = reservation_comparison(load_settings(), args.dataset, args.model, seeds=args.seeds)
            print_reservation(rows, out)
            result = {"reservation": rows}
        else:
            result = run_bench(args.dataset, args.seeds, out=out, model=args.model)
    except SkywayError as exc:
        print(f"epds bench: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

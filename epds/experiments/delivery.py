"""Experiments 3-7: the approaches flown on the same requests and the same replayed flights.

Every unit dispatches one seed's requests and flies them once per approach, each with a
fresh replay of the same seed, so the runs of a unit differ only in the approach: paths,
schedule and predictions. A variant is an approach's name (``epds``, ``astar``,
``astar/pad-free``, ...: :mod:`epds.composition.approaches`); those of the ``predicted``
regime predict with the run's trained Bi-LSTM. The drone-count experiments also fly EPDS
with the dataset's per-segment means (``epds[segment-mean]``) and with the recorded energies
themselves (``epds[recorded]``, the best any predictor could do). The regimes experiment flies
A* and the EPDS heuristic under every information regime. Reductions are paired by seed.
Every point's pads recharge a stop in the configured average time (the simulation's
``stop_recharge_s``, 150 s, unless the point sets its own).

The *no-congestion lower bound* of a request is its delivery time with no waiting at all:
the flight times of its fastest path plus the recharges at its intermediate stations
(Dijkstra's plan, from the network's mean flight times and energies). Replayed flights
scatter around those means, so a single run can dip slightly below it.
"""

from __future__ import annotations

import hashlib
import math
import statistics
from collections.abc import Sequence

from epds.experiments.cache import cached
from epds.experiments.stats import flatten, interval, reduction_pct

ALL_VARIANTS = ("epds", "epds[segment-mean]", "epds[recorded]", "astar", "dijkstra", "bellman-ford")
COMPARED = ("epds", "astar", "dijkstra")
REGIME_PLANNERS = ("astar", "epds")
REGIME_ORDER = ("pad-free", "landing-report", "predicted", "oracle")
"""Least to most information (:class:`epds.composition.Regime`)."""
REGIME_VARIANTS = tuple(f"{planner}/{regime}" for planner in REGIME_PLANNERS for regime in REGIME_ORDER)
PLANNERS = ("bellman-ford", "dijkstra", "astar", "epds")
BASELINES = ("astar", "dijkstra")
EXECUTION_REPEATS = 5
DELIVERY_PARTS = ("delivery_s", "ground_wait_s", "hover_s", "flight_s", "charging_s")


def settings():
    from epds.simulation import load_settings

    return cached(("settings",), load_settings)


def network(context: dict, spec: str, run_settings):
    from epds.simulation import load_network

    return cached(("network", context["dataset"], spec, run_settings.charge_time_scale),
                  lambda: load_network(spec, run_settings, context["dataset"]))


def scheduler_predictor(context: dict):
    from epds.composition import load_ecp_predictor

    return cached(("scheduler-model", context["model"]), lambda: load_ecp_predictor(context["model"], threads=1))


def point(context: dict, spec: str, drones: int, seed: int, *, speed_mps: float | None = None,
          stop_recharge_s: float | None = None):
    """The network, settings and requests of one seed at one point: what every approach flies."""
    from epds.simulation import run_requests, with_stop_recharge

    values = {"seed": seed}
    if speed_mps is not None:
        values["speed_mps"] = speed_mps
    run_settings = settings().with_values(**values)
    stop_recharge_s = stop_recharge_s if stop_recharge_s is not None else run_settings.stop_recharge_s
    net = network(context, spec, run_settings)
    if stop_recharge_s is not None:
        run_settings = with_stop_recharge(run_settings, net, stop_recharge_s)
        net = net.with_drone(run_settings.drone)
    return net, run_settings, run_requests(net, run_settings, drones)


def compare(context: dict, spec: str, drones: int, seed: int, variants: Sequence[str], *, predictor,
            speed_mps: float | None = None, stop_recharge_s: float | None = None,
            prepared: tuple | None = None) -> tuple[dict, dict]:
    """Fly one seed's requests once per variant; the summaries, the lower bound and the timings.
    ``prepared`` is the point's (network, settings, requests) when the caller has built it."""
    from epds.replay import ReplayBackend
    from epds.composition import RecordedEnergyPredictor, SegmentMeanPredictor
    from epds.composition import approach
    from epds.composition.approaches import RUNNERS
    from epds.simulation import simulate

    net, run_settings, requests = prepared or point(context, spec, drones, seed, speed_mps=speed_mps,
                                                    stop_recharge_s=stop_recharge_s)
    _warm_up(net, run_settings.speed_mps)
    runs, timing, bound = {}, {}, None
    for variant in variants:
        backend = ReplayBackend(net, speed_mps=run_settings.speed_mps, seed=seed)
        if variant == "epds[segment-mean]":
            approach_name, chosen = "epds", SegmentMeanPredictor()
        elif variant == "epds[recorded]":
            approach_name, chosen = "epds", RecordedEnergyPredictor(backend)
        else:
            approach_name, chosen = variant, predictor if approach(variant).regime.predictive else None
        result = simulate(net, requests, approach_name=approach_name, settings=run_settings, backend=backend,
                          predictor=chosen)
        runs[variant] = _summary(result, run_settings)
        s = result.summary
        execution = (s["planning_s"] + s["scheduling_s"] if approach(approach_name).planner in RUNNERS
                     else _execution_s(net, requests, approach_name, run_settings))
        timing[variant] = {"execution_s": execution,
                           "scheduling_s": s["scheduling_s"], "prediction_s": s["prediction_s"],
                           "wall_s": s["wall_s"]}
        if variant == "dijkstra":
            plans = result.initial.plans.values()
            bound = statistics.fmean(p.total_s for p in plans) if plans else None
    return {"network": net.name, "drones": drones, "lower_bound_s": bound, "runs": runs}, {"runs": timing}


def _execution_s(net, requests, approach_name: str, run_settings) -> float:
    """Median time of the composition (paths + initial FCFS plan) over ``EXECUTION_REPEATS`` runs
    (an approach with a runner of its own, ``online/...``, is timed by its run: its solves).

    A composition takes about a millisecond, as long as the operating system's time slice, so
    one measurement is at the mercy of a preemption; the median of a few is not.
    """
    from epds.composition import approach, initial_composition

    planner_name = approach(approach_name).planner
    times = []
    for _ in range(EXECUTION_REPEATS):
        plan = initial_composition(requests, net, planner_name, speed=run_settings.speed_mps, drone=run_settings.drone,
                                   recharge_at_destination=run_settings.recharge_at_destination)
        times.append(plan.planning_s + plan.scheduling_s)
    return statistics.median(times)


def _warm_up(net, speed_mps: float) -> None:
    """Fill the network's per-speed caches and import every planner before anything is timed.

    Otherwise the first approach flown on a network would be charged for them.
    """
    from epds.planning import PLANNER_MODULES, planner

    net.adjacency(speed_mps)
    net.min_energy_per_m(speed_mps)
    for name in PLANNER_MODULES:
        planner(name)


def _summary(result, run_settings) -> dict:
    """What a run's figures are made of (no timings: those go apart, as they are not repeatable)."""
    s = result.summary
    errors, recharge_errors = [], []
    for outcome in result.outcomes:
        for leg in outcome.legs:
            if leg.predicted_energy_mah is not None and leg.energy_mah > 0:
                errors.append(abs(leg.predicted_energy_mah - leg.energy_mah) / leg.energy_mah * 100.0)
                recharge_errors.append(run_settings.drone.recharge_s(abs(leg.predicted_energy_mah - leg.energy_mah)))
    paths = ";".join("-".join(o.path) for o in result.outcomes)
    return {
        "delivery_s": s["average_delivery_s"], "ground_wait_s": s["average_ground_wait_s"],
        "hover_s": s["average_hover_s"], "flight_s": s["average_flight_s"], "charging_s": s["average_charging_s"],
        "makespan_s": s["makespan_s"], "energy_mah": s["energy_mah"], "hovers": s["hovers"],
        "requests": s["requests"], "delivered": s["delivered"], "predictions": s["predictions"],
        "failed_predictions": s["failed_predictions"], "late_predictions": s["late_predictions"],
        "missed_predictions": s["missed_predictions"],
        "prediction_error_pct": statistics.fmean(errors) if errors else None,
        "recharge_error_s": statistics.fmean(recharge_errors) if recharge_errors else None,
        "paths_sha": hashlib.sha256(paths.encode()).hexdigest()[:16],
        "expanded": sum(plan.expanded for plan in result.initial.plans.values()),
    }


# -- units ---------------------------------------------------------------------------------

def drones_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    p = unit["params"]
    return compare(context, p["network"], p["drones"], unit["seed"], ALL_VARIANTS,
                   predictor=scheduler_predictor(context))


def speed_recharge_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    p, grid = unit["params"], context["config"]["speed_recharge"]
    return compare(context, grid["network"], grid["drones"], unit["seed"], COMPARED,
                   predictor=scheduler_predictor(context), speed_mps=p["speed_mps"],
                   stop_recharge_s=p["stop_recharge_s"])


def regimes_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    p = unit["params"]
    return compare(context, p["network"], p["drones"], unit["seed"], regime_variants(context["config"]["regimes"]),
                   predictor=scheduler_predictor(context), speed_mps=p["speed_mps"],
                   stop_recharge_s=p["stop_recharge_s"])


def network_size_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    size = context["config"]["network_size"]
    return compare(context, f"full:{unit['params']['nodes']}", size["drones"], unit["seed"], PLANNERS,
                   predictor=scheduler_predictor(context))


# -- tables --------------------------------------------------------------------------------

TIMINGS = ("execution_s", "scheduling_s", "prediction_s", "wall_s")
"""Times of computation: kept apart from the results, as no two runs repeat them exactly.

*Execution time* is the composition's: every request's path and the initial FCFS time plan
(what the paper's planners compute), the median of a few repetitions. The control center's rescheduling while the drones
fly (``scheduling_s``) and the Bi-LSTM's inference (``prediction_s``) are measured apart."""


def value(record: dict, variant: str, metric: str) -> float | None:
    """A run's figure: from its timings for times of computation, else from its result."""
    runs = record["timing" if metric in TIMINGS else "result"]["runs"]
    return runs.get(variant, {}).get(metric)


def group(records: list[dict], names: Sequence[str]) -> dict[tuple, list[dict]]:
    """Records by point (the values of ``names``), points in sorted order."""
    points: dict[tuple, list[dict]] = {}
    for r in records:
        if "runs" not in r["result"]:
            continue
        points.setdefault(tuple(r["params"][n] for n in names), []).append(r)
    return dict(sorted(points.items()))


def delivery_rows(records: list[dict], names: Sequence[str], variants: Sequence[str],
                  baselines: Sequence[str] = BASELINES) -> list[dict]:
    """Delivery time and its parts per point and variant, with reductions against each of
    ``baselines`` paired by seed."""
    rows = []
    for point, cell in group(records, names).items():
        bound = interval([r["result"]["lower_bound_s"] for r in cell])
        for variant in variants:
            if all(variant not in r["result"]["runs"] for r in cell):
                continue
            row = {**dict(zip(names, point)), "variant": variant, "seeds": len(cell)}
            for metric in DELIVERY_PARTS:
                stats = interval([value(r, variant, metric) for r in cell])
                row.update(flatten(metric, stats) if metric == "delivery_s" else {metric: stats["mean"]})
            for baseline in baselines:
                row.update(flatten(f"reduction_vs_{baseline}_pct", interval(
                    [reduction_pct(value(r, variant, "delivery_s"), value(r, baseline, "delivery_s"))
                     for r in cell])))
            predictions = sum(value(r, variant, "predictions") or 0 for r in cell)
            failed = sum(value(r, variant, "failed_predictions") or 0 for r in cell)
            row["predictions"] = predictions
            row["late_predictions"] = sum(value(r, variant, "late_predictions") or 0 for r in cell)
            row["missed_predictions"] = sum(value(r, variant, "missed_predictions") or 0 for r in cell)
            row["failed_predictions"] = failed
            row["failed_prediction_share"] = failed / predictions if predictions else math.nan
            row["prediction_error_pct"] = interval([value(r, variant, "prediction_error_pct") for r in cell])["mean"]
            row["recharge_error_s"] = interval([value(r, variant, "recharge_error_s") for r in cell])["mean"]
            row["delivered"] = sum(value(r, variant, "delivered") for r in cell)
            row["requests"] = sum(value(r, variant, "requests") for r in cell)
            row.update(flatten("lower_bound_s", bound))
            rows.append(row)
    return rows


def execution_rows(records: list[dict], names: Sequence[str], variants: Sequence[str]) -> list[dict]:
    """Execution time and, apart, rescheduling and inference time, and their total, per point."""
    rows = []
    for point, cell in group(records, names).items():
        for variant in variants:
            row = {**dict(zip(names, point)), "approach": variant, "seeds": len(cell)}
            for metric in ("execution", "scheduling", "prediction"):
                row.update(flatten(f"{metric}_ms", interval([1000 * value(r, variant, f"{metric}_s") for r in cell])))
            row.update(flatten("total_ms", interval([1000 * sum(value(r, variant, f"{m}_s") for m in
                                                                ("execution", "scheduling", "prediction"))
                                                     for r in cell])))
            rows.append(row)
    return rows


def same_paths(records: list[dict], a: str, b: str) -> tuple[int, int]:
    """In how many runs two approaches chose the same paths for every request."""
    pairs = [(r["result"]["runs"][a]["paths_sha"], r["result"]["runs"][b]["paths_sha"]) for r in records
             if "runs" in r["result"] and a in r["result"]["runs"] and b in r["result"]["runs"]]
    return sum(x == y for x, y in pairs), len(pairs)


def headline(records: list[dict], names: Sequence[str], metric: str = "delivery_s",
             select=lambda point: True) -> dict:
    """EPDS, A* and Dijkstra over the experiment's points: per seed, the mean over points.

    The reduction of a seed is the mean of its per-point reductions (each point weighs the
    same); the spread of the per-point mean reductions is given as their range.
    """
    points = {p: cell for p, cell in group(records, names).items() if select(p)}
    by_seed: dict[int, dict[tuple, dict]] = {}
    for point, cell in points.items():
        for r in cell:
            by_seed.setdefault(r["seed"], {})[point] = r
    out = {"points": len(points), "seeds": len(by_seed), "metric": metric}
    for variant in COMPARED:
        out[variant] = interval([_mean([value(r, variant, metric) for r in seed_points.values()])
                                 for seed_points in by_seed.values()])
    for baseline in BASELINES:
        per_seed = [_mean([reduction_pct(value(r, "epds", metric), value(r, baseline, metric))
                           for r in seed_points.values()]) for seed_points in by_seed.values()]
        per_point = [interval([reduction_pct(value(r, "epds", metric), value(r, baseline, metric))
                               for r in cell])["mean"] for cell in points.values()]
        finite = [v for v in per_point if math.isfinite(v)]
        out[f"reduction_vs_{baseline}_pct"] = interval(per_seed)
        out[f"reduction_vs_{baseline}_range"] = (min(finite), max(finite)) if finite else (math.nan, math.nan)
    return out


def _mean(values: list[float | None]) -> float | None:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.fmean(finite) if finite else None


# -- the information regimes ----------------------------------------------------------------

REGIME_NAMES = ("network", "drones", "speed_mps", "stop_recharge_s")
REGIME_BASELINES = ("astar/pad-free", "astar/landing-report")
BEYOND_BASELINES = ("astar/landing-report", "epds/predicted")
"""What each row beyond the paper is set against: A* with the landing report (the paper's A*) and EPDS."""
REGIME_HEADLINE_PAIRS = (("epds/predicted", "astar/pad-free"), ("epds/predicted", "astar/landing-report"),
                         ("astar/predicted", "astar/landing-report"), ("epds/landing-report", "astar/landing-report"),
                         ("astar/oracle", "astar/landing-report"), ("astar/landing-report", "astar/pad-free"))
"""The comparisons the headline gives: EPDS against each no-prediction regime, then apart the
effect of prediction (same planner), of the EPDS heuristic's paths (same regime), of perfect
information, and of the landing report over the pad-free rule."""
MORE_INFORMATION = (("pad-free", "landing-report"), ("landing-report", "oracle"), ("pad-free", "oracle"),
                    ("landing-report", "predicted"))
"""Pairs (less, more) of regimes, the second knowing each stay no later than the first
(``predicted`` only when its prediction is right)."""


def new_regime_variants(grid: dict) -> tuple[str, ...]:
    """The rows beyond the paper's in experiment 8 (``[regimes] disciplines`` and ``new_planners``).

    >>> new_regime_variants({"disciplines": ["shortest-stay"], "new_planners": ["pad-aware"]})[:2]
    ('astar/pad-free/shortest-stay', 'astar/landing-report/shortest-stay')
    """
    return (tuple(f"{planner}/{regime}/{discipline}" for discipline in grid["disciplines"]
                  for planner in REGIME_PLANNERS for regime in REGIME_ORDER)
            + tuple(f"{planner}/{regime}" for planner in grid["new_planners"] for regime in REGIME_ORDER))


def regime_variants(grid: dict) -> tuple[str, ...]:
    """Every row of experiment 8: the paper's planners under every regime, then those beyond it."""
    return REGIME_VARIANTS + new_regime_variants(grid)


def regime_families(grid: dict) -> tuple[tuple[str, str], ...]:
    """(planner, discipline) of every row family of experiment 8, the paper's first; a family's
    rows are its planner under each regime with its discipline (``fcfs``: no third part)."""
    return (tuple((planner, "fcfs") for planner in REGIME_PLANNERS)
            + tuple((planner, discipline) for discipline in grid["disciplines"] for planner in REGIME_PLANNERS)
            + tuple((planner, "fcfs") for planner in grid["new_planners"]))


def family_variant(planner: str, regime: str, discipline: str) -> str:
    """The approach name of a planner under a regime with a discipline (FCFS names no third part)."""
    return f"{planner}/{regime}" if discipline == "fcfs" else f"{planner}/{regime}/{discipline}"


NEVER_WORSE_TOLERANCE_S = 1e-6
"""A run counts as an exception only when the oracle is later by more than float noise."""


def never_worse(records: list[dict], families: Sequence[tuple[str, str]]) -> list[dict]:
    """"Never worse with more information": per (planner, discipline), over every paired run of the
    records (points x seeds), the oracle's average delivery time less the landing report's (s,
    mean and 95 % interval over the runs; negative where the oracle is sooner), and the
    exceptions, the runs where the oracle is later. Then one row per discipline over its planners
    (``planner`` ``all``). Runs where either is missing are not paired."""
    rows, by_discipline = [], {}
    for planner, discipline in families:
        oracle, report = (family_variant(planner, r, discipline) for r in ("oracle", "landing-report"))
        differences = [value(r, oracle, "delivery_s") - value(r, report, "delivery_s") for r in records
                       if "runs" in r["result"] and value(r, oracle, "delivery_s") is not None
                       and value(r, report, "delivery_s") is not None]
        by_discipline.setdefault(discipline, []).extend(differences)
        rows.append(_never_worse_row(planner, discipline, differences))
    return rows + [_never_worse_row("all", discipline, differences)
                   for discipline, differences in by_discipline.items()]


def _never_worse_row(planner: str, discipline: str, differences: list[float]) -> dict:
    return {"planner": planner, "discipline": discipline, "paired_runs": len(differences),
            **flatten("oracle_minus_landing_report_s", interval(differences)),
            "exceptions": sum(d > NEVER_WORSE_TOLERANCE_S for d in differences)}


def paired_reduction(cell: list[dict], ours: str, baseline: str) -> dict:
    """How much lower ``ours``'s average delivery time is than ``baseline``'s, % paired by seed."""
    return interval([reduction_pct(value(r, ours, "delivery_s"), value(r, baseline, "delivery_s")) for r in cell])


def oracle_share(cell: list[dict], planner: str, baseline: str) -> float:
    """Share of the oracle's gain over ``baseline`` (a regime) that prediction achieves with
    ``planner``: (baseline - predicted) / (baseline - oracle), on the means over seeds; NaN
    where the oracle gains under a tenth of a second."""
    base, predicted, oracle = (_mean([value(r, f"{planner}/{regime}", "delivery_s") for r in cell])
                               for regime in (baseline, "predicted", "oracle"))
    if base is None or predicted is None or oracle is None or base - oracle < 0.1:
        return math.nan
    return (base - predicted) / (base - oracle)


def regime_effects(records: list[dict]) -> list[dict]:
    """Per point: EPDS against each no-prediction regime, the effect of prediction with each
    planner, the effect of the EPDS heuristic's paths under each regime, the share of the
    oracle's gain prediction achieves, and how many seeds a regime with more information did
    worse than one with less."""
    rows = []
    for point, cell in group(records, REGIME_NAMES).items():
        row = {**dict(zip(REGIME_NAMES, point)), "seeds": len(cell)}
        for baseline in ("pad-free", "landing-report"):
            row.update(flatten(f"epds_vs_astar_{baseline}_pct", paired_reduction(cell, "epds/predicted",
                                                                                  f"astar/{baseline}")))
        for planner in REGIME_PLANNERS:
            for baseline in ("pad-free", "landing-report"):
                row.update(flatten(f"prediction_{planner}_vs_{baseline}_pct",
                                   paired_reduction(cell, f"{planner}/predicted", f"{planner}/{baseline}")))
                row[f"oracle_share_{planner}_vs_{baseline}"] = oracle_share(cell, planner, baseline)
            row.update(flatten(f"oracle_{planner}_vs_landing-report_pct",
                               paired_reduction(cell, f"{planner}/oracle", f"{planner}/landing-report")))
        for regime in REGIME_ORDER:
            row.update(flatten(f"paths_{regime}_pct", paired_reduction(cell, f"epds/{regime}", f"astar/{regime}")))
        for less, more in MORE_INFORMATION:
            row[f"worse_{more}_than_{less}"] = sum(
                1 for r in cell for planner in REGIME_PLANNERS
                if (value(r, f"{planner}/{more}", "delivery_s") or 0.0) >
                (value(r, f"{planner}/{less}", "delivery_s") or 0.0) + 1e-6)
        row["runs_per_pair"] = len(cell) * len(REGIME_PLANNERS)
        rows.append(row)
    return rows


def reduction_over_points(records: list[dict], ours: str, baseline: str, names: Sequence[str] = REGIME_NAMES,
                          select=lambda point: True) -> dict:
    """``ours`` against ``baseline`` over the chosen points: per seed the mean of its
    per-point reductions (%), then the interval over seeds."""
    points = {point: cell for point, cell in group(records, names).items() if select(point)}
    by_seed: dict[int, list[float]] = {}
    for cell in points.values():
        for r in cell:
            by_seed.setdefault(r["seed"], []).append(
                reduction_pct(value(r, ours, "delivery_s"), value(r, baseline, "delivery_s")))
    return {**interval([_mean(v) for v in by_seed.values()]), "points": len(points)}

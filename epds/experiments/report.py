"""``report.md``: every experiment's figure beside the paper's claims, judged on the data.

Every comparison with the paper is a :class:`~epds.experiments.claims.Claim` (a measured
interval against a threshold or another interval), so the report says what this run found,
with the numbers that decide, even where that contradicts the paper. A sentence that
explains a mechanism is written only where the measured quantities show it; otherwise the
report says what they show.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable, Sequence

from epds.experiments.claims import FAILS, HOLDS, UNSETTLED, Claim, Estimate, difference
from epds.experiments.delivery import REGIME_ORDER, REGIME_VARIANTS

TITLES = {
    "rmse_table": "1. RMSE by model and feature selection",
    "length_rmse": "2. RMSE over input and prediction lengths",
    "execution_time": "3. Average execution time against the number of drones",
    "delivery_time": "4. Average delivery time per approach",
    "length_delivery": "5. Input and prediction length against average delivery time",
    "speed_recharge": "6. Drone speed and recharging time",
    "network_size": "7. Network size",
    "regimes": "8. Information regimes: when a waiting drone learns of its pad",
    "gap": "9. Gap to the optimum",
}
VERDICTS_EXPLAINED = (
    "Each section judges the paper's claims on such intervals: a claim **holds** where the 95 % interval of "
    "what it is judged on lies wholly on the claimed side of the threshold (or of the other interval), "
    "**does not hold** where it lies wholly on the other side, and is **not settled** where the interval "
    "includes the threshold or the two intervals overlap. A difference of two independent means has the root "
    "sum of squares of their half-widths.")
LABELS = {"epds": "EPDS", "epds[segment-mean]": "EPDS (segment means)", "epds[recorded]": "EPDS (recorded, ideal)",
          "astar": "A*", "dijkstra": "Dijkstra", "bellman-ford": "Bellman-Ford"}


def _finite(value) -> bool:
    return value is not None and isinstance(value, (int, float)) and math.isfinite(value)


def _ci(mean, half, digits: int = 1, unit: str = "") -> str:
    if not _finite(mean):
        return "n/a"
    suffix = f" {unit}" if unit else ""
    if not _finite(half):
        return f"{mean:.{digits}f}{suffix}"
    return f"{mean:.{digits}f} ± {half:.{digits}f}{suffix}"


def _stat(stats: dict, digits: int = 1, unit: str = "") -> str:
    return _ci(stats["mean"], stats["ci95"], digits, unit)


def _col(row: dict, prefix: str, digits: int = 1, unit: str = "") -> str:
    return _ci(row.get(prefix), row.get(f"{prefix}_ci95"), digits, unit)


def _pct(value, digits: int = 1) -> str:
    return "n/a" if not _finite(value) else f"{value:.{digits}f} %"


def _find(rows: Sequence[dict], **match) -> dict:
    """The first row with these values, or an empty one (whose cells read "n/a")."""
    return next((r for r in rows if all(r.get(k) == v for k, v in match.items())), {})


def _table(header: Sequence[str], body: Sequence[Sequence[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *["| " + " | ".join(str(c) for c in row) + " |" for row in body]]


# -- headline -------------------------------------------------------------------------------

def headline_rows(sections: dict) -> list[dict]:
    """One row per experiment (two where a figure has two parts): EPDS, A*, Dijkstra, reductions."""
    rows = []

    def add(label: str, metric: str, unit: str, scale: float, head: dict, paper: str) -> None:
        row = {"experiment": label, "metric": metric, "unit": unit, "points": head["points"],
               "seeds": head["seeds"], "paper": paper}
        for variant in ("epds", "astar", "dijkstra"):
            stats = head[variant]
            row[variant] = {k: (v * scale if k != "n" and _finite(v) else v) for k, v in stats.items()}
        for baseline in ("astar", "dijkstra"):
            row[f"reduction_vs_{baseline}_pct"] = head[f"reduction_vs_{baseline}_pct"]
            row[f"reduction_vs_{baseline}_range"] = head[f"reduction_vs_{baseline}_range"]
        rows.append(row)

    if "execution_time" in sections:
        built = sections["execution_time"]
        add(f"3. execution time, {built['network']}", "execution time", "ms", 1000.0, built["headline"],
            "EPDS fastest of all approaches")
    if "delivery_time" in sections:
        for network, head in sections["delivery_time"]["headlines"].items():
            add(f"4. delivery time, {network}", "average delivery time", "s", 1.0, head,
                "about 14 % lower than Dijkstra and A*")
    if "length_delivery" in sections:
        add("5. sequence lengths", "average delivery time", "s", 1.0, sections["length_delivery"]["headline"],
            "high at short lengths, stable for long predictions")
    if "speed_recharge" in sections:
        built = sections["speed_recharge"]
        add("6. speed and recharge, whole grid", "average delivery time", "s", 1.0, built["headline"],
            "EPDS better at slow speed and fast recharge")
        speed, recharge = built["corner"]
        add(f"6. slowest speed ({100 * speed:g} cm/s), fastest recharge ({recharge:g} s)", "average delivery time",
            "s", 1.0, built["corner_headline"], "about 16 % lower than A*")
    if "network_size" in sections:
        built = sections["network_size"]
        add("7. network size, delivery", "average delivery time", "s", 1.0, built["headline"],
            "EPDS better, more so on larger networks")
        add("7. network size, execution", "execution time", "ms", 1000.0, built["execution_headline"],
            "EPDS faster, more so on larger networks")
    return rows


def _headline_table(rows: list[dict]) -> list[str]:
    body = []
    for r in rows:
        digits = 2 if r["unit"] == "ms" else 1
        cells = [r["experiment"], f"{r['metric']} ({r['unit']})"]
        cells += [_stat(r[v], digits) for v in ("epds", "astar", "dijkstra")]
        for baseline in ("astar", "dijkstra"):
            stats, (low, high) = r[f"reduction_vs_{baseline}_pct"], r[f"reduction_vs_{baseline}_range"]
            span = f" [{low:.1f} to {high:.1f}]" if r["points"] > 1 and _finite(low) else ""
            cells.append(f"{_stat(stats)} %{span}")
        cells += [f"{r['points']} × {r['seeds']}", r["paper"]]
        body.append(cells)
    return _table(("experiment", "metric", "EPDS", "A*", "Dijkstra", "EPDS lower than A*", "EPDS lower than Dijkstra",
                   "points × seeds", "paper"), body)


# -- the report -----------------------------------------------------------------------------

def markdown(config: dict, sections: dict, scheduler: dict | None, run: dict, history: list[dict],
             dataset: dict, settings: dict) -> str:
    quick = run.get("quick")
    lines = ["# The paper's experiments, reproduced", "",
             ("Every figure below was generated by `epds experiments` from this project's simulator "
              "(`skysim dataset`), its delivery simulation and its trained models, beside what the paper "
              "\"Energy-Predictive Planning for Optimizing Drone Service Delivery\" reports in its section "
              "\"Experiments and Results\". Nothing is tuned to match the paper."), ""]
    if quick:
        lines += [("**This is a `--quick` run: fewer seeds and points, shorter training. Its figures check the "
                   "chain from dataset to report; they are not results to quote.**"), ""]
    lines += ["## Headline", ""]
    heads = headline_rows(sections)
    if heads:
        lines += _headline_table(heads)
        lines += ["", ("Means with 95 % Student-t intervals over seeds. For an experiment of several points, a "
                  "seed's value is its mean over the points, and a reduction is a seed's mean over the points of "
                  "100 × (1 − EPDS / baseline), paired by seed (same requests, same replayed flights); the "
                  "brackets give the lowest and highest per-point mean reduction."), "",
                  VERDICTS_EXPLAINED, ""]
    else:
        lines += ["No delivery experiment has been run into this folder yet.", ""]
    if "regimes" in sections:
        lines += _regimes_headline(sections["regimes"], config)
    lines += _run_section(config, scheduler, run, history, dataset, settings)
    writers = {"rmse_table": _rmse_section, "length_rmse": _length_rmse_section,
               "execution_time": _execution_section, "delivery_time": _delivery_section,
               "length_delivery": _length_delivery_section, "speed_recharge": _speed_recharge_section,
               "network_size": _network_size_section, "regimes": _regimes_section,
               "gap": _gap_section}
    for name, title in TITLES.items():
        lines += [f"## {title}", ""]
        if name not in sections:
            lines += [f"Not run into this folder (`epds experiments --only {name}` runs it).", ""]
            continue
        lines += writers[name](config, sections[name], settings)
        lines.append("")
    return "\n".join(lines)


def _run_section(config: dict, scheduler: dict | None, run: dict, history: list[dict], dataset: dict,
                 settings: dict) -> list[str]:
    m = config["models"]
    computed = [h for h in history if h.get("units_computed")]
    if run["units_computed"]:
        computed.append(run)
    parts = [f"{h['units_computed']} units in {h['wall_s']:.0f} s wall time with {h['workers']} worker process(es) "
             f"on {h['cpu_count']} cores" for h in computed]
    lines = ["## How this was run", "",
             (f"- {run['units_total']} units ({config['run']['seeds']} seeds a point), computed by "
              f"{len(computed)} invocation(s) of the command: {'; '.join(parts) or 'none'} (each wall time counts "
              "the dataset and the units, not the few seconds of writing these outputs). The last invocation "
              f"computed {run['units_computed']} and loaded {run['units_total'] - run['units_computed']} from "
              "`units/`.")]
    source = dataset.get("dataset") or "generated into `dataset/` by `skysim dataset` from " \
        f"`{config['run']['campaign']}`"
    lines.append(f"- Dataset: {source}.")
    lines.append(f"- Simulation defaults (`configs/simulation.toml`): "
                 f"speed {100 * settings['speed_mps']:g} cm/s, a stop recharging {settings['stop_recharge_s']:g} s on "
                 "average over the network's segments, each in proportion to the energy it puts back (the paper's "
                 "recharging time; experiments 6 and 8 set their own), "
                 f"prediction after {100 * settings['prediction_share']:g} % of a segment, all drones released "
                 "together; flights replayed from the dataset.")
    lines.append(f"- Models (experiments 1, 2, 5 and EPDS's predictor): hidden {m['hidden']}, {m['layers']} "
                 f"layer(s), learning rate {m['lr']:g}, early stopping after {m['patience']} epochs without "
                 f"improvement, at most {m['max_train_windows']} windows an epoch. The paper trains hidden sizes "
                 "of 32-512; the project's default model (hidden 64, 2 layers, 60 epochs) takes about 90 s to train "
                 "on two cores, too long for ten seeds of every point in 30 minutes, so these are smaller and "
                 "train for fewer epochs.")
    if scheduler:
        rm = scheduler["rmse_mv"]
        lines.append(f"- EPDS's predictor in experiments 3, 4, 6 and 7: {scheduler['model']} (input "
                     f"{scheduler['len_in']}, prediction {scheduler['len_pred']} samples), {scheduler['epochs_run']} "
                     f"epochs, test RMSE {rm[scheduler['model']]:.2f} mV (physics baseline {rm['physics']:.2f} mV). "
                     "The replay serves recorded flights of the whole dataset, including the model's training "
                     "flights, so its predictions there are, if anything, optimistic.")
    return lines + [""]


# -- shared pieces of the sections ----------------------------------------------------------

ZERO_PCT = Estimate.exact("", 0.0, "%")


def _figure(built: dict, name: str, alt: str, description: str = "", data_note: str = "") -> list[str]:
    """A section's figure (the file type this run wrote), its data file and what its table shows."""
    lines = [f"![{alt}]({built.get('figure', name + '.png')})", "", f"Data: `{name}.csv`{data_note}.", ""]
    return lines + [description, ""] if description else lines


def _seconds(samples: int) -> str:
    return f"{samples / 10:g} s"


def _grid(corner: str, row_keys: Sequence, column_keys: Sequence, row_name: Callable, column_name: Callable,
          cell: Callable) -> list[str]:
    """A table of one value per (row key, column key), such as input × prediction length."""
    body = [[row_name(r), *[cell(r, c) for c in column_keys]] for r in row_keys]
    return _table((corner, *[column_name(c) for c in column_keys]), body)


def _compared(paper: str, ours: Sequence[str], claims: Sequence[Claim]) -> list[str]:
    """The paper's claims, what this run measured, and each claim's verdict on the data."""
    lines = ["", f"**Paper:** {paper}", "", f"**Ours:** {ours[0]}", *ours[1:]]
    if claims:
        lines += ["", "**Against the paper:**", *[c.line() for c in claims]]
    return lines


def _why(first: str, *more: str) -> list[str]:
    return ["", f"**Where and why it differs.** {first}", *[m for m in more if m]]


def _reduction(label: str, row: dict, baseline: str = "astar") -> Estimate:
    return Estimate.column(label, row, f"reduction_vs_{baseline}_pct", "%")


def _mean_reduction(head: dict, baseline: str, over: str) -> Estimate:
    """A headline's reduction against a baseline: per seed the mean over the points, over seeds."""
    return Estimate.of(f"the mean over the {over} of EPDS's reduction against {LABELS[baseline]}",
                       head[f"reduction_vs_{baseline}_pct"], "%")


def _gain_claims(statement: str, reduction: Estimate, paper: float | None = None) -> list[Claim]:
    """EPDS below a baseline (its reduction against 0 %) and, where the paper gives its figure, by about that."""
    claims = [Claim(statement, reduction, ">", ZERO_PCT)]
    if paper is not None:
        claims.append(Claim(f"{statement}, by about {paper:g} %", reduction, "~",
                            Estimate.exact("the paper's", paper, "%")))
    return claims


def _mean_of(rows: Sequence[dict], column: str, **match) -> float:
    values = [r[column] for r in rows if all(r[k] == v for k, v in match.items()) and _finite(r[column])]
    return statistics.fmean(values) if values else math.nan


def _names(by_point: dict) -> str:
    chosen = sorted(set(by_point.values()))
    if len(chosen) == 1:
        return f"{LABELS[chosen[0]]} at every count"
    return "; ".join(f"{LABELS[a]} at {', '.join(str(n) for n, v in by_point.items() if v == a)}" for a in chosen)


# -- 1 --------------------------------------------------------------------------------------

RMSE_CLAIMS = (("The Bi-LSTM is better than the vanilla RNN (on vbat)", "bilstm-vbat", "rnn-vbat"),
               ("vbat alone is better than all features", "bilstm-vbat", "bilstm-all"),
               ("PCA is better than all features", "bilstm-pca", "bilstm-all"))
"""The paper's model table as claims: (claim, predictor with the lower RMSE, the other)."""


def _rmse_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, wins = built["rows"], built["wins"]
    t = config["rmse_table"]
    lines = _figure(built, "rmse_table", "RMSE by model", (
        "Each seed splits the flights into training, validation and test flights and draws the initial "
        f"weights; input {t['len_in']} samples ({_seconds(t['len_in'])}), prediction {t['len_pred']} samples "
        f"({_seconds(t['len_pred'])}), at most {t['epochs']} epochs; every predictor is scored on the same "
        "windows of the test flights (RMSE of vbat)."))
    body = [[r["predictor"], _col(r, "rmse_mv", 2), _col(r, "ratio_to_physics", 2),
             "" if r["paper_rmse"] is None else f"{r['paper_rmse']:.4f}"] for r in rows]
    lines += _table(("predictor", "RMSE (mV)", "RMSE / physics baseline", "paper RMSE (no unit given)"), body)
    models = [r for r in rows if r["paper_rmse"] is not None]
    ours = [r["predictor"] for r in sorted(models, key=lambda r: r["rmse_mv"])]
    paper = [r["predictor"] for r in sorted(models, key=lambda r: r["paper_rmse"])]
    rmse = {r["predictor"]: Estimate.column(f"{r['predictor']}'s RMSE", r, "rmse_mv", "mV", 2) for r in models}
    claims = [Claim(text, rmse[a], "<", rmse[b]) for text, a, b in RMSE_CLAIMS if a in rmse and b in rmse]
    won = [f"- {pair.split(' < ')[0]} has the lower RMSE than {pair.split(' < ')[1]} in {w} of {n} seeds."
           for pair, (w, n) in wins.items() if not pair.endswith("< physics")]
    lines += _compared(f"{', '.join(paper)} from best to worst (Bi-LSTM better than the vanilla RNN; vbat alone "
                       "better than all features; PCA slightly better than all features).",
                       [f"{', '.join(ours)} from best to worst (by mean RMSE).", *won], claims)
    physics_wins = [(p.split(" < ")[0], w) for p, w in wins.items() if p.endswith("< physics")]
    beaten = [f"{name} in {w} of {n} seeds" for name, (w, n) in physics_wins]
    rarely = sum(w for _, (w, _) in physics_wins) < sum(n for _, (_, n) in physics_wins) / 2
    paper_values = [r["paper_rmse"] for r in models]
    return lines + _why(
        f"The paper's RMSEs ({min(paper_values):.3f}-{max(paper_values):.3f}) carry no unit; ours are millivolts "
        "of a simulated Crazyflie 2.1 cell, whose vbat is smooth and read in ADC steps of about 5 mV (the models "
        f"here err by {min(r['rmse_mv'] for r in models):.2f} to {max(r['rmse_mv'] for r in models):.2f} mV), "
        "so the absolute values cannot be compared.",
        "A physics baseline the paper does not have (the cell's equivalent circuit, calibrated on the input "
        f"window) is beaten by {'; '.join(beaten)}.",
        ("It is beaten in fewer than half of these seeds: the simulated vbat comes from the same kind of circuit, "
         "so the baseline is nearly the data's own model.") if rarely else "")


# -- 2 --------------------------------------------------------------------------------------

def _length_rmse_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, steps = built["rows"], built["steps"]
    sweep = config["length_sweep"]
    lens_in, lens_pred = sorted(sweep["len_in"]), sorted(sweep["len_pred"])
    lines = _figure(built, "length_rmse", "RMSE over sequence lengths", (
        f"One Bi-LSTM on vbat a (input length, prediction length, seed), at most {sweep['epochs']} epochs, "
        "scored on its seed's test flights beside the physics baseline on the same windows. Bi-LSTM RMSE "
        "in mV, mean ± 95 % half-width (rows: input length, columns: prediction length, seconds):"))
    lines += _grid("input \\ prediction", lens_in, lens_pred, _seconds, _seconds,
                   lambda i, p: _col(_find(rows, len_in=i, len_pred=p), "bilstm_rmse_mv", 2))
    short, long_ = min(sweep["ci_len_pred"]), max(sweep["ci_len_pred"])
    paper_ci = config["paper"]["ci_prediction_s"]
    ours = []
    for len_pred in (short, long_):
        cells = [_find(rows, len_in=n, len_pred=len_pred) for n in lens_in]
        series = [c.get("bilstm_rmse_mv") for c in cells]
        if len(series) < 2 or not all(_finite(v) for v in series):
            continue
        halves = [c["bilstm_rmse_mv_ci95"] for c in cells if _finite(c["bilstm_rmse_mv_ci95"])]
        change = statistics.fmean(abs(b - a) for a, b in zip(series, series[1:]))
        ours.append(f"at a {_seconds(len_pred)} prediction the RMSE is {series[0]:.2f} mV with a "
                    f"{_seconds(lens_in[0])} input, lowest ({min(series):.2f} mV) with "
                    f"{_seconds(lens_in[series.index(min(series))])} and {series[-1]:.2f} mV with "
                    f"{_seconds(lens_in[-1])}; it changes by {change:.2f} mV on average from one input length to "
                    "the next" + (f", within intervals of ±{statistics.fmean(halves):.2f} mV" if halves else ""))
    claims = []
    if len(lens_in) > 1:
        if short != long_:
            claims.append(Claim("At a short prediction the RMSE fluctuates more over the input lengths than at a "
                                "long one",
                                Estimate.of(f"the mean change per seed at {_seconds(short)}", steps[short], "mV", 2),
                                ">", Estimate.of(f"that at {_seconds(long_)}", steps[long_], "mV", 2)))
        rmse_at = {n: Estimate.column(f"the RMSE with a {_seconds(n)} input", _find(rows, len_in=n, len_pred=long_),
                                      "bilstm_rmse_mv", "mV", 2) for n in (lens_in[0], lens_in[-1])}
        claims.append(Claim(f"A shorter input is preferred for a longer prediction ({_seconds(long_)})",
                            rmse_at[lens_in[0]], "<", rmse_at[lens_in[-1]]))
    ratios = [r for r in rows if _finite(r["ratio_to_physics"])]
    better = sum(r["ratio_to_physics"] < 1 for r in ratios)
    lines += _compared(
        f"at a short prediction ({paper_ci[0]:g} s) the RMSE fluctuates substantially and becomes smoother as the "
        "input length increases; for longer predictions it drops rapidly for the smaller input lengths and then "
        f"stabilises; a shorter input is preferred for a longer prediction. Its bands are drawn for "
        f"{' s and '.join(f'{v:g}' for v in paper_ci)} s predictions.",
        ["; ".join(ours) + ".", "", f"The Bi-LSTM is below the physics baseline in {better} of {len(ratios)} cells "
         "(ratio of RMSEs on the same windows, in the data file)."], claims)
    return lines + _why(
        "Each cell is scored on the windows that start once its input fits in a segment, so a longer input leaves "
        "out more of each segment's start (the take-off and climb): comparisons across input lengths score "
        "different windows, while the ratio to the physics baseline compares on the same windows. The sweep's "
        f"models are the lightest of the run (at most {sweep['epochs']} epochs of at most "
        f"{sweep['max_train_windows']} windows, to fit {len(lens_in) * len(lens_pred) * config['run']['seeds']} "
        "of them in the time budget).",
        (f"The paper's {paper_ci[-1]:g} s band lies outside its own table's prediction range; the longest "
         f"prediction here is {_seconds(max(lens_pred))}.") if paper_ci[-1] * 10 > max(lens_pred) else "")


# -- 3 --------------------------------------------------------------------------------------

PROPORTIONAL = 1.5
"""A time "grows about in proportion" to the drones while its growth is within this factor of theirs."""


def _execution_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, network, head = built["rows"], built["network"], built["headline"]
    drones = sorted(config["drones"]["drones"])
    approaches = ("bellman-ford", "dijkstra", "astar", "epds")
    lines = _figure(built, "execution_time", "Execution time", (
        f"Execution time on {network}: every request's path plus the initial FCFS time plan, the work the "
        "paper's planners do, in ms (for each seed the median of 5 repetitions; mean ± 95 % over seeds). "
        "EPDS's rescheduling while the drones fly and its Bi-LSTM inference are measured apart (last columns)."),
        " (every network)")

    def at(n: int, approach: str) -> dict:
        return _find(rows, network=network, drones=n, approach=approach)

    def time_at(n: int, approach: str, label: str = "") -> Estimate:
        return Estimate.column(label or f"{LABELS[approach]}'s at {n} drones", at(n, approach), "execution_ms", "ms", 2)

    body = [[str(n), *[_col(at(n, a), "execution_ms", 2) for a in approaches],
             _col(at(n, "epds"), "scheduling_ms", 2), _col(at(n, "epds"), "prediction_ms", 0)] for n in drones]
    lines += _table(("drones", *[LABELS[a] for a in approaches], "EPDS rescheduling", "EPDS inference"), body)
    fastest = {n: min(approaches, key=lambda a: at(n, a)["execution_ms"]) for n in drones}
    slowest = {n: max(approaches, key=lambda a: at(n, a)["execution_ms"]) for n in drones}
    growth = {a: at(drones[-1], a)["execution_ms"] / at(drones[0], a)["execution_ms"] for a in approaches}
    rise = {a: difference(f"{LABELS[a]}'s rise from {drones[0]} to {drones[-1]} drones", time_at(drones[-1], a),
                          time_at(drones[0], a)) for a in ("bellman-ford", "dijkstra")}
    runner_up = max(approaches[1:], key=lambda a: at(drones[-1], a)["execution_ms"])
    claims = [Claim(f"Bellman-Ford is the slowest (at {drones[-1]} drones)",
                    time_at(drones[-1], "bellman-ford", f"Bellman-Ford's time at {drones[-1]} drones"), ">",
                    time_at(drones[-1], runner_up, f"the next slowest, {LABELS[runner_up]}'s"))]
    if len(drones) > 1:
        claims.append(Claim("Bellman-Ford's time rises with the number of drones faster than Dijkstra's",
                            rise["bellman-ford"], ">", rise["dijkstra"]))
    for b in ("astar", "dijkstra"):
        claims += _gain_claims(f"EPDS is faster than {LABELS[b]}", _mean_reduction(head, b, "drone counts"))
    lines += _compared(
        "Bellman-Ford is the slowest and its time rises rapidly with the number of drones (more possible "
        "composition plans); Dijkstra's rises much more slowly; EPDS computes its solutions significantly faster "
        "than all the others.",
        [f"the fastest is {_names(fastest)}; the slowest is {_names(slowest)}. From {drones[0]} to {drones[-1]} "
         "drones the time grows " + ", ".join(f"×{growth[a]:.1f} ({LABELS[a]})" for a in approaches)
         + f". EPDS's execution time is {_stat(head['reduction_vs_astar_pct'])} % lower than A*'s and "
         f"{_stat(head['reduction_vs_dijkstra_pct'])} % lower than Dijkstra's (negative: higher)."], claims)
    more = drones[-1] / drones[0]
    low, high = min(growth.values()), max(growth.values())
    faster = [LABELS[a] for a in approaches if growth[a] > PROPORTIONAL * more]
    epds_fastest = sum(v == "epds" for v in fastest.values())
    last = at(drones[-1], "epds")
    return lines + _why(
        "Every request's path is searched on its own (waiting is left to the schedule), and no planner here "
        "searches over combinations of plans; "
        + (f"accordingly no planner's time grows more than about in proportion to the number of drones "
           f"(×{low:.1f} to ×{high:.1f} for ×{more:g} the drones)." if not faster else
           f"still, the time grows ×{low:.1f} to ×{high:.1f} for ×{more:g} the drones, more than {PROPORTIONAL:g} "
           f"times the drones' growth for {', '.join(faster)}.")
        + f" By the means, Bellman-Ford is the slowest at {sum(v == 'bellman-ford' for v in slowest.values())} of "
        f"{len(drones)} drone counts. EPDS runs A*'s search with the paper's eq. 1 heuristic (remaining distance "
        f"over speed plus the energy to recharge for it), expanding {built['expanded']['epds']:.1f} nodes a request "
        f"on average against A*'s {built['expanded']['astar']:.1f}; it is the fastest at {epds_fastest} of "
        f"{len(drones)} counts.",
        (f"At {drones[-1]} drones EPDS's rescheduling in flight takes {last['scheduling_ms']:.1f} ms and its Bi-LSTM "
         f"inference {last['prediction_ms']:.0f} ms, {last['prediction_ms'] / last['execution_ms']:.0f} times its "
         "execution time: work the no-prediction approaches do not do, which the paper's comparison does not "
         "show.") if _finite(last.get("prediction_ms")) else "",
        "The timings come from worker processes sharing the machine's cores with each other (and with whatever "
        "else ran), so they carry that noise; the intervals include it.")


# -- 4 --------------------------------------------------------------------------------------

SAME_AS_RECORDED = 0.03
"""Delivery times within this share of those flown with the recorded energies count as the same."""


def _delivery_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    networks = config["drones"]["networks"]
    drones = sorted(config["drones"]["drones"])
    variants = ("epds", "epds[segment-mean]", "epds[recorded]", "astar", "dijkstra")
    paper = config["paper"]["delivery_reduction_pct"]
    lines = _figure(built, "delivery_time", "Delivery time", data_note=" (with the parts of the delivery time: ground "
                    "wait, hover, flight, charging)")
    for network in networks:
        body = []
        for n in drones:
            epds = _find(rows, network=network, drones=n, variant="epds")
            body.append([str(n), *[_col(_find(rows, network=network, drones=n, variant=v), "delivery_s")
                                   for v in variants],
                         _col(epds, "lower_bound_s"), _col(epds, "reduction_vs_astar_pct") + " %",
                         _col(epds, "reduction_vs_dijkstra_pct") + " %"])
        lines += [f"Average delivery time on {network}, s (mean ± 95 %):", ""]
        lines += _table(("drones", *[LABELS[v] for v in variants], "lower bound", "EPDS vs A*", "EPDS vs Dijkstra"),
                        body)
        lines.append("")
    ours, claims = [], []
    for network, head in built["headlines"].items():
        low, high = head["reduction_vs_astar_range"]
        ours.append(f"on {network} EPDS is {_stat(head['reduction_vs_astar_pct'])} % below A* on average over the "
                    f"drone counts ({low:.1f} % to {high:.1f} % from point to point) and "
                    f"{_stat(head['reduction_vs_dijkstra_pct'])} % below Dijkstra")
        for b in ("astar", "dijkstra"):
            claims += _gain_claims(f"EPDS's average delivery time is lower than {LABELS[b]}'s on {network}",
                                   _mean_reduction(head, b, "drone counts"), paper)
    same_bf, runs = built["bellman_ford_same_paths"]
    same_astar, _ = built["astar_same_paths"]
    claims.append(Claim("Dijkstra and Bellman-Ford produce identical composition plans",
                        Estimate.exact(f"the number of runs (of {runs}) in which their paths differ", runs - same_bf),
                        "=", Estimate.exact("", 0)))
    lines += _compared(f"EPDS's average delivery time is about {paper:g} % lower than Dijkstra's and A*'s; Dijkstra "
                       "and Bellman-Ford produce identical composition plans.",
                       ["; ".join(ours) + f". Bellman-Ford chose the same paths as Dijkstra in {same_bf} of {runs} "
                        f"runs, and A* in {same_astar} of {runs} (all three search for the fastest path)."], claims)
    return lines + _why(
        f"The paper does not say for which network and number of drones its {paper:g} % holds. Without prediction "
        "a drone waiting for a pad is given its take-off time only when the drone on that pad lands and reports "
        "its battery, and then flies its whole segment while the pad stands free; with the prediction made during "
        "the flight ahead, EPDS lets it take off early enough to land as the pad frees. What this run shows of "
        "that:", *_waiting_removed(rows, networks, drones), _recorded_gap(rows))


def _waiting_removed(rows: Sequence[dict], networks: Sequence[str], drones: Sequence[int]) -> list[str]:
    """Per network: the gain at the fewest and most drones, whether it grows, and how much of it is waiting."""
    lines, grows, mostly_waiting = [], [], []
    for network in networks:
        first, last = (_find(rows, network=network, drones=n, variant="epds") for n in (drones[0], drones[-1]))
        astar = _find(rows, network=network, drones=drones[-1], variant="astar")
        if not (first and last and astar):
            continue
        claim = Claim(f"On {network} the gain grows with the number of drones",
                      _reduction(f"the reduction against A* at {drones[-1]} drones", last), ">",
                      _reduction(f"that at {drones[0]}", first))
        gain = astar["delivery_s"] - last["delivery_s"]
        waiting = astar["ground_wait_s"] + astar["hover_s"] - last["ground_wait_s"] - last["hover_s"]
        grows.append(claim.verdict == HOLDS)
        mostly_waiting.append(gain > 0 and waiting > gain / 2)
        lines += [f"- {network}: {_pct(first['reduction_vs_astar_pct'])} at {drones[0]} drones, "
                  f"{_pct(last['reduction_vs_astar_pct'])} at {drones[-1]}; at {drones[-1]} drones A*'s drones wait "
                  f"{astar['ground_wait_s']:.1f} s on the ground on average, EPDS's {last['ground_wait_s']:.1f} s on "
                  f"the ground and {last['hover_s']:.1f} s hovering: of a delivery {gain:.1f} s shorter with EPDS, "
                  f"{waiting:.1f} s is waiting removed.", claim.line()]
    if grows:
        lines.append(f"- At {drones[-1]} drones, " + (
            "most of EPDS's gain is waiting removed on every network" if all(mostly_waiting) else
            "waiting removed is not most of EPDS's gain on every network") + (
            "; the gain grows with how many drones share each pad." if all(grows) else
            "; that the gain grows with the number of drones is not shown on every network."))
    return lines


def _recorded_gap(rows: Sequence[dict]) -> str:
    """How far the Bi-LSTM's delivery times are from those of the recorded energies themselves."""
    gaps = [(a["delivery_s"] - b["delivery_s"], b["delivery_s"]) for a in rows if a["variant"] == "epds"
            for b in rows if b["variant"] == "epds[recorded]" and b["network"] == a["network"]
            and b["drones"] == a["drones"]]
    if not gaps:
        return ""
    gap, recorded = max(gaps, key=lambda g: abs(g[0]) / g[1])
    if abs(gap) / recorded < SAME_AS_RECORDED:
        return (f"- The Bi-LSTM's predictions give the same delivery times as the recorded energies themselves "
                f"within {max(abs(g) for g, _ in gaps):.1f} s at every point (under {100 * SAME_AS_RECORDED:g} %): "
                "what EPDS gains comes from when the estimate is used, not from its accuracy.")
    return (f"- With the Bi-LSTM's predictions the delivery time is up to {abs(gap):.1f} s "
            f"({100 * abs(gap) / recorded:.0f} %) {'above' if gap > 0 else 'below'} what the recorded energies give"
            + (": here the model's errors cost delivery time." if gap > 0 else "."))


# -- 5 --------------------------------------------------------------------------------------

SMALL_RECHARGE_ERROR = 0.01
"""A recharge error under this share of the flight time is too small to move the schedule."""
PAPER_GOOD_INPUTS = (25, 75)
PAPER_LONG_PREDICTION = 100
"""The paper: inputs of 2.5-7.5 s do well for long predictions (10-15 s), in samples of 100 ms."""


def _length_delivery_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    sweep = config["length_sweep"]
    lens_in, lens_pred = sorted(sweep["len_in"]), sorted(sweep["len_pred"])
    astar = _find(rows, variant="astar")
    lines = _figure(built, "length_delivery", "Sequence length and delivery time", (
        f"EPDS on {sweep['network']} with {sweep['drones']} drones, predicting with the Bi-LSTM of each "
        "(input, prediction) cell of experiment 2 (the same units). Average delivery time, s (mean ± 95 %), "
        "and in brackets the predictions over the seeds: made / of them late (waiting for a full input window) / "
        "failed / missed (the segment landed before its window was full):"))

    def cell(len_in: int, len_pred: int) -> str:
        row = _find(rows, len_in=len_in, len_pred=len_pred, variant="epds")
        if not row:
            return "n/a"
        counts = "/".join(str(int(row.get(k) or 0)) for k in ("predictions", "late_predictions",
                                                               "failed_predictions", "missed_predictions"))
        return f"{_col(row, 'delivery_s')} ({counts})"

    lines += _grid("input \\ prediction", lens_in, lens_pred, _seconds, _seconds, cell)
    if astar:
        lines += ["", (f"A* on the same requests: {_col(astar, 'delivery_s')} s; no-congestion lower bound "
                  f"{_col(astar, 'lower_bound_s')} s.")]
    paper = ("the average delivery time becomes extremely high when the input and prediction lengths are short "
             "(prediction uncertainty grows along the chained predictions); all curves stabilise as the prediction "
             "length increases; inputs of 2.5-7.5 s do well for long predictions (10-15 s).")
    epds = [r for r in rows if r["variant"] == "epds" and _finite(r["delivery_s"])]
    if not (epds and astar):
        return lines + _compared(paper, ["no delivery time was measured."], []) + _why("Nothing to compare.")
    worst, best = max(epds, key=lambda r: r["delivery_s"]), min(epds, key=lambda r: r["delivery_s"])
    shortest = _find(rows, len_in=lens_in[0], len_pred=lens_pred[0], variant="epds")
    claims = _length_delivery_claims(epds, shortest, astar)
    lines += _compared(paper, [
        f"the shortest cell (input {_seconds(lens_in[0])}, prediction {_seconds(lens_pred[0])}) gives "
        f"{_col(shortest, 'delivery_s')} s; the best cell {best['delivery_s']:.1f} s (input "
        f"{_seconds(best['len_in'])}, prediction {_seconds(best['len_pred'])}), the worst {worst['delivery_s']:.1f} s "
        f"(input {_seconds(worst['len_in'])}, prediction {_seconds(worst['len_pred'])}), against A*'s "
        f"{astar['delivery_s']:.1f} s."], claims)
    spread = worst["delivery_s"] - best["delivery_s"]
    same = (f"Every cell gives EPDS's delivery time within {spread:.2f} s: at a {settings['stop_recharge_s']:g} s "
            "recharge per stop every stay is longer than the flights, so the landing report reaches each waiting "
            "drone before its take-off and a prediction, good or bad, never moves one (experiment 8 takes this "
            "apart)." if spread < 0.5 and settings.get("stop_recharge_s") else "")
    return lines + _why(_failed_predictions(epds, lens_in, lens_pred, astar, settings),
                        _prediction_error(epds, high_at_short=claims[0].verdict if claims else ""), same)


def _length_delivery_claims(epds: Sequence[dict], shortest: dict, astar: dict) -> list[Claim]:
    """Short lengths against the best other cell; the paper's good inputs against A* at a long prediction."""
    others = [r for r in epds if r is not shortest]
    if not (shortest and others):
        return []
    best = min(others, key=lambda r: r["delivery_s"])
    claims = [Claim("Short input and prediction lengths make the delivery time high",
                    Estimate.column("EPDS's delivery time in the shortest cell", shortest, "delivery_s", "s"), ">",
                    Estimate.column(f"that in the best other cell (input {_seconds(best['len_in'])}, prediction "
                                    f"{_seconds(best['len_pred'])})", best, "delivery_s", "s"))]
    longest = max(r["len_pred"] for r in epds)
    if longest >= PAPER_LONG_PREDICTION:
        claims += [Claim(f"A {_seconds(r['len_in'])} input does well for a long prediction ({_seconds(longest)}), "
                         "better than no prediction",
                         Estimate.column("EPDS's delivery time", r, "delivery_s", "s"), "<",
                         Estimate.column("A*'s", astar, "delivery_s", "s"))
                   for r in epds if r["len_pred"] == longest
                   and PAPER_GOOD_INPUTS[0] <= r["len_in"] <= PAPER_GOOD_INPUTS[1]]
    return claims


def _failed_predictions(epds: Sequence[dict], lens_in: Sequence[int], lens_pred: Sequence[int], astar: dict,
                        settings: dict) -> str:
    """When a long input predicts, and whether its late, failed or missed predictions bring EPDS towards A*."""
    fails = {n: _mean_of(epds, "failed_prediction_share", len_in=n) for n in lens_in}

    def share(n: int, key: str) -> float:
        made = sum(r.get("predictions") or 0 for r in epds if r["len_in"] == n)
        missed = sum(r.get("missed_predictions") or 0 for r in epds if r["len_in"] == n)
        count = sum(r.get(key) or 0 for r in epds if r["len_in"] == n)
        return count / (made + missed) if made + missed else math.nan

    text = (f"A prediction is made after {100 * settings['prediction_share']:g} % of a segment or, if later, as soon "
            "as the model's input window is full; a segment that lands first gets none (missed) and falls back to "
            "the landing report, as does one whose prediction fails. By input length, the share of segments "
            "predicted late, failed and missed: "
            + ", ".join(f"{_seconds(n)}: {100 * share(n, 'late_predictions'):.0f} % late, "
                        f"{100 * share(n, 'failed_predictions'):.0f} % failed, "
                        f"{100 * share(n, 'missed_predictions'):.0f} % missed" for n in lens_in) + ".")
    by_input = [_mean_of(epds, "delivery_s", len_in=n) for n in lens_in]
    by_prediction = [_mean_of(epds, "delivery_s", len_pred=n) for n in lens_pred]
    to_astar = [abs(astar["delivery_s"] - v) for v in (by_input[0], by_input[-1])]
    if fails[lens_in[-1]] > fails[lens_in[0]] and to_astar[1] < to_astar[0]:
        span_input, span_prediction = max(by_input) - min(by_input), max(by_prediction) - min(by_prediction)
        text += (f" With the longest input EPDS's delivery time is {to_astar[1]:.1f} s from A*'s on average, with "
                 f"the shortest {to_astar[0]:.1f} s: the failed predictions move it towards A*'s"
                 + (f", more than the prediction length moves it (the mean delivery time spans {span_input:.1f} s "
                    f"over the input lengths, {span_prediction:.1f} s over the prediction lengths)."
                    if span_input > span_prediction else "."))
    return text


def _prediction_error(epds: Sequence[dict], high_at_short: str) -> str:
    """How much the predictions that were made erred, beside the flight time they plan."""
    errors = [r["prediction_error_pct"] for r in epds if _finite(r["prediction_error_pct"])]
    if not errors:
        return ""
    recharge = statistics.fmean(r["recharge_error_s"] for r in epds if _finite(r["recharge_error_s"]))
    flight = statistics.fmean(r["flight_s"] for r in epds if _finite(r["flight_s"]))
    text = (f"Where predictions were made they erred by {statistics.fmean(errors):.1f} % of a segment's energy on "
            f"average, {recharge:.2f} s of recharge, beside {flight:.0f} s of flight a delivery")
    if recharge < SMALL_RECHARGE_ERROR * flight:
        text += f" (under {100 * SMALL_RECHARGE_ERROR:g} % of it): too little to move the schedule"
        if high_at_short == FAILS:
            text += ", so short lengths do not make the delivery time extremely high as in the paper"
    return text + "."


# -- 6 --------------------------------------------------------------------------------------

def _speed_recharge_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    grid = config["speed_recharge"]
    speeds, recharges = sorted(grid["speed_mps"]), sorted(grid["stop_recharge_s"])
    fixed_speed, fixed_recharge, corner = built["fixed_speed"], built["fixed_recharge"], built["corner"]
    paper = config["paper"]["long_distance_fast_recharge_reduction_pct"]
    lines = _figure(built, "speed_recharge", "Speed and recharging time", (
        f"EPDS, A* and Dijkstra on {grid['network']} with {grid['drones']} drones at every speed and full "
        "recharging time. EPDS's reduction of the average delivery time against A*, % (mean ± 95 %, paired "
        "by seed):"))

    def at(variant: str, speed: float, recharge: float) -> dict:
        return _find(rows, speed_mps=speed, stop_recharge_s=recharge, variant=variant)

    def speed_name(speed: float) -> str:
        return f"{100 * speed:g} cm/s"

    lines += _grid("speed \\ recharge per stop", speeds, recharges, speed_name, lambda r: f"{r:g} s",
                   lambda s, r: _col(at("epds", s, r), "reduction_vs_astar_pct"))
    slow, fast = (_mean_of(rows, "reduction_vs_astar_pct", variant="epds", speed_mps=s)
                  for s in (speeds[0], speeds[-1]))
    quick_charge, slow_charge = (_mean_of(rows, "reduction_vs_astar_pct", variant="epds", stop_recharge_s=r)
                                 for r in (recharges[0], recharges[-1]))
    epds, astar = at("epds", *corner), at("astar", *corner)
    cuts = {"along the speeds": ((speeds[0], fixed_recharge), (speeds[-1], fixed_recharge)),
            "along the recharging times": ((fixed_speed, recharges[0]), (fixed_speed, recharges[-1]))}
    along_speeds, along_recharges = cuts.values()
    claims = [
        Claim(f"Slower drones gain more (at a {fixed_recharge:g} s recharge per stop)",
              _reduction(f"the reduction at {speed_name(speeds[0])}", at("epds", *along_speeds[0])), ">",
              _reduction(f"that at {speed_name(speeds[-1])}", at("epds", *along_speeds[1]))),
        Claim(f"Faster recharging gains more (at {speed_name(fixed_speed)})",
              _reduction(f"the reduction with a {recharges[0]:g} s recharge per stop", at("epds", *along_recharges[0])),
              ">", _reduction(f"that with {recharges[-1]:g} s", at("epds", *along_recharges[1]))),
        *_gain_claims("At the slowest speed with the fastest recharge EPDS is below A*",
                      _reduction("EPDS's reduction against A* there", epds), paper)]
    lines += _compared(
        "EPDS is superior to A* for long-distance services (slow drones), and does better as recharging gets "
        f"faster; for long distances and fast recharging it is about {paper:g} % below A*.",
        [f"averaged over the recharging times, EPDS is {_pct(slow)} below A* at {speed_name(speeds[0])} and "
         f"{_pct(fast)} at {speed_name(speeds[-1])}; averaged over the speeds, {_pct(quick_charge)} with a "
         f"{recharges[0]:g} s recharge per stop and {_pct(slow_charge)} with {recharges[-1]:g} s. At the slowest speed "
         f"with the fastest recharge: EPDS {_col(epds, 'delivery_s')} s, A* {_col(astar, 'delivery_s')} s, a "
         f"reduction of {_col(epds, 'reduction_vs_astar_pct')} % (paper: about {paper:g} %)."], claims)

    def waits(points: tuple) -> list[list[float]]:
        return [[at(v, *point).get("ground_wait_s", math.nan) for point in points] for v in ("astar", "epds")]

    def waits_text(points: tuple) -> str:
        (a0, a1), (e0, e1) = waits(points)
        return f"A*'s drones wait {a0:.1f} s and {a1:.1f} s, EPDS's {e0:.1f} s and {e1:.1f} s"

    def trend(name: str, points: tuple, claim: Claim) -> str:
        """The reduction where A*'s drones wait longer on a cut, as far as the cut's claim settles it."""
        if claim.verdict == UNSETTLED:
            return f"{name} the reductions at the two ends are not told apart (above)"
        (first, second), _ = waits(points)
        larger = (claim.verdict == HOLDS) == (first > second)
        return f"{name} the reduction is {'larger' if larger else 'smaller'} where A*'s drones wait longer"

    trends = "; ".join(trend(name, points, claim) for (name, points), claim in zip(cuts.items(), claims))
    if trends.count("is larger") == len(cuts):
        trends = ("Along both the speeds and the recharging times the reduction is larger where A*'s drones wait "
                  "longer: it follows the waiting A* leaves")
    return lines + _why(
        "Without prediction, a drone waiting for a pad is cleared only when the drone ahead lands; EPDS clears it "
        "during the flight ahead, which gains only where the stay ahead is shorter than the waiting drone's own "
        "flight (it then removes the flight less that stay from the wait), and nothing where the stay is longer, "
        "as the landing report still comes early enough (experiment 8 takes this apart). On the ground, "
        f"at {speed_name(speeds[0])} and "
        f"{speed_name(speeds[-1])} (recharge per stop {fixed_recharge:g} s), {waits_text(along_speeds)}; with a "
        f"{recharges[0]:g} s and a {recharges[-1]:g} s recharge per stop at {speed_name(fixed_speed)}, "
        f"{waits_text(along_recharges)}. {trends[0].upper()}{trends[1:]}.",
        f"The paper does not state the number of drones or the network behind its {paper:g} %; here "
        f"{grid['drones']} drones share {grid['network']} (experiment 4 shows how the reduction changes with the "
        "number of drones).")


# -- 7 --------------------------------------------------------------------------------------

def _network_size_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    size = config["network_size"]
    nodes = sorted(size["nodes"])
    approaches = ("epds", "astar", "dijkstra", "bellman-ford")
    lines = _figure(built, "network_size", "Network size", (
        f"Fully connected networks of the first N nodes of cbd36, {size['drones']} drones. Average delivery "
        "time (s) and execution time (ms), mean ± 95 %:"))

    def at(n: int, approach: str) -> dict:
        return _find(rows, nodes=n, variant=approach)

    body = [[str(n), *[_col(at(n, a), "delivery_s") for a in approaches], _col(at(n, "epds"), "lower_bound_s"),
             _col(at(n, "epds"), "reduction_vs_astar_pct") + " %",
             *[_col(at(n, a), "execution_ms", 2) for a in approaches]] for n in nodes]
    lines += _table(("nodes", *[f"{LABELS[a]} delivery" for a in approaches], "lower bound", "EPDS vs A*",
                     *[f"{LABELS[a]} execution" for a in approaches]), body)
    first, last = at(nodes[0], "epds"), at(nodes[-1], "epds")
    astar_first, astar_last = at(nodes[0], "astar"), at(nodes[-1], "astar")
    faster = [n for n in nodes if at(n, "epds")["execution_ms"] < at(n, "astar")["execution_ms"]]
    grows = Claim("EPDS's gain in delivery time grows with the network",
                  _reduction(f"the reduction against A* on {nodes[-1]} nodes", last), ">",
                  _reduction(f"that on {nodes[0]}", first))
    claims = []
    for metric, key in (("delivery time", "headline"), ("execution time", "execution_headline")):
        claims += _gain_claims(f"EPDS's {metric} is lower than A*'s", _mean_reduction(built[key], "astar",
                                                                                      "network sizes"))
    claims += [grows, Claim(f"EPDS's execution time is lower than A*'s on the largest network ({nodes[-1]} nodes)",
                            Estimate.column("EPDS's", last, "execution_ms", "ms", 2), "<",
                            Estimate.column("A*'s", astar_last, "execution_ms", "ms", 2))]
    lines += _compared(
        "EPDS does better in both delivery and execution time on small and large networks, and its superiority "
        "becomes more evident as the network grows.",
        [f"EPDS is {_col(first, 'reduction_vs_astar_pct')} % below A* in delivery time on {nodes[0]} nodes and "
         f"{_col(last, 'reduction_vs_astar_pct')} % on {nodes[-1]}; its execution time is below A*'s on "
         f"{len(faster)} of {len(nodes)} network sizes."], claims)
    waits = (f"A*'s drones wait {astar_first['ground_wait_s']:.1f} s on the ground on {nodes[0]} nodes and "
             f"{astar_last['ground_wait_s']:.1f} s on {nodes[-1]}; EPDS's {first['ground_wait_s']:.1f} s and "
             f"{last['ground_wait_s']:.1f} s")
    if grows.verdict == HOLDS:
        why = f"The gain grows with the network ({waits})."
    elif astar_last["ground_wait_s"] < astar_first["ground_wait_s"]:
        why = (f"With {size['drones']} drones spread over more nodes, A*'s drones wait less on the larger network, so "
               f"less waiting is left for the predictions to remove ({waits}).")
    else:
        why = f"A*'s drones do not wait less on the larger network ({waits})."
    charging = statistics.fmean(r["charging_s"] for r in rows if _finite(r.get("charging_s")))
    if charging < 1.0:
        why += (" Every pair of nodes is joined directly, so the deliveries are direct flights (intermediate "
                f"charging {charging:.1f} s on average).")
    growth = {a: at(nodes[-1], a)["execution_ms"] / at(nodes[0], a)["execution_ms"] for a in approaches}
    expanded = built["expanded"]
    direct = expanded["astar"] < 2 and expanded["epds"] < 2
    return lines + _why(why, (
        f"From {nodes[0]} to {nodes[-1]} nodes the execution time grows "
        + ", ".join(f"×{growth[a]:.1f} ({LABELS[a]})" for a in approaches)
        + f"; the steepest is {LABELS[max(growth, key=growth.get)]}. A fully connected network of N nodes has "
        f"N(N−1) segments. On the largest network, A* and EPDS expand {expanded['astar']:.1f} and "
        f"{expanded['epds']:.1f} nodes a request on average"
        + (" (the direct segment is usually the fastest path, and their heuristics lead to it)" if direct else "")
        + f", Dijkstra {expanded['dijkstra']:.1f} (it settles every node reached sooner than the destination, each "
        "time scanning all its segments), and Bellman-Ford relaxes all the segments in each of its "
        f"{expanded['bellman-ford']:.1f} passes."))


# -- 8 --------------------------------------------------------------------------------------

REGIME_LABELS = {"astar": "A*", "epds": "EPDS heuristic"}
PAIR_LABELS = {
    ("epds/predicted", "astar/pad-free"): "EPDS (heuristic, predicted) against A* with the pad-free rule",
    ("epds/predicted", "astar/landing-report"): "EPDS (heuristic, predicted) against A* with the landing report",
    ("astar/predicted", "astar/landing-report"): "prediction alone: A* predicted against A* with the landing report",
    ("epds/landing-report", "astar/landing-report"): "paths alone: the EPDS heuristic against A*, both landing report",
    ("astar/oracle", "astar/landing-report"): "perfect information: A* oracle against A* with the landing report",
    ("astar/landing-report", "astar/pad-free"): "the landing report against the pad-free rule, both A*",
}


def _variant_label(variant: str) -> str:
    planner, regime = variant.split("/")
    return f"{REGIME_LABELS[planner]}, {regime}"


def _regimes_headline(built: dict, config: dict) -> list[str]:
    speed, recharge = built["corner"]
    body = [[PAIR_LABELS[pair], f"{_stat(built['overall'][f'{pair[0]} vs {pair[1]}'])} %",
             f"{_stat(built['at_corner'][f'{pair[0]} vs {pair[1]}'])} %"] for pair in PAIR_LABELS]
    return [("Experiment 8 takes the approaches apart by information regime (reduction of the average delivery "
             "time, %, paired by seed; per seed the mean over the points):"), "",
            *_table(("comparison", "every point", f"{100 * speed:g} cm/s, {recharge:g} s recharge per stop"), body),
            ""]


def _regimes_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, effects = built["rows"], built["effects"]
    paper, paper_long = (config["paper"]["delivery_reduction_pct"],
                         config["paper"]["long_distance_fast_recharge_reduction_pct"])
    lines = _figure(built, "regimes", "Information regimes", (
        "When a waiting drone learns how long the drone ahead will hold its pad: `pad-free` when that drone has "
        "recharged to 4.15 V and left (the paper's testbed), `landing-report` when it lands (the paper's "
        "reactive baseline), `predicted` from the Bi-LSTM's prediction during its flight (Algorithm 2), "
        "`oracle` exactly, when the plan is made. Each with A* and with the EPDS heuristic, on the same "
        "requests and replayed flights. Average delivery time, s (mean ± 95 % over seeds):"),
        data_note="; the effects below: `regime_effects.csv`")
    points = sorted({(r["network"], r["drones"], r["speed_mps"], r["stop_recharge_s"]) for r in rows},
                    key=lambda p: (p[0] != "cbd7", p[0], p[1], -p[2], -p[3]))

    def at(variant: str, point: tuple) -> dict:
        return _find(rows, network=point[0], drones=point[1], speed_mps=point[2], stop_recharge_s=point[3],
                     variant=variant)

    def effect(point: tuple) -> dict:
        return _find(effects, network=point[0], drones=point[1], speed_mps=point[2], stop_recharge_s=point[3])

    def point_cells(point: tuple) -> list[str]:
        return [point[0], str(point[1]), f"{100 * point[2]:g}", f"{point[3]:g}"]

    lines += _table(("network", "drones", "cm/s", "recharge (s)", *[_variant_label(v) for v in REGIME_VARIANTS]),
                    [[*point_cells(p), *[_col(at(v, p), "delivery_s") for v in REGIME_VARIANTS]] for p in points])

    def share(value: float) -> str:
        return "n/a" if not _finite(value) else f"{100 * value:.0f} %"

    lines += ["", ("Effects, % reduction of the average delivery time paired by seed: EPDS (heuristic with "
                   "prediction) against A* under each no-prediction regime; prediction alone (A*, predicted against "
                   "landing report); the EPDS heuristic's paths alone (against A*, landing report); and the share "
                   "of the oracle's gain over the landing report that prediction achieves, with each planner (a "
                   "ratio of two small differences where the oracle gains well under 1 %, so noise there):"), ""]
    lines += _table(("network", "drones", "cm/s", "recharge (s)", "EPDS vs A* pad-free", "EPDS vs A* landing report",
                     "prediction (A*)", "paths (landing report)", "oracle share (A*)", "oracle share (EPDS)"),
                    [[*point_cells(p), _col(effect(p), "epds_vs_astar_pad-free_pct"),
                      _col(effect(p), "epds_vs_astar_landing-report_pct"),
                      _col(effect(p), "prediction_astar_vs_landing-report_pct"),
                      _col(effect(p), "paths_landing-report_pct"),
                      share(effect(p).get("oracle_share_astar_vs_landing-report", math.nan)),
                      share(effect(p).get("oracle_share_epds_vs_landing-report", math.nan))] for p in points])
    overall, corner = built["overall"], built["at_corner"]
    speed, recharge = built["corner"]

    def over(pair: tuple, at_corner: bool = False) -> Estimate:
        stats = (corner if at_corner else overall)[f"{pair[0]} vs {pair[1]}"]
        where = f"at {100 * speed:g} cm/s and {recharge:g} s" if at_corner else "over every point"
        return Estimate.of(f"the reduction {where}", stats, "%")

    claims = [
        *_gain_claims("EPDS is below A* with the pad-free rule", over(("epds/predicted", "astar/pad-free")), paper),
        *_gain_claims("EPDS is below A* with the landing report", over(("epds/predicted", "astar/landing-report")),
                      paper),
        *_gain_claims(f"At {100 * speed:g} cm/s with a {recharge:g} s recharge per stop EPDS is below A* with the "
                      "landing report", over(("epds/predicted", "astar/landing-report"), True), paper_long),
        Claim("Prediction alone lowers the delivery time (A*, predicted against landing report)",
              over(("astar/predicted", "astar/landing-report")), ">", ZERO_PCT),
        Claim("The EPDS heuristic's paths alone lower the delivery time (against A*, landing report)",
              over(("epds/landing-report", "astar/landing-report")), ">", ZERO_PCT),
    ]
    worse = {pair: sum(e[f"worse_{pair[1]}_than_{pair[0]}"] for e in effects) for pair in
             (("pad-free", "landing-report"), ("landing-report", "oracle"), ("pad-free", "oracle"),
              ("landing-report", "predicted"))}
    runs = sum(e["runs_per_pair"] for e in effects)
    lines += _compared(
        f"EPDS reduces the average delivery time by about {paper:g} % against shortest-path planners, and by "
        f"about {paper_long:g} % for long-distance flights with fast recharging; the baselines learn of a free "
        "pad reactively (the paper does not separate the path from the timing, nor say which no-prediction "
        "rule its baselines follow beyond \"reactive\").",
        [f"over the {len(points)} points, EPDS is {over(('epds/predicted', 'astar/pad-free')).value} below A* with the "
         f"pad-free rule and {over(('epds/predicted', 'astar/landing-report')).value} below A* with the landing "
         f"report. Prediction alone gives {over(('astar/predicted', 'astar/landing-report')).value}, the EPDS "
         f"heuristic's paths alone {over(('epds/landing-report', 'astar/landing-report')).value}, perfect "
         f"information {over(('astar/oracle', 'astar/landing-report')).value}, and the landing report over the "
         f"pad-free rule {over(('astar/landing-report', 'astar/pad-free')).value}."], claims)
    by_operating_point = []
    for speed_mps, stop_s in sorted({(r["speed_mps"], r["stop_recharge_s"]) for r in rows}, reverse=True):
        oracle_gain = _mean_of(effects, "oracle_astar_vs_landing-report_pct", speed_mps=speed_mps,
                               stop_recharge_s=stop_s)
        report_gain = _mean_of(rows, "reduction_vs_astar/pad-free_pct", variant="astar/landing-report",
                               speed_mps=speed_mps, stop_recharge_s=stop_s)
        flight = _mean_of(rows, "flight_s", variant="astar/landing-report", speed_mps=speed_mps,
                          stop_recharge_s=stop_s)
        by_operating_point.append(f"at {100 * speed_mps:g} cm/s with {stop_s:g} s a stop (deliveries flying "
                                  f"{flight:.0f} s on average), the oracle gains {_pct(oracle_gain)} over the "
                                  f"landing report and the landing report {_pct(report_gain)} over the pad-free "
                                  "rule (A*, mean over the networks and drone counts)")
    return lines + _why(
        "A drone waiting for a pad gains from knowing the stay ahead early only where that stay is shorter than "
        "its own flight: the landing report comes one stay before the pad frees, and the waiting drone needs one "
        "flight to get there, so with stays longer than flights the landing report is as good as knowing "
        "everything, and what separates the regimes is the pad-free rule, which leaves each freed pad idle for "
        "one flight. The paper's testbed recharges about 7 s per second flown; its experiments' 150 s a stop "
        "against segments of 15-35 s at 6 cm/s is about that ratio on cbd7 (`epds simulate` prints it). "
        "Measured: " + "; ".join(by_operating_point) + ".",
        f"More information did worse in {worse[('pad-free', 'landing-report')]} of {runs} paired runs for the "
        f"landing report against the pad-free rule, {worse[('landing-report', 'oracle')]} for the oracle against "
        f"the landing report, {worse[('pad-free', 'oracle')]} for the oracle against the pad-free rule, and "
        f"{worse[('landing-report', 'predicted')]} for prediction against the landing report, where a wrong "
        "prediction costs time besides. Single drones can lose to more information even where the average does "
        "not, as FCFS is greedy: a drone that learns of a pad earlier is granted the pad that "
        "frees first, and the drone behind it gets a later one, or lands earlier elsewhere and asks earlier, which "
        "reorders the queue (tests/test_regimes.py holds such an instance on cbd7's two-pad N5 and checks that "
        "with the same pads granted in the same order more information is never worse).",
        f"Regimes in order of information: {', '.join(REGIME_ORDER)}.")


def _gap_section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, grid = built["rows"], config["gap"]
    lines = _figure(built, "gap", "Gap to the optimum", (
        "For the same requests, the paths of every planner, the same replayed flights and every stay known "
        "exactly, CP-SAT solves the joint take-off and pad schedule of least average delivery time (`epds "
        f"optimum`, free order, at most {grid['work_limit']:g} units of CP-SAT's deterministic work and "
        f"{grid['workers']} worker per instance, so that every instance repeats exactly). "
        "Each approach's average delivery time is divided by that schedule's, seed by seed (mean ± 95 % over "
        "seeds); `to bound` divides by the proven lower bound instead, which is what the ratio would be if the "
        "solver had closed its gap. Where every instance of a point is solved to proven optimality the two "
        "agree up to the rounding of the integer model."))
    points = sorted({(r["network"], r["drones"]) for r in rows}, key=lambda p: (p[0] != "cbd7", p[0], p[1]))
    body = []
    for network, drones in points:
        for r in (r for r in rows if (r["network"], r["drones"]) == (network, drones)):
            body.append([network, drones, r["approach"], _col(r, "ratio", 3), _col(r, "ratio_to_bound", 3),
                         f"{r['optimal']}/{r['seeds']}", _ci(r["median_solve_s"], None, 2, "s"),
                         r["below_bound"]])
    lines += _table(("network", "drones", "approach", "ratio to optimum", "to bound", "proven optimal",
                     "median solve", "runs below bound"), body)
    below = sum(r["below_bound"] for r in rows)
    unmatched = sum(r["unmatched_seeds"] for r in rows)
    solved = [r for r in rows if r["approach"] == rows[0]["approach"]]
    replayed, schedules = sum(r["replayed"] for r in solved), sum(r["solved"] for r in solved)
    lines += ["", (f"Runs below the proven bound: {below} (none may be). Seeds left out of a ratio because the "
                   f"approach and the optimum delivered different requests: {unmatched}. Schedules the delivery "
                   f"simulation flew exactly as solved (no hover, no failure, every take-off, landing and pad "
                   f"as scheduled): {replayed} of {schedules}."), ""]
    stand = []
    for network, drones in points:
        def ratio(name: str) -> str:
            return _col(_find(rows, network=network, drones=drones, approach=name), "ratio", 3)
        shares = [built["closed"][b].get((network, drones), math.nan) for b in ("astar/pad-free",
                                                                                 "astar/landing-report")]
        stand.append([network, drones, ratio("astar/pad-free"), ratio("astar/landing-report"),
                      ratio("epds/predicted"), ratio("astar/oracle"),
                      *("n/a" if not _finite(v) else f"{100 * v:.0f} %" for v in shares)])
    lines += ["Where EPDS stands between the no-prediction approaches and the optimum (ratios to the optimum; "
              "`closed`: the share of the baseline's excess over the optimum that EPDS removes, negative where "
              "EPDS is farther from the optimum than the baseline, n/a where the baseline is within 1 % of it):",
              "",
              *_table(("network", "drones", "A*, pad-free", "A*, landing report", "EPDS (predicted)", "A*, oracle",
                       "closed vs pad-free", "closed vs landing report"), stand)]
    closer = {b: Estimate.of(f"the mean over the points of A*'s ratio ({b.split('/')[1]}) less EPDS's",
                             built["closer"][b], "", 3) for b in ("astar/pad-free", "astar/landing-report")}
    claims = [Claim("No approach delivers below the optimum's proven lower bound",
                    Estimate.exact("the number of runs below it", below), "=", Estimate.exact("", 0)),
              Claim("EPDS is closer to the optimum than A* with the pad-free rule", closer["astar/pad-free"], ">",
                    Estimate.exact("", 0.0)),
              Claim("EPDS is closer to the optimum than A* with the landing report", closer["astar/landing-report"],
                    ">", Estimate.exact("", 0.0))]
    oracle = [_find(rows, network=n, drones=d, approach="astar/oracle") for n, d in points]
    worst = max((r for r in oracle if r), key=lambda r: r.get("ratio", 0.0), default={})
    lines += _compared(
        "The paper compares EPDS with Dijkstra and A* only and gives no optimum: it does not say how far any of "
        "them is from the best schedule of its requests.",
        [f"over the {len(points)} points, EPDS's ratio to the optimum is "
         f"{closer['astar/pad-free'].value} below A*'s with the pad-free rule and "
         f"{closer['astar/landing-report'].value} below A*'s with the landing report; "
         f"{sum(r['optimal'] for r in rows if r['approach'] == 'astar/oracle')} of "
         f"{sum(r['seeds'] for r in rows if r['approach'] == 'astar/oracle')} instances were solved to proven "
         "optimality."], claims)
    return lines + _why(
        "The optimum knows every flight and stay before anything flies, chooses among every planner's paths, and "
        "may hold a drone back or let a later one go first; the approaches keep first come, first served at "
        "every pad. So even with every stay known (`oracle`) an approach stays above it: "
        f"A* with the oracle is at {_col(worst, 'ratio', 3)} of the optimum at {worst.get('network', 'n/a')} "
        f"with {worst.get('drones', 'n/a')} drones, its widest point. What is left between the oracle and the "
        "optimum is the cost of the FCFS order and of the paths, not of the information. The paths matter "
        "most where few drones compete: with every stay known, the EPDS heuristic's paths are at "
        + "; ".join(f"{_col(_find(rows, network=n, drones=d, approach='epds/oracle'), 'ratio', 3)} against A*'s "
                    f"{_col(_find(rows, network=n, drones=d, approach='astar/oracle'), 'ratio', 3)} ({n}, {d} drones)"
                    for n, d in points[:2]) + ".",
        "Where the solver reached its limit the schedule found is the best known, not a proven optimum; "
        "the true ratio then lies between the ratio to the schedule found and the ratio to the bound.")

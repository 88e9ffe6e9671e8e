"""The experiments' figures: labelled axes with units, 95 % bands over seeds, lower bounds.

Each function takes the rows an experiment writes to its data file, so a figure shows
exactly the numbers beside it. Figures are written atomically as PNG (Agg backend).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from epds.core.figures import save_figure

STYLE = {
    "epds": {"color": "tab:green", "label": "EPDS (Bi-LSTM predictions)", "linestyle": "-", "marker": "o"},
    "epds[segment-mean]": {"color": "tab:olive", "label": "EPDS (segment-mean predictions)", "linestyle": ":",
                          "marker": "^"},
    "epds[recorded]": {"color": "tab:cyan", "label": "EPDS (recorded energies, ideal)", "linestyle": ":",
                      "marker": "v"},
    "astar": {"color": "tab:blue", "label": "A*", "linestyle": "-", "marker": "s"},
    "dijkstra": {"color": "tab:orange", "label": "Dijkstra", "linestyle": "--", "marker": "x"},
    "bellman-ford": {"color": "tab:red", "label": "Bellman-Ford", "linestyle": "-.", "marker": "d"},
}
COMPARED_STYLES = ("epds", "astar", "dijkstra")
BOUND = {"color": "black", "linestyle": ":", "label": "no-congestion lower bound"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    save_figure(fig, path, dpi=120, tight=True)
    _pyplot().close(fig)
    return Path(path)


def _series(rows: Sequence[dict], x: str, column: str, **match) -> tuple[np.ndarray, ...]:
    chosen = sorted((r for r in rows if all(r.get(k) == v for k, v in match.items())), key=lambda r: r[x])
    xs = np.array([r[x] for r in chosen], dtype=float)
    mean = np.array([r[column] for r in chosen], dtype=float)
    low = np.array([r.get(f"{column}_low", math.nan) for r in chosen], dtype=float)
    high = np.array([r.get(f"{column}_high", math.nan) for r in chosen], dtype=float)
    return xs, mean, low, high


def _line(ax, xs, mean, low, high, *, scale: float = 1.0, color: str, label: str, linestyle: str = "-",
          marker: str | None = "o") -> None:
    ok = np.isfinite(mean)
    ax.plot(xs[ok] * scale, mean[ok], color=color, linestyle=linestyle, marker=marker, label=label, markersize=4)
    band = ok & np.isfinite(low) & np.isfinite(high)
    if band.any():
        ax.fill_between(xs[band] * scale, low[band], high[band], color=color, alpha=0.18, linewidth=0)


def _variant_lines(ax, rows, x: str, variants: Sequence[str], column: str = "delivery_s", scale: float = 1.0,
                   **match) -> None:
    for variant in variants:
        xs, mean, low, high = _series(rows, x, column, variant=variant, **match)
        if len(xs):
            _line(ax, xs, mean, low, high, scale=scale, **STYLE[variant])


def _bound(ax, rows, x: str, scale: float = 1.0, **match) -> None:
    xs, mean, low, high = _series(rows, x, "lower_bound_s", variant="astar", **match)
    if len(xs):
        _line(ax, xs, mean, low, high, scale=scale, marker=None, **BOUND)


def _finish(ax, xlabel: str, ylabel: str, title: str) -> None:
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)


def rmse_table(rows: Sequence[dict], path: Path) -> Path:
    """Experiment 1: RMSE per model and baseline, 95 % interval as error bars."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    names = [r["predictor"] for r in rows]
    mean = np.array([r["rmse_mv"] for r in rows])
    err = np.array([r["rmse_mv_ci95"] for r in rows])
    colours = ["tab:green" if r["paper_rmse"] is not None else "tab:gray" for r in rows]
    ax.bar(range(len(rows)), mean, yerr=np.nan_to_num(err), color=colours, capsize=4)
    for i, (m, e) in enumerate(zip(mean, err)):
        ax.text(i, m + (0 if math.isnan(e) else e), f"{m:.2f}", ha="center", va="bottom", fontsize=8)
    ax.set_xticks(range(len(rows)), names, rotation=20)
    ax.set_yscale("log")
    _finish(ax, "predictor (green: the paper's models, grey: baselines)", "vbat RMSE on held-out flights (mV)",
            f"Model and feature selection: mean and 95 % interval over {rows[0]['seeds']} seeds")
    return _save(fig, path)


def length_rmse(rows: Sequence[dict], ci_len_pred: Sequence[int], path: Path) -> Path:
    """Experiment 2: heatmap of Bi-LSTM RMSE, and 95 % bands over input length."""
    plt = _pyplot()
    lens_in = sorted({r["len_in"] for r in rows})
    lens_pred = sorted({r["len_pred"] for r in rows})
    grid = np.full((len(lens_in), len(lens_pred)), np.nan)
    half = grid.copy()
    for r in rows:
        i, j = lens_in.index(r["len_in"]), lens_pred.index(r["len_pred"])
        grid[i, j], half[i, j] = r["bilstm_rmse_mv"], r["bilstm_rmse_mv_ci95"]
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 5))
    image = left.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(image, ax=left, label="vbat RMSE (mV)")
    left.set_xticks(range(len(lens_pred)), [f"{n / 10:g}" for n in lens_pred])
    left.set_yticks(range(len(lens_in)), [f"{n / 10:g}" for n in lens_in])
    for i in range(len(lens_in)):
        for j in range(len(lens_pred)):
            text = "n/a" if not np.isfinite(grid[i, j]) else f"{grid[i, j]:.2f}\n±{half[i, j]:.2f}"
            light = np.isfinite(grid[i, j]) and grid[i, j] < np.nanmean(grid)
            left.text(j, i, text, ha="center", va="center", fontsize=7, color="white" if light else "black")
    left.set_xlabel("prediction length (s; samples of 100 ms / 10)")
    left.set_ylabel("input length (s)")
    left.set_title("Bi-LSTM on vbat: RMSE mean ± 95 % half-width over seeds", fontsize=10)
    colours = ("tab:blue", "tab:red", "tab:green", "tab:purple")
    for k, len_pred in enumerate(ci_len_pred):
        colour = colours[k % len(colours)]
        xs, mean, low, high = _series(rows, "len_in", "bilstm_rmse_mv", len_pred=len_pred)
        _line(right, xs, mean, low, high, scale=0.1, color=colour, label=f"Bi-LSTM, prediction {len_pred / 10:g} s")
        xs, mean, low, high = _series(rows, "len_in", "physics_rmse_mv", len_pred=len_pred)
        _line(right, xs, mean, low, high, scale=0.1, color=colour, linestyle="--", marker=None,
              label=f"physics baseline, prediction {len_pred / 10:g} s")
    _finish(right, "input length (s)", "vbat RMSE (mV)", "95 % confidence bands by prediction length")
    return _save(fig, path)


def execution_time(rows: Sequence[dict], networks: Sequence[str], path: Path) -> Path:
    """Experiment 3: execution time against the number of drones, one panel per network."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(networks), figsize=(6.5 * len(networks), 4.5), squeeze=False)
    for ax, name in zip(axes[0], networks):
        for approach in ("bellman-ford", "dijkstra", "astar", "epds"):
            xs, mean, low, high = _series(rows, "drones", "execution_ms", network=name, approach=approach)
            _line(ax, xs, mean, low, high, **STYLE[approach])
        xs, mean, low, high = _series(rows, "drones", "total_ms", network=name, approach="epds")
        _line(ax, xs, mean, low, high, color="tab:green", linestyle=":", marker=None,
              label="EPDS with its rescheduling in flight and Bi-LSTM inference")
        ax.set_yscale("log")
        _finish(ax, "number of drones (one request each)", "execution time (ms), log scale",
                f"{name}: paths + initial FCFS plan, mean and 95 % band over seeds")
    return _save(fig, path)


def delivery_time(rows: Sequence[dict], networks: Sequence[str], path: Path) -> Path:
    """Experiment 4: average delivery time against the number of drones, per network."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(networks), figsize=(6.5 * len(networks), 4.5), squeeze=False)
    for ax, name in zip(axes[0], networks):
        _variant_lines(ax, rows, "drones", ("epds", "epds[segment-mean]", "epds[recorded]", "astar", "dijkstra"),
                       network=name)
        _bound(ax, rows, "drones", network=name)
        _finish(ax, "number of drones (one request each)", "average delivery time (s)",
                f"{name}: mean and 95 % band over seeds")
    return _save(fig, path)


def length_delivery(rows: Sequence[dict], path: Path) -> Path:
    """Experiment 5: EPDS's delivery time by prediction length, one curve per input length."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8.5, 5))
    lens_in = sorted({r["len_in"] for r in rows})
    cmap = plt.get_cmap("viridis")
    for k, len_in in enumerate(lens_in):
        xs, mean, low, high = _series(rows, "len_pred", "delivery_s", variant="epds", len_in=len_in)
        _line(ax, xs, mean, low, high, scale=0.1, color=cmap(k / max(len(lens_in) - 1, 1)),
              label=f"EPDS, input {len_in / 10:g} s")
    astar = [r for r in rows if r["variant"] == "astar"]
    if astar:
        first = astar[0]
        span = [min(r["len_pred"] for r in rows) / 10, max(r["len_pred"] for r in rows) / 10]
        ax.plot(span, [first["delivery_s"]] * 2, color="tab:blue", label="A* (no prediction)")
        ax.fill_between(span, [first["delivery_s_low"]] * 2, [first["delivery_s_high"]] * 2, color="tab:blue",
                        alpha=0.15, linewidth=0)
        ax.plot(span, [first["lower_bound_s"]] * 2, **BOUND)
    _finish(ax, "prediction length (s)", "average delivery time (s)",
            "Sequence length and delivery time: mean and 95 % band over seeds")
    return _save(fig, path)


def speed_recharge(rows: Sequence[dict], fixed_speed: float, fixed_recharge: float, path: Path) -> Path:
    """Experiment 6: delivery time against speed and recharge time, and EPDS's reduction."""
    plt = _pyplot()
    fig, (by_speed, by_recharge, gain) = plt.subplots(1, 3, figsize=(18, 4.8))
    for ax, x, scale, match, xlabel, title in (
            (by_speed, "speed_mps", 100.0, {"stop_recharge_s": fixed_recharge}, "drone speed (cm/s)",
             f"recharge per stop {fixed_recharge:g} s"),
            (by_recharge, "stop_recharge_s", 1.0, {"speed_mps": fixed_speed}, "recharge per stop (s)",
             f"speed {100 * fixed_speed:g} cm/s")):
        _variant_lines(ax, rows, x, COMPARED_STYLES, scale=scale, **match)
        _bound(ax, rows, x, scale=scale, **match)
        _finish(ax, xlabel, "average delivery time (s)", f"{title}: mean and 95 % band over seeds")
    recharges = sorted({r["stop_recharge_s"] for r in rows})
    cmap = plt.get_cmap("plasma")
    for k, recharge in enumerate(recharges):
        xs, mean, low, high = _series(rows, "speed_mps", "reduction_vs_astar_pct", variant="epds",
                                      stop_recharge_s=recharge)
        _line(gain, xs, mean, low, high, scale=100.0, color=cmap(k / max(len(recharges), 1)),
              label=f"recharge per stop {recharge:g} s")
    gain.axhline(0.0, color="black", linewidth=0.8)
    _finish(gain, "drone speed (cm/s)", "EPDS's reduction of delivery time vs A* (%)",
            "paired by seed: mean and 95 % band")
    return _save(fig, path)


def network_size(delivery_rows: Sequence[dict], execution_rows: Sequence[dict], path: Path) -> Path:
    """Experiment 7: execution and delivery time against the size of a fully connected network."""
    plt = _pyplot()
    fig, (exe, dt) = plt.subplots(1, 2, figsize=(13, 4.8))
    for approach in ("bellman-ford", "dijkstra", "astar", "epds"):
        xs, mean, low, high = _series(execution_rows, "nodes", "execution_ms", approach=approach)
        _line(exe, xs, mean, low, high, **STYLE[approach])
    exe.set_yscale("log")
    _finish(exe, "nodes (fully connected)", "execution time (ms), log scale", "paths + initial FCFS plan")
    _variant_lines(dt, delivery_rows, "nodes", ("epds", "astar", "dijkstra", "bellman-ford"))
    _bound(dt, delivery_rows, "nodes")
    _finish(dt, "nodes (fully connected)", "average delivery time (s)", "mean and 95 % band over seeds")
    return _save(fig, path)


REGIME_COLORS = {"pad-free": "tab:red", "landing-report": "tab:blue", "predicted": "tab:green", "oracle": "black"}
PLANNER_LINES = {"astar": ("-", "s", "A*"), "epds": ("--", "o", "EPDS heuristic")}


def regimes(rows: Sequence[dict], path: Path) -> Path:
    """Experiment 8: delivery time against the number of drones under each information
    regime, A* solid and the EPDS heuristic dashed; one panel per network, speed and recharge."""
    plt = _pyplot()
    panels = sorted({(r["network"], r["speed_mps"], r["stop_recharge_s"]) for r in rows},
                    key=lambda p: (p[0] != "cbd7", p[0], -p[1], -p[2]))
    columns = max(1, len({p[1:] for p in panels}))
    lines = math.ceil(len(panels) / columns)
    fig, axes = plt.subplots(lines, columns, figsize=(5.2 * columns, 4.6 * lines), squeeze=False)
    for ax, (network, speed, recharge) in zip(axes.flat, panels):
        for variant in dict.fromkeys(r["variant"] for r in rows):
            planner, regime = variant.split("/")
            linestyle, marker, name = PLANNER_LINES[planner]
            xs, mean, low, high = _series(rows, "drones", "delivery_s", variant=variant, network=network,
                                          speed_mps=speed, stop_recharge_s=recharge)
            _line(ax, xs, mean, low, high, color=REGIME_COLORS[regime], linestyle=linestyle, marker=marker,
                  label=f"{name}, {regime}")
        _finish(ax, "number of drones (one request each)", "average delivery time (s)",
                f"{network}, {100 * speed:g} cm/s, {recharge:g} s recharge per stop")
    for ax in list(axes.flat)[1:len(panels)]:
        ax.get_legend().remove()
    for ax in list(axes.flat)[len(panels):]:
        ax.set_visible(False)
    fig.subplots_adjust(hspace=0.35)
    return _save(fig, path)

"""Experiment 2: the Bi-LSTM's RMSE over input and prediction lengths."""

from __future__ import annotations

import statistics

from epds.experiments.claims import Claim, Estimate, finite
from epds.experiments.report.markdown import column_cell, find_row, grid_table, seconds
from epds.experiments.report.section import against_paper, figure_lines, reasons

TITLE = "2. RMSE over input and prediction lengths"


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, steps = built["rows"], built["steps"]
    sweep = config["length_sweep"]
    lens_in, lens_pred = sorted(sweep["len_in"]), sorted(sweep["len_pred"])
    lines = figure_lines(built, "length_rmse", "RMSE over sequence lengths", (
        f"One Bi-LSTM on vbat a (input length, prediction length, seed), at most {sweep['epochs']} epochs, "
        "scored on its seed's test flights beside the physics baseline on the same windows. Bi-LSTM RMSE "
        "in mV, mean ± 95 % half-width (rows: input length, columns: prediction length, seconds):"))
    lines += grid_table("input \\ prediction", lens_in, lens_pred, seconds, seconds,
                        lambda i, p: column_cell(find_row(rows, len_in=i, len_pred=p), "bilstm_rmse_mv", 2))
    short, long_ = min(sweep["ci_len_pred"]), max(sweep["ci_len_pred"])
    paper_ci = config["paper"]["ci_prediction_s"]
    ours = []
    for len_pred in (short, long_):
        cells = [find_row(rows, len_in=n, len_pred=len_pred) for n in lens_in]
        series = [c.get("bilstm_rmse_mv") for c in cells]
        if len(series) < 2 or not all(finite(v) for v in series):
            continue
        halves = [c["bilstm_rmse_mv_ci95"] for c in cells if finite(c["bilstm_rmse_mv_ci95"])]
        change = statistics.fmean(abs(b - a) for a, b in zip(series, series[1:]))
        ours.append(f"at a {seconds(len_pred)} prediction the RMSE is {series[0]:.2f} mV with a "
                    f"{seconds(lens_in[0])} input, lowest ({min(series):.2f} mV) with "
                    f"{seconds(lens_in[series.index(min(series))])} and {series[-1]:.2f} mV with "
                    f"{seconds(lens_in[-1])}; it changes by {change:.2f} mV on average from one input length to "
                    "the next" + (f", within intervals of ±{statistics.fmean(halves):.2f} mV" if halves else ""))
    claims = []
    if len(lens_in) > 1:
        if short != long_:
            claims.append(Claim("At a short prediction the RMSE fluctuates more over the input lengths than at a "
                                "long one",
                                Estimate.of(f"the mean change per seed at {seconds(short)}", steps[short], "mV", 2),
                                ">", Estimate.of(f"that at {seconds(long_)}", steps[long_], "mV", 2)))
        rmse_at = {n: Estimate.column(f"the RMSE with a {seconds(n)} input", find_row(rows, len_in=n, len_pred=long_),
                                      "bilstm_rmse_mv", "mV", 2) for n in (lens_in[0], lens_in[-1])}
        claims.append(Claim(f"A shorter input is preferred for a longer prediction ({seconds(long_)})",
                            rmse_at[lens_in[0]], "<", rmse_at[lens_in[-1]]))
    ratios = [r for r in rows if finite(r["ratio_to_physics"])]
    better = sum(r["ratio_to_physics"] < 1 for r in ratios)
    lines += against_paper(
        f"at a short prediction ({paper_ci[0]:g} s) the RMSE fluctuates substantially and becomes smoother as the "
        "input length increases; for longer predictions it drops rapidly for the smaller input lengths and then "
        f"stabilises; a shorter input is preferred for a longer prediction. Its bands are drawn for "
        f"{' s and '.join(f'{v:g}' for v in paper_ci)} s predictions.",
        ["; ".join(ours) + ".", "", f"The Bi-LSTM is below the physics baseline in {better} of {len(ratios)} cells "
         "(ratio of RMSEs on the same windows, in the data file)."], claims)
    return lines + reasons(
        "Each cell is scored on the windows that start once its input fits in a segment, so a longer input leaves "
        "out more of each segment's start (the take-off and climb): comparisons across input lengths score "
        "different windows, while the ratio to the physics baseline compares on the same windows. The sweep's "
        f"models are the lightest of the run (at most {sweep['epochs']} epochs of at most "
        f"{sweep['max_train_windows']} windows, to fit {len(lens_in) * len(lens_pred) * config['run']['seeds']} "
        "of them in the time budget).",
        (f"The paper's {paper_ci[-1]:g} s band lies outside its own table's prediction range; the longest "
         f"prediction here is {seconds(max(lens_pred))}.") if paper_ci[-1] * 10 > max(lens_pred) else "")

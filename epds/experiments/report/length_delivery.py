"""Experiment 5: EPDS's delivery time with the model of each input and prediction length."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence

from epds.experiments.claims import FAILS, Claim, Estimate, finite
from epds.experiments.report.markdown import column_cell, find_row, grid_table, seconds
from epds.experiments.report.section import against_paper, figure_lines, mean_of, reasons

TITLE = "5. Input and prediction length against average delivery time"
SMALL_RECHARGE_ERROR = 0.01
"""A recharge error under this share of the flight time is too small to move the schedule."""
PAPER_GOOD_INPUTS = (25, 75)
PAPER_LONG_PREDICTION = 100
"""The paper: inputs of 2.5-7.5 s do well for long predictions (10-15 s), in samples of 100 ms."""
SAME_DELIVERY_S = 0.5
"""Cells whose delivery times all lie within this many seconds give EPDS the same delivery time."""


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows = built["rows"]
    sweep = config["length_sweep"]
    lens_in, lens_pred = sorted(sweep["len_in"]), sorted(sweep["len_pred"])
    astar = find_row(rows, variant="astar")
    lines = figure_lines(built, "length_delivery", "Sequence length and delivery time", (
        f"EPDS on {sweep['network']} with {sweep['drones']} drones, predicting with the Bi-LSTM of each "
        "(input, prediction) cell of experiment 2 (the same units). Average delivery time, s (mean ± 95 %), "
        "and in brackets the predictions over the seeds: made / of them late (waiting for a full input window) / "
        "failed / missed (the segment landed before its window was full):"))

    def cell(len_in: int, len_pred: int) -> str:
        row = find_row(rows, len_in=len_in, len_pred=len_pred, variant="epds")
        if not row:
            return "n/a"
        counts = "/".join(str(int(row.get(k) or 0)) for k in ("predictions", "late_predictions",
                                                               "failed_predictions", "missed_predictions"))
        return f"{column_cell(row, 'delivery_s')} ({counts})"

    lines += grid_table("input \\ prediction", lens_in, lens_pred, seconds, seconds, cell)
    if astar:
        lines += ["", (f"A* on the same requests: {column_cell(astar, 'delivery_s')} s; no-congestion lower "
                       f"bound {column_cell(astar, 'lower_bound_s')} s.")]
    paper = ("the average delivery time becomes extremely high when the input and prediction lengths are short "
             "(prediction uncertainty grows along the chained predictions); all curves stabilise as the prediction "
             "length increases; inputs of 2.5-7.5 s do well for long predictions (10-15 s).")
    epds = [r for r in rows if r["variant"] == "epds" and finite(r["delivery_s"])]
    if not (epds and astar):
        return lines + against_paper(paper, ["no delivery time was measured."], []) + reasons("Nothing to compare.")
    worst, best = max(epds, key=lambda r: r["delivery_s"]), min(epds, key=lambda r: r["delivery_s"])
    shortest = find_row(rows, len_in=lens_in[0], len_pred=lens_pred[0], variant="epds")
    claims = _length_delivery_claims(epds, shortest, astar)
    lines += against_paper(paper, [
        f"the shortest cell (input {seconds(lens_in[0])}, prediction {seconds(lens_pred[0])}) gives "
        f"{column_cell(shortest, 'delivery_s')} s; the best cell {best['delivery_s']:.1f} s (input "
        f"{seconds(best['len_in'])}, prediction {seconds(best['len_pred'])}), the worst "
        f"{worst['delivery_s']:.1f} s (input {seconds(worst['len_in'])}, prediction {seconds(worst['len_pred'])}), "
        f"against A*'s {astar['delivery_s']:.1f} s."], claims)
    spread = worst["delivery_s"] - best["delivery_s"]
    same = (f"Every cell gives EPDS's delivery time within {spread:.2f} s: at a {settings['stop_recharge_s']:g} s "
            "recharge per stop every stay is longer than the flights, so the landing report reaches each waiting "
            "drone before its take-off and a prediction, good or bad, never moves one (experiment 8 takes this "
            "apart)." if spread < SAME_DELIVERY_S and settings.get("stop_recharge_s") else "")
    return lines + reasons(_failed_predictions(epds, lens_in, lens_pred, astar, settings),
                        _prediction_error(epds, high_at_short=claims[0].verdict if claims else ""), same)


def _length_delivery_claims(epds: Sequence[dict], shortest: dict, astar: dict) -> list[Claim]:
    """Short lengths against the best other cell; the paper's good inputs against A* at a long prediction."""
    others = [r for r in epds if r is not shortest]
    if not (shortest and others):
        return []
    best = min(others, key=lambda r: r["delivery_s"])
    claims = [Claim("Short input and prediction lengths make the delivery time high",
                    Estimate.column("EPDS's delivery time in the shortest cell", shortest, "delivery_s", "s"), ">",
                    Estimate.column(f"that in the best other cell (input {seconds(best['len_in'])}, prediction "
                                    f"{seconds(best['len_pred'])})", best, "delivery_s", "s"))]
    longest = max(r["len_pred"] for r in epds)
    if longest >= PAPER_LONG_PREDICTION:
        claims += [Claim(f"A {seconds(r['len_in'])} input does well for a long prediction ({seconds(longest)}), "
                         "better than no prediction",
                         Estimate.column("EPDS's delivery time", r, "delivery_s", "s"), "<",
                         Estimate.column("A*'s", astar, "delivery_s", "s"))
                   for r in epds if r["len_pred"] == longest
                   and PAPER_GOOD_INPUTS[0] <= r["len_in"] <= PAPER_GOOD_INPUTS[1]]
    return claims


def _failed_predictions(epds: Sequence[dict], lens_in: Sequence[int], lens_pred: Sequence[int], astar: dict,
                        settings: dict) -> str:
    """When a long input predicts, and whether its late, failed or missed predictions bring EPDS towards A*."""
    fails = {n: mean_of(epds, "failed_prediction_share", len_in=n) for n in lens_in}

    def share(n: int, key: str) -> float:
        made = sum(r.get("predictions") or 0 for r in epds if r["len_in"] == n)
        missed = sum(r.get("missed_predictions") or 0 for r in epds if r["len_in"] == n)
        count = sum(r.get(key) or 0 for r in epds if r["len_in"] == n)
        return count / (made + missed) if made + missed else math.nan

    text = (f"A prediction is made after {100 * settings['prediction_share']:g} % of a segment or, if later, as soon "
            "as the model's input window is full; a segment that lands first gets none (missed) and falls back to "
            "the landing report, as does one whose prediction fails. By input length, the share of segments "
            "predicted late, failed and missed: "
            + ", ".join(f"{seconds(n)}: {100 * share(n, 'late_predictions'):.0f} % late, "
                        f"{100 * share(n, 'failed_predictions'):.0f} % failed, "
                        f"{100 * share(n, 'missed_predictions'):.0f} % missed" for n in lens_in) + ".")
    by_input = [mean_of(epds, "delivery_s", len_in=n) for n in lens_in]
    by_prediction = [mean_of(epds, "delivery_s", len_pred=n) for n in lens_pred]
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
    errors = [r["prediction_error_pct"] for r in epds if finite(r["prediction_error_pct"])]
    if not errors:
        return ""
    recharge = statistics.fmean(r["recharge_error_s"] for r in epds if finite(r["recharge_error_s"]))
    flight = statistics.fmean(r["flight_s"] for r in epds if finite(r["flight_s"]))
    text = (f"Where predictions were made they erred by {statistics.fmean(errors):.1f} % of a segment's energy on "
            f"average, {recharge:.2f} s of recharge, beside {flight:.0f} s of flight a delivery")
    if recharge < SMALL_RECHARGE_ERROR * flight:
        text += f" (under {100 * SMALL_RECHARGE_ERROR:g} % of it): too little to move the schedule"
        if high_at_short == FAILS:
            text += ", so short lengths do not make the delivery time extremely high as in the paper"
    return text + "."

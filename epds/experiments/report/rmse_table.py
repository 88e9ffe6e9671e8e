"""Experiment 1: the RMSE of each model and feature selection against the paper's table."""

from __future__ import annotations

from epds.experiments.claims import Claim, Estimate
from epds.experiments.report.markdown import column_cell, seconds, table
from epds.experiments.report.section import against_paper, figure_lines, reasons

TITLE = "1. RMSE by model and feature selection"
RMSE_CLAIMS = (("The Bi-LSTM is better than the vanilla RNN (on vbat)", "bilstm-vbat", "rnn-vbat"),
               ("vbat alone is better than all features", "bilstm-vbat", "bilstm-all"),
               ("PCA is better than all features", "bilstm-pca", "bilstm-all"))
"""The paper's model table as claims: (claim, predictor with the lower RMSE, the other)."""


def section(config: dict, built: dict, settings: dict) -> list[str]:
    rows, wins = built["rows"], built["wins"]
    t = config["rmse_table"]
    lines = figure_lines(built, "rmse_table", "RMSE by model", (
        "Each seed splits the flights into training, validation and test flights and draws the initial "
        f"weights; input {t['len_in']} samples ({seconds(t['len_in'])}), prediction {t['len_pred']} samples "
        f"({seconds(t['len_pred'])}), at most {t['epochs']} epochs; every predictor is scored on the same "
        "windows of the test flights (RMSE of vbat)."))
    body = [[r["predictor"], column_cell(r, "rmse_mv", 2), column_cell(r, "ratio_to_physics", 2),
             "" if r["paper_rmse"] is None else f"{r['paper_rmse']:.4f}"] for r in rows]
    lines += table(("predictor", "RMSE (mV)", "RMSE / physics baseline", "paper RMSE (no unit given)"), body)
    models = [r for r in rows if r["paper_rmse"] is not None]
    ours = [r["predictor"] for r in sorted(models, key=lambda r: r["rmse_mv"])]
    paper = [r["predictor"] for r in sorted(models, key=lambda r: r["paper_rmse"])]
    rmse = {r["predictor"]: Estimate.column(f"{r['predictor']}'s RMSE", r, "rmse_mv", "mV", 2) for r in models}
    claims = [Claim(text, rmse[a], "<", rmse[b]) for text, a, b in RMSE_CLAIMS if a in rmse and b in rmse]
    won = [f"- {pair.split(' < ')[0]} has the lower RMSE than {pair.split(' < ')[1]} in {w} of {n} seeds."
           for pair, (w, n) in wins.items() if not pair.endswith("< physics")]
    lines += against_paper(f"{', '.join(paper)} from best to worst (Bi-LSTM better than the vanilla RNN; vbat alone "
                       "better than all features; PCA slightly better than all features).",
                       [f"{', '.join(ours)} from best to worst (by mean RMSE).", *won], claims)
    physics_wins = [(p.split(" < ")[0], w) for p, w in wins.items() if p.endswith("< physics")]
    beaten = [f"{name} in {w} of {n} seeds" for name, (w, n) in physics_wins]
    rarely = sum(w for _, (w, _) in physics_wins) < sum(n for _, (_, n) in physics_wins) / 2
    paper_values = [r["paper_rmse"] for r in models]
    return lines + reasons(
        f"The paper's RMSEs ({min(paper_values):.3f}-{max(paper_values):.3f}) carry no unit; ours are millivolts "
        "of a simulated Crazyflie 2.1 cell, whose vbat is smooth and read in ADC steps of about 5 mV (the models "
        f"here err by {min(r['rmse_mv'] for r in models):.2f} to {max(r['rmse_mv'] for r in models):.2f} mV), "
        "so the absolute values cannot be compared.",
        "A physics baseline the paper does not have (the cell's equivalent circuit, calibrated on the input "
        f"window) is beaten by {'; '.join(beaten)}.",
        ("It is beaten in fewer than half of these seeds: the simulated vbat comes from the same kind of circuit, "
         "so the baseline is nearly the data's own model.") if rarely else "")

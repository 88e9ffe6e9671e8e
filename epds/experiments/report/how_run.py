"""The report's "How this was run": units and invocations, the dataset, the simulation and model settings."""

from __future__ import annotations


def section(config: dict, scheduler: dict | None, run: dict, history: list[dict], dataset: dict,
            settings: dict) -> list[str]:
    """``run`` is this invocation, ``history`` the folder's earlier ones (those that computed units count)."""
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


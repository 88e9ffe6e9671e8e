"""Experiments 1 and 2 (and the models of 5): energy prediction, trained and scored per seed.

A seed is one repetition: it draws the split of the flights into training, validation and
test flights (``split_flights`` with that seed) and the initial weights. Every model and the
persistence, linear and physics baselines are scored on the same windows of the same
held-out flights (vbat RMSE, :func:`epds.ecp.evaluate.window_rmse`), so each seed gives one
paired comparison. The models are small (``[models]`` in the configuration) so that ten
seeds of every point fit the run's time budget.
"""

from __future__ import annotations

import statistics
from dataclasses import replace

from epds.core.errors import ConfigError
from epds.experiments.cache import cached
from epds.experiments.stats import flatten, interval

BASELINES = ("persistence", "linear", "physics")
SWEPT_MODEL = "bilstm-vbat"


def ecp_config(context: dict):
    """configs/ecp.toml with the run's training settings and one torch thread per worker."""
    from epds.ecp.data import load_config

    models = context["config"]["models"]

    def build():
        config = load_config()
        train = {**config.train, "threads": 1, "lr": models["lr"], "patience": models["patience"],
                 "max_train_windows": models["max_train_windows"]}
        return replace(config, train=train)

    return cached(("ecp-config",), build)


def dataset(context: dict):
    from epds.ecp.data import load_dataset

    return cached(("ecp-dataset", context["dataset"]), lambda: load_dataset(context["dataset"], ecp_config(context)))


def split(context: dict, seed: int):
    """Training, validation and test flights of one seed (each flight on one side only)."""
    from epds.ecp.data import split_flights

    config = ecp_config(context)
    return split_flights(dataset(context), config.data["test_fraction"], config.data["val_fraction"], seed)


def train(context: dict, seed: int, model: str, len_in: int, len_pred: int, epochs: int,
          max_train_windows: int | None = None):
    """A checkpoint of ``model`` ("bilstm-vbat", "rnn-vbat", ...) trained on the seed's split, on the
    simulated flights as they are (the paper's experiments; no ``[augment]`` randomisation)."""
    from epds.ecp.checkpoint import train_checkpoint

    kind, _, selection = model.partition("-")
    m = context["config"]["models"]
    return train_checkpoint(dataset(context), split(context, seed), ecp_config(context), kind=kind,
                            selection=selection, len_in=len_in, len_pred=len_pred, hidden=m["hidden"],
                            layers=m["layers"], lr=m["lr"], epochs=epochs, seed=seed,
                            max_train_windows=max_train_windows or m["max_train_windows"], augment=False)


def score(context: dict, seed: int, checkpoint, name: str) -> dict:
    """vbat RMSE (mV) of the model and of each baseline on the seed's test flights."""
    from epds.ecp.energy import energy_model_from_config
    from epds.ecp.evaluate import baselines, window_rmse
    from epds.ecp.predict import ModelForecaster

    config = ecp_config(context)
    energy = cached(("energy-model",), lambda: energy_model_from_config(config))
    test = dataset(context).subset(split(context, seed).test).segments
    forecasters = [ModelForecaster(checkpoint.model, checkpoint.pipeline, checkpoint.target, name),
                   *baselines(checkpoint.len_in, energy, checkpoint.nominal)]
    scores = window_rmse(forecasters, test, checkpoint.len_in, checkpoint.len_pred, config.data["eval_stride"])
    return {"rmse_mv": {n: 1000.0 * s["rmse_v"] for n, s in scores.items()},
            "windows": scores[name]["windows"]}


def segment_predictor(context: dict, checkpoint, name: str):
    """A trained checkpoint behind the scheduler's predictor interface."""
    from epds.composition import EcpSegmentPredictor
    from epds.ecp.energy import energy_model_from_config
    from epds.ecp.predict import EnergyPredictor, ModelForecaster

    config = ecp_config(context)
    energy = cached(("energy-model",), lambda: energy_model_from_config(config))
    forecaster = ModelForecaster(checkpoint.model, checkpoint.pipeline, checkpoint.target, name)
    return EcpSegmentPredictor(EnergyPredictor(forecaster, energy, checkpoint.nominal, config), f"ecp:{name}")


def _training(result) -> dict:
    return {"epochs_run": len(result.history), "best_epoch": result.best_epoch, "windows": result.windows}


# -- units ---------------------------------------------------------------------------------

def scheduler_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    """Train the model EPDS predicts with in experiments 3, 4, 6 and 7, and save it."""
    from epds.ecp.checkpoint import save_checkpoint

    s = context["config"]["scheduler"]
    name = f"{s['kind']}-{s['features']}"
    checkpoint, result = train(context, unit["seed"], name, s["len_in"], s["len_pred"], s["epochs"])
    save_checkpoint(checkpoint, context["model"])
    scored = score(context, unit["seed"], checkpoint, name)
    return ({"model": name, "len_in": s["len_in"], "len_pred": s["len_pred"],
             "val_rmse_mv": 1000.0 * checkpoint.meta["metrics"]["val_rmse_v"], **scored, **_training(result),
             "split": split(context, unit["seed"]).to_dict()},
            {"train_s": result.seconds})


def rmse_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    """One model of the paper's table on one seed's split, beside the baselines."""
    table = context["config"]["rmse_table"]
    model = unit["params"]["model"]
    checkpoint, result = train(context, unit["seed"], model, table["len_in"], table["len_pred"], table["epochs"])
    extra = {}
    if checkpoint.pipeline.components is not None:
        extra["pca_components"] = int(checkpoint.pipeline.components.shape[0])
    return {**score(context, unit["seed"], checkpoint, model), **_training(result), **extra}, \
        {"train_s": result.seconds}


def length_unit(unit: dict, context: dict) -> tuple[dict, dict]:
    """A Bi-LSTM for one (input, prediction) length pair: its RMSE, then its deliveries."""
    from epds.experiments import delivery

    sweep = context["config"]["length_sweep"]
    len_in, len_pred, seed = unit["params"]["len_in"], unit["params"]["len_pred"], unit["seed"]
    try:
        checkpoint, result = train(context, seed, SWEPT_MODEL, len_in, len_pred, sweep["epochs"],
                                   sweep["max_train_windows"])
        scored = score(context, seed, checkpoint, SWEPT_MODEL)
    except ConfigError as exc:
        return {"skipped": str(exc)}, {}
    predictor = segment_predictor(context, checkpoint, SWEPT_MODEL)
    flown, timing = delivery.compare(context, sweep["network"], sweep["drones"], seed,
                                     ("epds", "astar", "dijkstra"), predictor=predictor)
    return {**scored, **_training(result), **flown}, {"train_s": result.seconds, **timing}


# -- tables --------------------------------------------------------------------------------

def paper_rmse(config: dict) -> dict[str, float]:
    paper = config["paper"]
    return {name: paper[f"rmse_{name.replace('-', '_')}"] for name in
            ("rnn-vbat", "bilstm-vbat", "bilstm-all", "bilstm-pca")}


def rmse_table(records: list[dict], config: dict) -> list[dict]:
    """Experiment 1: RMSE of each model and baseline over seeds, and its ratio to physics."""
    paper = paper_rmse(config)
    names = [*config["rmse_table"]["models"], *BASELINES]
    rows = []
    for name in names:
        if name in BASELINES:
            per_seed = {}
            for r in records:
                per_seed.setdefault(r["seed"], r["result"]["rmse_mv"][name])
        else:
            per_seed = {r["seed"]: r["result"]["rmse_mv"][name] for r in records
                        if r["params"]["model"] == name}
        physics = {r["seed"]: r["result"]["rmse_mv"]["physics"] for r in records}
        ratios = [value / physics[seed] for seed, value in per_seed.items()]
        rows.append({"predictor": name, "seeds": len(per_seed),
                     **flatten("rmse_mv", interval(list(per_seed.values()))),
                     **flatten("ratio_to_physics", interval(ratios)),
                     "paper_rmse": paper.get(name)})
    return rows


def length_rmse_table(records: list[dict], config: dict) -> list[dict]:
    """Experiment 2: Bi-LSTM and baseline RMSE for every (input, prediction) length pair."""
    sweep = config["length_sweep"]
    rows = []
    for len_in in sorted(sweep["len_in"]):
        for len_pred in sorted(sweep["len_pred"]):
            cell = [r for r in records if r["params"]["len_in"] == len_in and r["params"]["len_pred"] == len_pred]
            scored = [r["result"] for r in cell if "rmse_mv" in r["result"]]
            row = {"len_in": len_in, "len_pred": len_pred, "input_s": len_in / 10, "prediction_s": len_pred / 10,
                   "seeds": len(scored), "skipped": len(cell) - len(scored)}
            for name, column in ((SWEPT_MODEL, "bilstm_rmse_mv"), ("physics", "physics_rmse_mv"),
                                 ("persistence", "persistence_rmse_mv")):
                row.update(flatten(column, interval([s["rmse_mv"][name] for s in scored])))
            row.update(flatten("ratio_to_physics",
                               interval([s["rmse_mv"][SWEPT_MODEL] / s["rmse_mv"]["physics"] for s in scored])))
            rows.append(row)
    return rows


def paired_wins(records: list[dict]) -> dict[str, tuple[int, int]]:
    """For pairs of predictors: in how many seeds the first had the lower RMSE (of seeds with both)."""
    by_seed: dict[int, dict[str, float]] = {}
    for r in records:
        scores = by_seed.setdefault(r["seed"], {})
        model = r["params"]["model"]
        scores[model] = r["result"]["rmse_mv"][model]
        for name in BASELINES:
            scores.setdefault(name, r["result"]["rmse_mv"][name])
    pairs = [("bilstm-vbat", "rnn-vbat"), ("bilstm-vbat", "bilstm-all"), ("bilstm-vbat", "bilstm-pca"),
             ("bilstm-pca", "bilstm-all"), *[(m, "physics") for m in ("rnn-vbat", "bilstm-vbat", "bilstm-all",
                                                                       "bilstm-pca")]]
    wins = {}
    for a, b in pairs:
        both = [s for s in by_seed.values() if a in s and b in s]
        if both:
            wins[f"{a} < {b}"] = (sum(s[a] < s[b] for s in both), len(both))
    return wins


def input_steps(records: list[dict], config: dict) -> dict[int, dict]:
    """Per prediction length of the bands: how much the Bi-LSTM's RMSE changes from one input
    length to the next, each seed's mean change (its own split and models), over seeds."""
    sweep = config["length_sweep"]
    lens_in = sorted(sweep["len_in"])
    rmse = {(r["params"]["len_in"], r["params"]["len_pred"], r["seed"]): r["result"]["rmse_mv"][SWEPT_MODEL]
            for r in records if "rmse_mv" in r["result"]}
    seeds = sorted({r["seed"] for r in records})
    steps = {}
    for len_pred in sweep["ci_len_pred"]:
        curves = [[rmse.get((n, len_pred, seed)) for n in lens_in] for seed in seeds]
        steps[len_pred] = interval([statistics.fmean(abs(b - a) for a, b in zip(c, c[1:])) for c in curves
                                    if len(c) > 1 and None not in c])
    return steps

"""Units of work: one experiment family at one point for one seed, and what each needs.

A unit is the smallest piece that is computed, saved and resumed on its own. Families:

- ``scheduler``: the Bi-LSTM EPDS predicts with in the delivery experiments (one unit);
- ``rmse``: one model of the paper's model table trained and scored on one split;
- ``length``: one (input length, prediction length) Bi-LSTM, scored and then flown as
  EPDS's predictor (experiments 2 and 5 share these units);
- ``drones``: every approach on one network with one number of drones (experiments 3, 4);
- ``speed_recharge``: EPDS, A* and Dijkstra at one speed and recharging time;
- ``network_size``: every approach on one fully connected network;
- ``regimes``: A* and the EPDS heuristic under every information regime at one network,
  number of drones, speed and recharging time;
- ``gap``: every planner under every information regime, and the optimum of the same
  instance (CP-SAT), at one network and number of drones;
- ``load``: A*, EPDS and the approaches beyond the paper at one network and number of drones
  per pad.

:mod:`.worker` computes a unit; this module only names them, and imports nothing that
computes one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from epds.experiments.config import ExperimentsConfig

EXPERIMENTS: dict[str, tuple[str, ...]] = {
    "rmse_table": ("rmse",),
    "length_rmse": ("length",),
    "execution_time": ("scheduler", "drones"),
    "delivery_time": ("scheduler", "drones"),
    "length_delivery": ("length",),
    "speed_recharge": ("scheduler", "speed_recharge"),
    "network_size": ("scheduler", "network_size"),
    "regimes": ("scheduler", "regimes"),
    "gap": ("scheduler", "gap"),
    "load": ("scheduler", "load"),
}
"""Experiment name (``--only``) -> the unit families its figures are made from, in the
order of the paper's section "Results and Discussion", then ``load``, beyond the paper."""

NEEDS_SCHEDULER_MODEL = frozenset({"drones", "speed_recharge", "network_size", "regimes", "gap", "load"})
SCHEDULER_KEY = "scheduler/model"


@dataclass(frozen=True)
class Unit:
    family: str
    params: tuple[tuple[str, Any], ...]
    seed: int

    @property
    def key(self) -> str:
        """Stable name of the unit, also its file name under ``units/``."""
        if self.family == "scheduler":
            return SCHEDULER_KEY
        parts = [f"{name}={_text(value)}" for name, value in self.params] + [f"seed={self.seed}"]
        return f"{self.family}/{','.join(parts)}"

    def param(self, name: str) -> Any:
        return dict(self.params)[name]

    def to_dict(self) -> dict:
        return {"family": self.family, "params": dict(self.params), "seed": self.seed}


def _text(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def plan_units(config: ExperimentsConfig, experiments: tuple[str, ...]) -> list[Unit]:
    """Every unit the chosen experiments need, the long training ones first (for balance)."""
    families = {family for name in experiments for family in EXPERIMENTS[name]}
    seeds = config.seeds
    units: list[Unit] = []
    if "scheduler" in families:
        units.append(Unit("scheduler", (), config["scheduler"]["split_seed"]))
    if "length" in families:
        sweep = config["length_sweep"]
        for len_in in sorted(sweep["len_in"], reverse=True):
            for len_pred in sorted(sweep["len_pred"], reverse=True):
                units += [Unit("length", (("len_in", len_in), ("len_pred", len_pred)), s) for s in seeds]
    if "rmse" in families:
        for model in config["rmse_table"]["models"]:
            units += [Unit("rmse", (("model", model),), s) for s in seeds]
    if "drones" in families:
        for network in config["drones"]["networks"]:
            for drones in sorted(config["drones"]["drones"], reverse=True):
                units += [Unit("drones", (("network", network), ("drones", drones)), s) for s in seeds]
    if "speed_recharge" in families:
        grid = config["speed_recharge"]
        for speed in grid["speed_mps"]:
            for recharge in grid["stop_recharge_s"]:
                units += [Unit("speed_recharge", (("speed_mps", speed), ("stop_recharge_s", recharge)), s)
                          for s in seeds]
    if "regimes" in families:
        grid = config["regimes"]
        for network in grid["networks"]:
            for drones in sorted(grid["drones"], reverse=True):
                for speed in sorted(grid["speed_mps"]):
                    for recharge in sorted(grid["stop_recharge_s"]):
                        params = (("network", network), ("drones", drones), ("speed_mps", speed),
                                  ("stop_recharge_s", recharge))
                        units += [Unit("regimes", params, s) for s in seeds]
    if "gap" in families:
        for network in config["gap"]["networks"]:
            for drones in sorted(config["gap"]["drones"], reverse=True):
                units += [Unit("gap", (("network", network), ("drones", drones)), s) for s in seeds]
    if "load" in families:
        for network in config["load"]["networks"]:
            for per_pad in sorted(config["load"]["drones_per_pad"], reverse=True):
                units += [Unit("load", (("network", network), ("drones_per_pad", per_pad)), s) for s in seeds]
    if "network_size" in families:
        for nodes in sorted(config["network_size"]["nodes"], reverse=True):
            units += [Unit("network_size", (("nodes", nodes),), s) for s in seeds]
    return units

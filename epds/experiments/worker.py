"""What a worker process runs: one unit, by its family's function, saved as it finishes.

Kept apart from :mod:`.units` (which only names the units) so that imports point one way:
this module imports the experiment modules, and none of them imports it back.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from epds.experiments import delivery, gap, load, prediction
from epds.experiments.store import Store
from epds.experiments.units import Unit

WORK: dict[str, Callable[[dict, dict], tuple[dict, dict]]] = {
    "scheduler": prediction.scheduler_unit,
    "rmse": prediction.rmse_unit,
    "length": prediction.length_unit,
    "drones": delivery.drones_unit,
    "speed_recharge": delivery.speed_recharge_unit,
    "network_size": delivery.network_size_unit,
    "regimes": delivery.regimes_unit,
    "gap": gap.gap_unit,
    "load": load.load_unit,
}
"""Unit family -> the function that computes a unit of it (its result and its timings)."""


def execute(unit: dict, context: dict) -> dict:
    """Compute one unit in a worker, save it, and return its record.

    ``context`` holds the plain values every worker needs: the output folder, the dataset,
    the scheduler model's folder and the configuration's values.
    """
    started = time.perf_counter()
    result, timing = WORK[unit["family"]](unit, context)
    record = {**unit, "result": result, "timing": {**timing, "unit_s": time.perf_counter() - started}}
    key = Unit(unit["family"], tuple(unit["params"].items()), unit["seed"]).key
    Store(context["out"]).save(key, record)
    return {**record, "key": key}


def start_worker() -> None:
    """Process-pool initialiser: one torch thread per worker, as the workers share the cores
    (the pool itself ties each worker to its parent, :class:`epds.core.engines.ProcessEngine`)."""
    import torch

    torch.set_num_threads(1)

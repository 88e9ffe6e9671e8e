"""Where the experiments' units run: a local process pool (the default) or Ray tasks
(:mod:`epds.core.engines`).

Both compute a unit (its plain dictionary) with the run's context by
:func:`epds.experiments.worker.execute`, which saves it in the output folder's store, and hand
back its record. The units are deterministic, so which engine ran them, and in what order,
does not change a byte of the results. The runner (:func:`epds.experiments.runner.compute`)
submits units, waits for the first to finish and collects its record, the same way for both.

On a cluster every node needs this package installed and the output folder (and the dataset)
at the same path, on a shared file system, since the tasks save their units there; a run
interrupted resumes from the store like a local one.
"""

from __future__ import annotations

from epds.core.engines import ENGINES, ProcessEngine, RayEngine, check_engine
from epds.experiments.worker import execute, start_worker

__all__ = ["ENGINES", "check_engine", "start_engine"]


def _ray_execute(unit: dict, context: dict) -> dict:
    """A unit in a Ray worker: one torch thread, as in the local pool."""
    start_worker()
    return execute(unit, context)


def start_engine(name: str, workers: int, address: str | None = None):
    """The engine a run's ``--backend`` names."""
    check_engine(name, address)
    if name == "ray":
        return RayEngine(workers, address, _ray_execute)
    return ProcessEngine(workers, execute, start_worker)

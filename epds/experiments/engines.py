"""Where the experiments' units run: a local process pool (the default) or Ray tasks.

Both take a unit (its plain dictionary) and the run's context, compute it with
:func:`epds.experiments.worker.execute`, which saves it in the output folder's store, and hand
back its record. The units are deterministic, so which engine ran them, and in what order,
does not change a byte of the results. The runner (:func:`epds.experiments.runner.compute`)
submits units, waits for the first to finish and collects its record, the same way for both.

Ray: ``--backend ray`` starts a local Ray instance for the run (``workers`` CPUs), or joins an
existing cluster with ``--address`` (``ray start --head`` on one machine, ``ray start
--address=HEAD:6379`` on the others). Every node needs this package installed and the output
folder (and the dataset) at the same path, on a shared file system, since the tasks save their
units there. A task whose worker dies is run again (``RAY_TASK_RETRIES``); a run interrupted
resumes from the store like a local one. Ray is an optional extra: ``pip install .[ray]``.
"""

from __future__ import annotations

import os
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context

from epds.core.errors import ConfigError, SkywayError
from epds.experiments.worker import execute, start_worker

BACKENDS = ("process", "ray")
NO_RAY = ("--backend ray needs Ray: install the extra with `pip install .[ray]` (or `pip install 'ray==2.61.*'`), "
          "or leave out --backend for the local process pool")
RAY_TASK_RETRIES = 3
"""Times Ray runs a unit again when the worker computing it dies (a crash, a lost node)."""


class ProcessEngine:
    """``workers`` local processes that end with this one."""

    def __init__(self, workers: int):
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=start_worker,
                                        initargs=(os.getpid(),))

    def submit(self, unit: dict, context: dict) -> Future:
        return self.pool.submit(execute, unit, context)

    def first_done(self, running) -> list:
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        return list(finished)

    def result(self, handle: Future) -> dict:
        return handle.result()

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)


def _ray_execute(unit: dict, context: dict) -> dict:
    """A unit in a Ray worker: one torch thread, as in the local pool."""
    start_worker()
    return execute(unit, context)


class RayEngine:
    """Ray tasks, on a local instance started for the run or on the cluster at ``address``."""

    def __init__(self, workers: int, address: str | None):
        try:
            import ray
        except ImportError:
            raise ConfigError(NO_RAY) from None
        self.ray = ray
        self.started_here = not ray.is_initialized()
        if self.started_here:
            options = {"include_dashboard": False, "log_to_driver": False, "logging_level": "WARNING"}
            try:
                if address is None:
                    ray.init(num_cpus=workers, **options)
                else:
                    ray.init(address=address, **options)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise ConfigError(f"cannot reach a Ray cluster at {address}: {exc}; start one with `ray start "
                                  "--head` or leave out --address for a local instance") from exc
        self.task = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES)(_ray_execute)

    def submit(self, unit: dict, context: dict):
        return self.task.remote(unit, context)

    def first_done(self, running) -> list:
        finished, _ = self.ray.wait(list(running), num_returns=1)
        return finished

    def result(self, handle) -> dict:
        try:
            return self.ray.get(handle)
        except self.ray.exceptions.RayTaskError as exc:
            cause = exc.cause if isinstance(getattr(exc, "cause", None), BaseException) else exc
            if isinstance(cause, SkywayError):
                raise cause from None
            raise SkywayError(f"a Ray task failed: {cause}") from exc

    def close(self) -> None:
        if self.started_here:
            self.ray.shutdown()


def check_backend(backend: str, address: str | None) -> None:
    """Refuse an unknown backend, an address without Ray, or Ray when it is not installed,
    before any work."""
    if backend not in BACKENDS:
        raise ConfigError(f"backend '{backend}' is unknown; choose one of {', '.join(BACKENDS)}")
    if address is not None and backend != "ray":
        raise ConfigError("--address names a Ray cluster; add --backend ray")
    if backend == "ray":
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            raise ConfigError(NO_RAY)


def engine(backend: str, workers: int, address: str | None = None):
    """The engine a run's ``--backend`` names."""
    check_backend(backend, address)
    return RayEngine(workers, address) if backend == "ray" else ProcessEngine(workers)

"""Where independent jobs run: a local process pool (the default) or Ray tasks.

An engine runs one job function on many argument tuples. ``submit(*args)`` hands back a
handle, ``first_done(handles[, timeout_s])`` waits for at least one to finish (or the timeout
to pass: then none), ``result(handle)`` gives its
return value (a :class:`~epds.core.errors.SkywayError` raised in the job is raised again here,
as it was). The experiments' units and the dataset campaign's sessions both run this way; each
caller keeps its own store, so which engine ran a job, and in what order, changes nothing that
is saved.

Ray: a local instance is started for the run (``workers`` CPUs), or an existing cluster is
joined at ``address`` (``ray start --head`` on one machine, ``ray start --address=HEAD:6379``
on the others). A task whose worker dies is run again (:data:`RAY_TASK_RETRIES`). Ray is an
optional extra (``pip install .[ray]``) and is imported only when asked for.
"""

from __future__ import annotations

import importlib.util
import os
import socket
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from typing import Callable

from epds.core.errors import ConfigError, SkywayError
from epds.core.interrupts import held_from_workers, leave_signals_to_parent
from epds.core.processes import die_with_parent

ENGINES = ("process", "ray")
"""Where jobs can run, as ``--backend`` names them."""
NO_RAY = ("--backend ray needs Ray: install the extra with `pip install .[ray]` (or `pip install 'ray==2.61.*'`), "
          "or leave out --backend for the local process pool")
RAY_TASK_RETRIES = 3
"""Times Ray runs a job again when the worker computing it dies (a crash, a lost node)."""
CONNECT_TIMEOUT_S = 5.0
"""How long a cluster's address is given to answer before it is refused (Ray itself would keep
trying for many minutes)."""
START_A_CLUSTER = "start one with `ray start --head` or leave out --address for a local instance"


def _start_worker(parent_pid: int, initializer: Callable | None, initargs: tuple) -> None:
    """A pool worker: it dies with its parent and leaves SIGINT and SIGTERM to it (the parent
    stops its workers, :meth:`ProcessEngine.close`); then the caller's own initializer."""
    die_with_parent(parent_pid)
    leave_signals_to_parent()
    if initializer is not None:
        initializer(*initargs)


class _Closing:
    """``with engine:`` closes it; an exception on the way out (an interruption, a failed job)
    stops the jobs still running instead of waiting for them."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, traceback) -> None:
        self.close(stop=exc_type is not None)


class ProcessEngine(_Closing):
    """``workers`` local processes (spawned, so no state leaks in from this one)."""

    def __init__(self, workers: int, job: Callable, initializer: Callable | None = None, initargs: tuple = ()):
        self.job = job
        self.pool = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=_start_worker,
                                        initargs=(os.getpid(), initializer, initargs))

    def submit(self, *args) -> Future:
        """The job on the pool; a worker it starts is born with SIGINT and SIGTERM held back
        (:func:`~epds.core.interrupts.held_from_workers`) until it ignores them."""
        with held_from_workers():
            return self.pool.submit(self.job, *args)

    def first_done(self, running, timeout_s: float | None = None) -> list:
        finished, _ = wait(running, timeout=timeout_s, return_when=FIRST_COMPLETED)
        return list(finished)

    def result(self, handle: Future):
        return handle.result()

    def close(self, stop: bool = False) -> None:
        """Wait for the running jobs and end the workers; with ``stop``, kill the workers at once
        (the jobs they were running are lost; each caller saves only finished jobs)."""
        if stop:
            for worker in list((self.pool._processes or {}).values()):
                worker.kill()
        self.pool.shutdown(wait=True, cancel_futures=True)


class RayEngine(_Closing):
    """Ray tasks of ``job``, on a local instance started for the run or on the cluster at ``address``."""

    def __init__(self, workers: int, address: str | None, job: Callable):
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
                raise ConfigError(f"cannot reach a Ray cluster at {address}: {exc}; {START_A_CLUSTER}") from exc
        self.task = ray.remote(num_cpus=1, max_retries=RAY_TASK_RETRIES)(job)

    def submit(self, *args):
        return self.task.remote(*args)

    def first_done(self, running, timeout_s: float | None = None) -> list:
        finished, _ = self.ray.wait(list(running), num_returns=1, timeout=timeout_s)
        return finished

    def result(self, handle):
        try:
            return self.ray.get(handle)
        except self.ray.exceptions.RayTaskError as exc:
            cause = exc.cause if isinstance(getattr(exc, "cause", None), BaseException) else exc
            if isinstance(cause, SkywayError):
                raise cause from None
            raise SkywayError(f"a Ray task failed: {cause}") from exc

    def close(self, stop: bool = False) -> None:
        """End the local instance started for the run (its tasks with it); a joined cluster is left as it is."""
        if self.started_here:
            self.ray.shutdown()


def check_engine(engine: str, address: str | None) -> None:
    """Refuse an unknown engine, an address without Ray, or Ray when it is not installed,
    before any work."""
    if engine not in ENGINES:
        raise ConfigError(f"backend '{engine}' is unknown; choose one of {', '.join(ENGINES)}")
    if address is not None and engine != "ray":
        raise ConfigError("--address names a Ray cluster; add --backend ray")
    if engine == "ray" and importlib.util.find_spec("ray") is None:
        raise ConfigError(NO_RAY)
    if address is not None:
        check_reachable(address)


def check_reachable(address: str, timeout_s: float = CONNECT_TIMEOUT_S) -> None:
    """Refuse, within ``timeout_s``, a cluster address that is malformed or where nothing listens.

    ``auto`` (Ray's own search for a cluster on this machine) is left to Ray.
    """
    if address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(f"--address {address!r} is not a cluster address; give HEAD:6379 (what `ray start --head` "
                          "prints) or ray://HEAD:10001")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ConfigError(f"cannot reach a Ray cluster at {address}: {reason}; {START_A_CLUSTER}") from None

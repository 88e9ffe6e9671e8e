"""The solver's settings: ``configs/optimum.toml``, validated on load."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

from epds.core.config import check_sections, read_section, read_toml, setting
from epds.core.paths import shipped

MAX_TIME_LIMIT_S = 86_400.0
"""A day: a longer limit is a typing slip."""
MAX_WORKERS = 64
MAX_CONFLICTS = 2**31 - 1
"""Far above any search that ends on these models (10,000 take seconds): a larger limit is a typing slip."""
MAX_RANDOM_SEED = 2**31 - 1
"""CP-SAT's ``random_seed`` is a 32-bit signed integer."""


@dataclass(frozen=True)
class OptimumConfig:
    """The validated ``[optimum]`` section."""

    time_limit_s: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_TIME_LIMIT_S, unit="s")
    resolution_s: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=1.0, unit="s")
    workers: int = setting(int, minimum=1, maximum=MAX_WORKERS)
    random_seed: int = setting(int, minimum=0, maximum=MAX_RANDOM_SEED)
    source: str
    work_limit: float = setting(float, minimum=0.0, maximum=MAX_TIME_LIMIT_S, default=0.0)
    """CP-SAT's deterministic time limit (its own unit of work, about a second's search on a
    small instance here); 0: none. With one worker a run stopped by it repeats exactly on any
    machine, which one stopped by the wall clock does not."""
    conflict_limit: int = setting(int, minimum=0, maximum=MAX_CONFLICTS, default=0)
    """CP-SAT's limit on the conflicts of its search (0: none): deterministic too, and it binds
    where the work count stalls (a bound raised one step at a time, which counts no work)."""
    online_work_limit: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=MAX_TIME_LIMIT_S,
                                       default=1.0)
    """The deterministic work limit of each re-solve of the online re-optimiser
    (:mod:`epds.optimum.online`), which always searches with one worker so that a run repeats."""
    online_conflict_limit: int = setting(int, minimum=1, maximum=MAX_CONFLICTS, default=10_000)
    """The conflict limit of each re-solve of the online re-optimiser."""

    def with_time_limit(self, time_limit_s: float | None) -> OptimumConfig:
        return self if time_limit_s is None else replace(self, time_limit_s=float(time_limit_s))

    def with_work_limit(self, work_limit: float | None) -> OptimumConfig:
        return self if work_limit is None else replace(self, work_limit=float(work_limit))


def load_optimum_config(path: str | Path | None = None) -> OptimumConfig:
    """Read and validate the solver's settings (default ``configs/optimum.toml``)."""
    path = Path(path) if path is not None else shipped("configs", "optimum.toml")
    raw = read_toml(path)
    where = str(path)
    check_sections(raw, ("optimum",), where)
    return read_section(OptimumConfig, raw["optimum"], f"{where} [optimum]", source=where)

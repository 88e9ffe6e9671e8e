"""How far from optimal: the exact joint take-off and pad schedule of least average delivery
time for the requests, paths, flights and recharges ``epds simulate`` flies, solved with
OR-Tools CP-SAT, with a proven lower bound no approach can beat on those paths.

- :mod:`~epds.optimum.options`: the instance, each request's path options (every planner's
  path, optionally the k fastest) with each leg as the replay will fly it;
- :mod:`~epds.optimum.solver`: the model (its docstring states it and why), the solve, the
  true-duration schedule and its breakdown;
- :mod:`~epds.optimum.check`: the schedule replayed through the delivery simulation itself;
- :mod:`~epds.optimum.config`: the solver's settings (``configs/optimum.toml``).
"""

from epds.optimum.check import ReplayMismatch, ScheduleCenter, replay
from epds.optimum.config import OptimumConfig, load_optimum_config
from epds.optimum.options import Instance, Leg, PathOption, build_instance
from epds.optimum.solver import FCFS, FREE, OptimumError, OptimumResult, solve_optimum

__all__ = [
    "FCFS", "FREE", "Instance", "Leg", "OptimumConfig", "OptimumError", "OptimumResult", "PathOption",
    "ReplayMismatch", "ScheduleCenter", "build_instance", "load_optimum_config", "replay", "solve_optimum",
]

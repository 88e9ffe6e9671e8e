"""Environment steps per second on the replay, one environment and a vector of them.

::

    python -m epds.gym.step_bench [--scenario configs/gym/cbd7_10.toml] [--steps 20000] [--vector 8] [--json]

Actions are drawn from the action space (seeded), episodes reset as they end and the resets
count in the time, as in training. The vector is Gymnasium's ``SyncVectorEnv`` (one process;
its steps are the sum over its environments).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from epds.core.file_io import json_text
from epds.core.commands import add_json, bench_main, whole


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``python -m epds.gym.step_bench``."""
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario TOML (default: configs/gym.toml's [env] scenario, configs/gym/cbd7_10.toml)")
    p.add_argument("--steps", type=whole(1, 10_000_000), default=20_000, help="environment steps timed per case")
    p.add_argument("--vector", type=whole(1, 256), default=8, help="environments in the vector")
    add_json(p, "print one JSON object")


def single_rate(scenario, steps: int) -> float:
    """Steps per second of one environment."""
    from epds.gym.env import TakeoffSchedulingEnv

    env = TakeoffSchedulingEnv(scenario=scenario)
    env.action_space.seed(0)
    env.reset(seed=0)
    episode = 0
    started = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            episode += 1
            env.reset(seed=episode)
    return steps / (time.perf_counter() - started)


def vector_rate(scenario, steps: int, count: int) -> float:
    """Steps per second, summed over a ``SyncVectorEnv`` of ``count`` environments."""
    import gymnasium

    from epds.gym import ENV_ID

    vector = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(ENV_ID, scenario=scenario)
                                             for _ in range(count)])
    vector.action_space.seed(0)
    vector.reset(seed=0)
    rounds = max(1, steps // count)
    started = time.perf_counter()
    for _ in range(rounds):
        vector.step(vector.action_space.sample())
    rate = rounds * count / (time.perf_counter() - started)
    vector.close()
    return rate


def run(args: argparse.Namespace) -> int:
    from epds.gym.config import load_gym_config, scenario_from

    scenario = scenario_from(args.scenario, load_gym_config())
    single = single_rate(scenario, args.steps)
    vector = vector_rate(scenario, args.steps, args.vector)
    result = {"network": scenario.network, "drones": scenario.drones, "steps": args.steps,
              "single_steps_per_s": single, "vector": args.vector, "vector_steps_per_s": vector}
    if args.json:
        print(json_text(result, indent=1, sort_keys=False))
    else:
        print(f"{scenario.network}, {scenario.drones} drones, replay: one environment {single:,.0f} steps/s; "
              f"a vector of {args.vector} {vector:,.0f} steps/s")
    return 0


def main(argv: list[str] | None = None) -> int:
    return bench_main("python -m epds.gym.step_bench", __doc__, add_arguments, run, argv)


if __name__ == "__main__":
    sys.exit(main())

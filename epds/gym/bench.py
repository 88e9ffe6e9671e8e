"""Environment steps per second on the replay, one environment and a vector of them.

::

    python -m epds.gym.bench [--scenario configs/gym/cbd7_10.toml] [--steps 20000] [--vector 8] [--json]

Actions are drawn from the action space (seeded), episodes reset as they end and the resets
count in the time, as in training. The vector is Gymnasium's ``SyncVectorEnv`` (one process;
its steps are the sum over its environments).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from epds.core.atomic import json_text
from epds.core.commands import Parser, run_command, whole


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="python -m epds.gym.bench", description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario TOML (default: configs/gym.toml's [env] scenario, configs/gym/cbd7_10.toml)")
    p.add_argument("--steps", type=whole(1, 10_000_000), default=20_000, help="environment steps timed per case")
    p.add_argument("--vector", type=whole(1, 256), default=8, help="environments in the vector")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(command="")
    return p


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
    return run_command(build_parser(), argv, run)


if __name__ == "__main__":
    sys.exit(main())

"""A small policy-gradient example: a take-off policy learned on the environment, in torch.

::

    python -m epds.gym.train --out runs/gym/policy [--scenario configs/gym/cbd7_10.toml]
                             [--minutes 10] [--batch 8] [--hidden 64] [--lr 0.001] [--seed 0]
                             [--figure runs/gym/training.png]

REINFORCE with a learned value baseline: a tanh MLP gives one logit per discrete action, a
second one the return still to come. Each update samples ``--batch`` episodes, each on a
fresh seed from ``TRAIN_SEED_BASE`` on, so the seeds a policy is scored on (0-9, ``epds
policy-eval``) are never trained on. A decision is credited with its own drone's share of
the environment's reward (:func:`own_returns`): the delivery time, hover energy and failure
its request still incurs, undiscounted, scaled by ``REWARD_SCALE_S``. Credited with the whole
summed reward instead, each decision's effect is lost among the other drones' (a first
version trained that way for 12 minutes stayed near the random policy). Training stops at
``--minutes`` of wall time; the policy is written as ``policy.json`` and ``weights.npz``
(:func:`epds.gym.policies.save_policy`), with ``training.json`` (the curve: each batch's
mean episode reward, and EPDS's on the same seeds) and the curve's figure. The policy written
is the one of the update whose last ``BEST_WINDOW`` batches scored best against EPDS on
their seeds; policy gradient without a trust region can fall off after it has learned.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

from epds.core.atomic import write_json
from epds.core.commands import Parser, add_force, add_out, add_seed, number, run_command, whole
from epds.core.figures import check_figure_path, save_figure
from epds.simulation.results import DELIVERED

TRAIN_SEED_BASE = 100_000
"""Training episodes fly seeds from here on, far from the evaluation's 0-9."""
REWARD_SCALE_S = 1_000.0
"""Rewards are divided by this in the loss (seconds): returns of a few units."""
ENTROPY_COEF = 0.01
VALUE_COEF = 0.5
GRAD_CLIP = 1.0
"""Largest norm of an update's gradient: a steep batch moves the policy no further."""
BEST_WINDOW = 20
"""The policy kept is the one after the update whose last this many batches scored best
against EPDS on the same seeds (the training seeds, never the evaluation's)."""


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="python -m epds.gym.train", description=__doc__.splitlines()[0])
    add_out(p, "folder to write the trained policy to", required=True)
    p.add_argument("--scenario", type=Path, default=None,
                   help="scenario TOML (default: configs/gym.toml's [env] scenario, configs/gym/cbd7_10.toml)")
    p.add_argument("--config", type=Path, default=None, help="environment TOML (default configs/gym.toml)")
    p.add_argument("--minutes", type=number(0.0, 24 * 60.0, exclusive_minimum=True, unit="min"), default=10.0,
                   help="wall-clock budget of the training, minutes")
    p.add_argument("--batch", type=whole(1, 1024), default=8, help="episodes per update")
    p.add_argument("--hidden", type=whole(1, 4096), default=64, help="units in each of the two hidden layers")
    p.add_argument("--lr", type=number(0.0, 1.0, exclusive_minimum=True), default=0.001, help="Adam's learning rate")
    add_seed(p, "seed of the weights and the sampled actions")
    p.add_argument("--threads", type=whole(1, 64), default=1, help="torch threads")
    p.add_argument("--figure", type=Path, default=None,
                   help="the training curve's figure, .png, .pdf or .svg (default: training.png in --out)")
    add_force(p)
    p.set_defaults(command="")
    return p


def train(args: argparse.Namespace) -> int:
    """Train, save and print where the files are."""
    import torch
    from torch import nn

    from epds.gym.config import load_gym_config, scenario_from
    from epds.gym.env import TakeoffSchedulingEnv
    from epds.gym.policies import reference_policy, run_episode, save_policy

    figure = check_figure_path(args.figure or args.out / "training.png")
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    rng = np.random.default_rng(args.seed)
    config = load_gym_config(args.config)
    scenario = scenario_from(args.scenario, config)
    env = TakeoffSchedulingEnv(scenario=scenario, config=config)
    epds_env = TakeoffSchedulingEnv(scenario=scenario, config=config)
    size, actions = env.observation_space.shape[0], int(env.action_space.n)
    body = nn.Sequential(nn.Linear(size, args.hidden), nn.Tanh(), nn.Linear(args.hidden, args.hidden), nn.Tanh())
    head = nn.Linear(args.hidden, actions)
    value = nn.Sequential(nn.Linear(size, args.hidden), nn.Tanh(), nn.Linear(args.hidden, 1))
    parameters = [*body.parameters(), *head.parameters(), *value.parameters()]
    optimiser = torch.optim.Adam(parameters, lr=args.lr)
    best = None
    epds = reference_policy("epds")
    curve, steps, episodes = [], 0, 0
    started = time.perf_counter()
    budget = args.minutes * 60.0
    while time.perf_counter() - started < budget:
        observations, chosen, returns, batch_rewards, epds_rewards = [], [], [], [], []
        for _ in range(args.batch):
            seed = TRAIN_SEED_BASE + episodes
            episodes += 1
            observation, info = env.reset(seed=seed)
            asked, total = [], 0.0
            while True:
                with torch.no_grad():
                    logits = head(body(torch.as_tensor(observation, dtype=torch.float32)))
                probabilities = torch.softmax(logits, -1).numpy().astype(np.float64)
                action = int(rng.choice(actions, p=probabilities / probabilities.sum()))
                observations.append(observation)
                chosen.append(action)
                asked.append((info["drone"], info["time_s"]))
                observation, reward, terminated, truncated, info = env.step(action)
                total += reward
                if terminated or truncated:
                    break
            returns.extend(own_returns(env, asked, truncated) / REWARD_SCALE_S)
            steps += len(asked)
            batch_rewards.append(total)
            epds_rewards.append(run_episode(epds_env, epds, seed)[1])
        x = torch.as_tensor(np.stack(observations), dtype=torch.float32)
        target = torch.as_tensor(np.asarray(returns), dtype=torch.float32)
        baseline = value(x).squeeze(-1)
        advantage = (target - baseline).detach()
        advantage = (advantage - advantage.mean()) / (advantage.std() + 1e-8) if len(advantage) > 1 else advantage
        distribution = torch.distributions.Categorical(logits=head(body(x)))
        log_p = distribution.log_prob(torch.as_tensor(chosen))
        loss = (-(log_p * advantage).mean() - ENTROPY_COEF * distribution.entropy().mean()
                + VALUE_COEF * ((baseline - target) ** 2).mean())
        optimiser.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(parameters, GRAD_CLIP)
        optimiser.step()
        curve.append({"steps": steps, "episodes": episodes, "wall_s": time.perf_counter() - started,
                      "reward": float(np.mean(batch_rewards)), "epds_reward": float(np.mean(epds_rewards))})
        recent = float(np.mean([c["reward"] - c["epds_reward"] for c in curve[-BEST_WINDOW:]]))
        if len(curve) >= BEST_WINDOW and (best is None or recent > best[0]):
            best = (recent, len(curve), snapshot(body, head))
    wall = time.perf_counter() - started
    kept = len(curve) if best is None else best[1]
    layers = snapshot(body, head) if best is None else best[2]
    meta = {"name": f"trained:{args.out.name}", "regime": scenario.regime, "scenario": scenario.source,
            "network": scenario.network, "drones": scenario.drones, "observation_size": size, "actions": actions,
            "wait_bins_s": list(config.wait_bins_s), "hidden": args.hidden, "lr": args.lr, "batch": args.batch,
            "credit": "own request",
            "seed": args.seed, "episodes": episodes, "steps": steps, "wall_s": wall,
            "train_seeds": [TRAIN_SEED_BASE, TRAIN_SEED_BASE + episodes - 1], "kept_update": kept,
            "best_window": BEST_WINDOW}
    save_policy(args.out, layers, meta)
    write_json(args.out / "training.json", {**meta, "curve": curve})
    plot_curve(curve, figure, scenario)
    print(f"trained {episodes} episodes, {steps} steps in {wall:.0f} s; policy in {args.out}, curve in {figure}")
    return 0


def snapshot(body, head) -> list[tuple[np.ndarray, np.ndarray]]:
    """The policy's layers as numpy arrays (weight, bias), as :class:`epds.gym.policies.MlpPolicy` runs them."""
    return [(m.weight.detach().numpy().astype(np.float64).copy(), m.bias.detach().numpy().astype(np.float64).copy())
            for m in (body[0], body[2], head)]


def own_returns(env, asked: list[tuple[int, float]], truncated: bool) -> np.ndarray:
    """Each decision's credit: minus what its own drone's request still cost after it, its
    delivery (or failure) time to come, its hover energy and failure at the environment's
    penalties. The environment's reward is the sum of these costs over the requests, so this
    is the deciding drone's share; its knock-on on the drones behind it is left out. A cut
    short episode counts its unfinished requests as failed at the last decision."""
    run, config = env.run, env.config
    last = asked[-1][1]
    out = np.empty(len(asked))
    for i, (drone_id, time_s) in enumerate(asked):
        drone = run.drones[drone_id]
        if drone.status == DELIVERED:
            end, failed = drone.legs[-1].landing_s, False
        else:
            end, failed = min(run.ended_s.get(drone_id, last), last if truncated else math.inf), True
        hover = sum(leg.hover_energy_mah for leg in drone.legs if leg.takeoff_s >= time_s - 1e-9)
        out[i] = -(max(end - time_s, 0.0) + config.hover_penalty_s_per_mah * hover
                   + config.failure_penalty_s * failed)
    return out


def plot_curve(curve: list[dict], path: Path, scenario) -> None:
    """Each batch's mean episode reward against the environment steps taken, beside EPDS's on the same seeds."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt

    steps = np.array([c["steps"] for c in curve])
    reward = np.array([c["reward"] for c in curve])
    epds = np.array([c["epds_reward"] for c in curve])
    window = max(1, len(curve) // 50)
    kernel = np.ones(window) / window
    figure, axis = plt.subplots(figsize=(7, 4))
    axis.plot(steps, reward, color="tab:blue", alpha=0.25, linewidth=0.8)
    axis.plot(steps, epds, color="tab:orange", alpha=0.25, linewidth=0.8)
    if len(curve) >= window:
        smooth = steps[window - 1:]
        axis.plot(smooth, np.convolve(reward, kernel, "valid"), color="tab:blue", label="trained policy")
        axis.plot(smooth, np.convolve(epds, kernel, "valid"), color="tab:orange", label="EPDS, same seeds")
    axis.set_xlabel("environment steps")
    axis.set_ylabel("episode reward (s)")
    axis.set_title(f"policy gradient on {scenario.network} with {scenario.drones} drones")
    axis.legend()
    save_figure(figure, path, tight=True)
    plt.close(figure)


def main(argv: list[str] | None = None) -> int:
    return run_command(build_parser(), argv, train)


if __name__ == "__main__":
    sys.exit(main())

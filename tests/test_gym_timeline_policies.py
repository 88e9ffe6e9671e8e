"""The pad-aware reference policies of ``epds policy-eval``: they fly what ``epds simulate`` flies."""

from __future__ import annotations

import pytest

from epds.gym.env import TakeoffSchedulingEnv
from epds.gym.policies import REFERENCE, evaluate, reference_policy, run_episode
from epds.gym.config import load_gym_config, scenario_from
from epds.simulation import run_requests, simulate

TIMING = ("planning_s", "scheduling_s", "prediction_s", "wall_s")


def untimed(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING}


@pytest.mark.parametrize("name", ["pad-aware", "pad-aware-promised"])
@pytest.mark.parametrize("regime", ["landing-report", "oracle"])
def test_timeline_policies_fly_exactly_what_simulate_flies(name, regime):
    policy = reference_policy(name)
    assert name in REFERENCE and policy.planner == name and policy.regime is None
    made = TakeoffSchedulingEnv(scenario={"drones": 10, "regime": regime}, regime=policy.regime,
                                planner=policy.planner)
    assert made.approach == f"{name}/{regime}"
    summary, _, _, truncated = run_episode(made, policy, 1)
    settings = made.settings.with_values(seed=1)
    expected = simulate(made.network, run_requests(made.network, settings, 10), approach_name=f"{name}/{regime}",
                        settings=settings)
    assert not truncated
    assert untimed(summary) == untimed(expected.summary)
    assert made.result.outcomes == expected.outcomes


@pytest.mark.parametrize("name", ["pad-aware", "shortest-stay"])
def test_policy_eval_scores_a_timeline_or_discipline_policy_over_seeds(name):
    config = load_gym_config()
    report = evaluate(reference_policy(name), scenario_from(None, config).with_values(drones=5), [0, 1],
                      config=config)
    assert report["policy"] == name and name in report["approach"].split("/")
    assert report["delivered_share"] == 1.0 and report["truncated"] == 0

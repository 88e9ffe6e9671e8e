"""The pad-discipline reference policies of ``epds policy-eval``: they fly what ``epds simulate``
flies with the same ``planner/regime/discipline``, held grants included."""

from __future__ import annotations

import pytest

from epds.composition import Discipline
from epds.core.errors import ConfigError
from epds.gym.config import load_scenario
from epds.gym.decisions import SteppedScheduler
from epds.gym.env import TakeoffSchedulingEnv
from epds.gym.policies import DISCIPLINE_REFERENCES, REFERENCE, load_policy, reference_policy, run_episode
from epds.simulation import run_requests, simulate

TIMING = ("planning_s", "scheduling_s", "prediction_s", "wall_s")
DRONES = 15
SEEDS = (0, 1, 2)


def untimed(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in TIMING}


@pytest.mark.parametrize("name", DISCIPLINE_REFERENCES)
@pytest.mark.parametrize("regime", ["predicted", "oracle"])
def test_discipline_policies_fly_exactly_what_simulate_flies(name, regime, monkeypatch):
    grants = []
    held = SteppedScheduler.on_grant
    monkeypatch.setattr(SteppedScheduler, "on_grant",
                        lambda self, drone, now_s, token: (grants.append(now_s), held(self, drone, now_s, token)))
    policy = reference_policy(name)
    assert name in REFERENCE and policy.discipline == name and policy.regime is None and policy.planner is None
    made = TakeoffSchedulingEnv(scenario={"drones": DRONES, "regime": regime}, regime=policy.regime,
                                planner=policy.planner, discipline=policy.discipline)
    approach = f"{made.scenario.planner}/{regime}/{name}"
    assert made.approach == approach
    changed = False
    for seed in SEEDS:
        summary, _, _, truncated = run_episode(made, policy, seed)
        assert made.run.center.discipline is Discipline(name)
        assert made.run.center.wait_factor == made.settings.bounded_wait_factor
        settings = made.settings.with_values(seed=seed)
        expected = simulate(made.network, run_requests(made.network, settings, DRONES), approach_name=approach,
                            settings=settings)
        assert not truncated
        assert summary["delivered"] == expected.summary["delivered"]
        assert summary["average_delivery_s"] == pytest.approx(expected.summary["average_delivery_s"], abs=1e-9)
        assert untimed(summary) == untimed(expected.summary)
        assert made.result.outcomes == expected.outcomes
        fcfs = simulate(made.network, run_requests(made.network, settings, DRONES),
                        approach_name=f"{made.scenario.planner}/{regime}", settings=settings)
        changed |= fcfs.summary["average_delivery_s"] != summary["average_delivery_s"]
    made.close()
    assert changed, "the discipline flew FCFS's schedule on every seed: the scenario does not tell them apart"
    assert grants, "no grant was held back: the scenario does not exercise the discipline"


def test_the_environment_defaults_to_the_scenarios_discipline():
    made = TakeoffSchedulingEnv(scenario={"drones": 3})
    assert made.scenario.discipline == "fcfs" and made.approach == f"{made.scenario.planner}/{made.scenario.regime}"
    made.reset(seed=0)
    assert made.run.center.discipline is Discipline.FCFS
    made.close()
    chosen = TakeoffSchedulingEnv(scenario={"drones": 3, "discipline": "bounded-wait"})
    assert chosen.approach.endswith("/bounded-wait")
    chosen.close()
    with pytest.raises(ConfigError):
        TakeoffSchedulingEnv(scenario={"drones": 3}, discipline="longest-first")


def test_a_scenario_file_names_its_discipline_or_gets_fcfs(tmp_path):
    assert load_scenario("configs/gym/cbd7_10.toml").discipline == "fcfs"
    text = 'network = "cbd7"\ndrones = 3\nseed = 0\nplanner = "epds"\nregime = "oracle"\n'
    (tmp_path / "good.toml").write_text(f'[scenario]\n{text}discipline = "shortest-stay"\n')
    assert load_scenario(tmp_path / "good.toml").approach == "epds/oracle/shortest-stay"
    (tmp_path / "bad.toml").write_text(f'[scenario]\n{text}discipline = "longest-first"\n')
    with pytest.raises(ConfigError, match="discipline"):
        load_scenario(tmp_path / "bad.toml")


def test_an_unknown_policy_names_the_discipline_policies():
    for call in (reference_policy, load_policy):
        with pytest.raises(ConfigError) as caught:
            call("longest-first")
        for name in DISCIPLINE_REFERENCES:
            assert name in str(caught.value)

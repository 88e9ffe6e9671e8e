"""``epds policy-eval``: the reference policies scored over seeds with ``epds simulate``'s fields."""

from __future__ import annotations

import json

import pytest

from epds.cli import main
from epds.gym.env import TakeoffSchedulingEnv
from epds.simulation.results import TIMING_KEYS
from epds.simulation import run_requests, simulate


def eval_json(capsys, *args: str) -> tuple[int, dict]:
    status = main(["policy-eval", *args, "--json"])
    return status, json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("policy, approach", [("epds", "epds/predicted"), ("oracle", "epds/oracle"),
                                              ("pad-free", "epds/pad-free")])
def test_each_seed_reports_what_epds_simulate_reports(capsys, policy, approach):
    status, report = eval_json(capsys, "--policy", policy, "--seeds", "3", "--drones", "5")
    assert status == 0 and report["approach"] == approach and report["seeds"] == [0, 1, 2]
    env = TakeoffSchedulingEnv(scenario={"drones": 5})
    averages = []
    for run in report["runs"]:
        settings = env.settings.with_values(seed=run["seed"])
        expected = simulate(env.network, run_requests(env.network, settings, 5), approach_name=approach,
                            settings=settings).summary
        shown = {k: v for k, v in expected.items() if k not in TIMING_KEYS}
        assert {k: run[k] for k in shown} == json.loads(json.dumps(shown))
        assert not set(TIMING_KEYS) & set(run)
        averages.append(expected["average_delivery_s"])
    assert report["average_delivery_s"] == pytest.approx(sum(averages) / len(averages), rel=1e-12)
    assert report["average_delivery_ci95_s"] > 0


def test_the_same_input_prints_the_same_bytes(capsys):
    main(["policy-eval", "--policy", "random", "--seeds", "2", "--drones", "4", "--json"])
    first = capsys.readouterr().out
    main(["policy-eval", "--policy", "random", "--seeds", "2", "--drones", "4", "--json"])
    assert capsys.readouterr().out == first


def test_the_text_report_gives_the_breakdown(capsys):
    assert main(["policy-eval", "--policy", "landing-report", "--seeds", "2", "--drones", "4"]) == 0
    out = capsys.readouterr().out
    assert "average delivery time over seeds" in out and "ground wait" in out and "makespan" in out


def test_bad_input_is_one_line_and_exit_2(capsys, tmp_path):
    assert main(["policy-eval", "--policy", "clairvoyant", "--seeds", "1"]) == 2
    assert "neither a reference policy" in capsys.readouterr().err
    assert main(["policy-eval", "--policy", "epds", "--seeds", "0"]) == 2
    assert main(["policy-eval", "--policy", "epds", "--scenario", str(tmp_path / "none.toml")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_the_training_example_writes_a_policy_that_policy_eval_scores(capsys, tmp_path):
    from epds.gym.train import main as train_main

    folder = tmp_path / "policy"
    assert train_main(["--out", str(folder), "--minutes", "0.001", "--batch", "1", "--hidden", "8",
                       "--scenario", "configs/gym/cbd7_10.toml"]) == 0
    assert {"policy.json", "weights.npz", "training.json", "training.png"} <= {p.name for p in folder.iterdir()}
    capsys.readouterr()
    status, report = eval_json(capsys, "--policy", str(folder), "--seeds", "1", "--drones", "3")
    assert status in (0, 1) and report["policy"] == "trained:policy" and len(report["runs"]) == 1

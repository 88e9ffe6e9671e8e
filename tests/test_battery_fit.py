"""The battery fit on the shipped sample of real Crazyflie 2.1 logs, and the shipped fitted parameters."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from epds.core.paths import shipped
from epds.core.cell import DEFAULT_CELL_PARAMS, load_cell_params, voltage_trace
from epds.core.drone import load_build
from skysim.energy.bank import CellBank
from skysim.energy.fit import fit_battery
from skysim.energy.fit_logs import HOVER_CSV, hover_trace, read_hover_logs
from skysim.energy.power import load_power_model

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "battery" / "sample"
RMSE_BOUND_V = 0.05
"""Measured on the sample: about 0.021 V over the fitted sessions."""
CV_RMSE_BOUND_V = 0.08
"""Cross-validated over the sample's 6 sessions in 3 folds (4 sessions fitted per fold): about
0.055 V. A session's level differs from the others' by more than the cell explains, so a
session the fit has not seen is scored well above the fitted ones."""
CF20_FLIGHT_RMSE_BOUND_V = 0.1
"""Median over the held-out CF2.0 flights of each flight's RMSE: measured about 0.04 V."""


@pytest.fixture(scope="module")
def sample_fit(tmp_path_factory):
    out = tmp_path_factory.mktemp("fit") / "nested" / "cell.json"
    return fit_battery(SAMPLE, out), out


def test_fit_on_the_sample_matches_the_logged_voltages(sample_fit):
    metrics, out = sample_fit
    assert json.loads(json.dumps(metrics)) == metrics
    assert metrics["n_hover_train"] >= 3 and metrics["n_hover_test"] == metrics["n_hover_train"]
    assert metrics["rmse_hover_train_v"] < RMSE_BOUND_V
    assert metrics["rmse_hover_train_v"] < metrics["rmse_hover_test_v"] < CV_RMSE_BOUND_V
    assert metrics["rmse_cf20_v"] is None and metrics["n_cf20_test"] == 0
    assert metrics["parameters_at_search_bound"] == []
    cell = load_cell_params(out)
    assert 0.08 <= cell.r0_ohm <= 0.2
    assert 1.0 <= cell.tau1_s <= 20.0
    # two RC pairs: a fast one of seconds and a slow one of tens of seconds or more
    assert metrics["rc_pairs"] == 2 and cell.r2_ohm is not None
    assert cell.tau2_s > 20.0 > cell.tau1_s
    assert cell.fleet_cycles_max > 0 and cell.cycle_capacity_fade > 0
    assert cell.adc_step_v == pytest.approx(0.00528, rel=0.01)


def test_fit_reruns_byte_identical(sample_fit, tmp_path):
    _, out = sample_fit
    again = tmp_path / "again.json"
    fit_battery(SAMPLE, again)
    assert again.read_bytes() == out.read_bytes()
    assert not list(tmp_path.glob("*.tmp"))


def test_cell_bank_reproduces_the_fit_simulation():
    cell = load_cell_params().without_spread()
    power = load_power_model()
    logs = [log for log in read_hover_logs(SAMPLE / HOVER_CSV) if log.command.max() > 0]
    traces = [hover_trace(log, power) for log in logs[:3]]
    length = min(len(t.vbat) for t in traces)
    soc0 = np.array([0.3, 0.6, 0.9])
    expected = np.array([voltage_trace(cell, t.current_a[:length], t.period_s, s) for t, s in zip(traces, soc0)])
    bank = CellBank(cell, len(traces), np.random.default_rng(0), soc0=soc0)
    stepped = []
    for k in range(length):
        current = np.array([t.current_a[k] for t in traces])
        stepped.append(bank.terminal_voltage(current))
        bank.step(current, traces[0].period_s)
    assert np.allclose(np.array(stepped).T, expected, atol=1e-9)


def test_shipped_parameters_come_from_the_fit_on_real_logs():
    document = json.loads(shipped(*DEFAULT_CELL_PARAMS).read_text())
    fit = document["fit"]
    assert fit["rmse_hover_train_v"] < RMSE_BOUND_V and fit["rmse_hover_test_v"] < CV_RMSE_BOUND_V
    assert fit["median_flight_rmse_cf20_v"] < CF20_FLIGHT_RMSE_BOUND_V and fit["n_cf20_test"] >= 10
    # every fitted session is scored once, by the fold that leaves it out
    sessions = [tuple(session) for session in fit["hover_train_sessions"]]
    scored = [tuple(session) for fold in fit["hover_cv_folds"] for session in fold]
    assert len(fit["hover_cv_folds"]) >= 2 and sorted(scored) == sorted(sessions)
    assert fit["n_hover_test"] == len(sessions) == fit["n_hover_train"]
    assert not set(fit["cf20_fit_files"]) & set(fit["cf20_test_files"])
    assert fit["parameters_at_search_bound"] == []
    cell = load_cell_params()
    assert cell.ocv_volts[-1] == cell.v_full and np.all(np.diff(cell.ocv_volts) > 0)
    assert cell.tau2_s > 20.0 > cell.tau1_s
    assert "TODO" not in json.dumps(document["sources"])


def test_the_cf20_build_flies_its_own_cell_at_its_pack_capacity():
    """The CF2.0 flights' cell: fitted beside the CF2.1's, its capacity held at the 240 mAh of its pack."""
    build = load_build("cf20_battery_flights")
    assert build.cell_path().name != shipped(*DEFAULT_CELL_PARAMS).name
    document = json.loads(build.cell_path().read_text())
    priors = json.loads(shipped("data", "battery", "fit_priors.json").read_text())
    cf20 = load_cell_params(build.cell_path())
    assert cf20.capacity_mah == priors["cf20"]["capacity_mah"] == 240.0
    assert cf20.capacity_rel_std == 0.0 and cf20.fleet_cycles_max == 0.0  # one measured pack
    assert document["fit"]["build"] == "cf20_battery_flights"
    assert document["fit"]["median_flight_rmse_cf20_v"] < CF20_FLIGHT_RMSE_BOUND_V
    cf21 = load_cell_params()
    assert cf20.ocv_volts == cf21.ocv_volts and cf20.tau2_s == cf21.tau2_s  # same chemistry and size


def test_priors_record_their_sources():
    priors = json.loads(shipped("data", "battery", "fit_priors.json").read_text())
    text = json.dumps(priors)
    assert "TODO" not in text
    assert priors["rc_pairs"] == 2 and "recover" in priors["rc_pairs_source"]


MOTOR_TAIL = 10
"""Samples at the end of the motor test after its motors stop, as the real tests log them."""


def _session_folder(folder: Path) -> Path:
    """A motor test and, logged right after it on the same power-up, a motors-off test: the
    shipped cell's voltage under the hover current of the command (the motors stopped for the
    test's last second), then its recovery."""
    from epds.core.cell import load_cell_params
    from skysim.energy.fit_logs import HoverLog, session_trace
    from skysim.energy.power import build_power

    power = build_power(load_build("cf21_bare"))
    cell = load_cell_params().without_spread()
    period, n = 0.1, 100
    command = np.concatenate([np.full(n - MOTOR_TAIL, 40000.0), np.zeros(n + MOTOR_TAIL)])
    vbat = np.full(2 * n, 3.9)
    for _ in range(3):
        loaded = HoverLog("a", vbat[:n], command[:n], period, np.arange(n) * period)
        resting = HoverLog("b", vbat[n:], command[n:], period, np.arange(n, 2 * n) * period)
        trace = session_trace([loaded, resting], power)
        vbat = voltage_trace(cell, trace.current_a, period, 0.6)
    rows = ["timestamp (s),battery_voltage (V),thrust,source_file"]
    names = ["battery_thrust_test_40000_20250702_120000.csv", "battery_thrust_test_40000_20250702_120010.csv"]
    for k in range(2 * n):
        rows.append(f"{k * period:.3f},{vbat[k]:.6f},{command[k]:.0f},{names[k // n]}")
    (folder / HOVER_CSV).parent.mkdir(parents=True)
    (folder / HOVER_CSV).write_text("\n".join(rows) + "\n")
    return folder


def test_a_motors_off_test_after_a_motor_test_is_the_recovery(tmp_path):
    """Only the rest that follows a load on the same power-up shows the cell recovering."""
    from skysim.energy.fit_logs import hover_sessions, session_trace
    from skysim.energy.power import build_power

    folder = _session_folder(tmp_path)
    logs = read_hover_logs(folder / HOVER_CSV)
    sessions = hover_sessions(logs, 2.0)
    assert len(sessions) == 1 and len(sessions[0]) == 2
    trace = session_trace(sessions[0], build_power(load_build("cf21_bare")))
    assert not trace.recovery[:100].any() and trace.recovery[100:].all()
    # the voltage rises after the motors stop, which is what the recovery samples show
    assert trace.vbat[105] > trace.vbat[85] + 0.1 and trace.vbat[-1] > trace.vbat[105]


def test_the_recovery_rise_is_the_rc_pairs_relaxation(tmp_path):
    """The rise from the motor test's motors-off tail to the next test's mean is what the RC
    pairs charged under the load give back: sum of r_k dI (1 - exp(-T/tau_k)) exp(-t0/tau_k)
    (1 - mean of exp(-t/tau_k) over the test); a motor test that ends under load has none."""
    from epds.core.cell import load_cell_params
    from skysim.energy.fit import recovery_rise
    from skysim.energy.fit_logs import session_trace
    from skysim.energy.power import build_power

    power = build_power(load_build("cf21_bare"))
    cell = load_cell_params().without_spread()
    trace = session_trace(read_hover_logs(_session_folder(tmp_path) / HOVER_CSV), power)
    loaded = trace.current_a > power.electronics_current_a
    step_a = float(np.mean(trace.current_a[loaded])) - power.electronics_current_a
    load_s, period = np.count_nonzero(loaded) * trace.period_s, trace.period_s
    after_s = (MOTOR_TAIL - 1) * period  # from the load's end to the tail's last reading
    rest_s = np.arange(1, 101) * period  # the recovering test's readings after that one
    expected = sum(r * step_a * (1 - np.exp(-load_s / tau)) * np.exp(-after_s / tau)
                   * (1 - np.mean(np.exp(-rest_s / tau))) for r, tau in cell.rc_pairs)
    rise = recovery_rise(trace, trace.vbat)
    assert expected > 0.01  # the shipped cell visibly recovers after a hover
    # the idle current drains the cell a little while it rests: well under a millivolt here
    assert rise == pytest.approx(expected, abs=0.0015)
    ends_loaded = replace(trace, current_a=np.where(np.arange(len(trace.vbat)) < 100, trace.current_a.max(),
                                                    trace.current_a))
    assert recovery_rise(ends_loaded, trace.vbat) is None
    no_recovery = replace(trace, recovery=np.zeros(len(trace.vbat), dtype=bool))
    assert recovery_rise(no_recovery, trace.vbat) is None


@pytest.mark.parametrize("weighting", ["per_sample", "own_group"])
def test_the_fit_recovers_a_known_cell_from_its_recovery(tmp_path, weighting):
    """Logs made by the shipped cell are fitted back to it, with the recovery as ordinary
    samples or as a data set of its own, and the recovery samples are counted and scored."""
    from skysim.energy.fit_priors import load_priors

    folder = _session_folder(tmp_path)
    priors = load_priors() | {"recovery_weight": weighting}
    metrics = fit_battery(folder, tmp_path / "cell.json", priors=priors)
    assert metrics["n_recovery_samples"] == 100  # every sample of the motors-off test
    assert metrics["rmse_recovery_train_v"] < 0.01
    assert metrics["rmse_hover_train_v"] < 0.01
    # the fitted cell gives back what the known cell did after the load
    (real,), (sim,) = metrics["recovery_rise_real_v"], metrics["recovery_rise_sim_v"]
    assert real > 0.01 and sim == pytest.approx(real, abs=0.003)

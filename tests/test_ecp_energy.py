"""Voltage to current and current to charge: Q = sum(I dt), and the equivalent-circuit inverse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from epds.core.cell import INVERSION_TOLERANCE_A, Cells, CellState, load_cell_params
from epds.core.errors import ConfigError
from epds.core.units import charge_mah
from epds.ecp.energy import energy_model_from_config, logged_state
from test_ecp_support import constant_segment, sample_dataset, tiny_config


@pytest.fixture(scope="module")
def params():
    return load_cell_params(tiny_config().battery_path())


def rest(params, soc) -> CellState:
    return CellState(np.asarray(soc, dtype=float), np.zeros((len(soc), len(params.rc_pairs))))


@settings(max_examples=50, deadline=None)
@given(current=st.floats(0.0, 5.0), samples=st.integers(0, 5000))
def test_energy_of_a_constant_current_is_current_times_time(current, samples):
    dt = 0.1
    assert charge_mah(np.full(samples, current), dt) == pytest.approx(current * samples * dt / 3.6, rel=1e-9, abs=1e-12)


def test_inversion_recovers_a_constant_current_discharge(params):
    cells = Cells(params, 3)
    start = rest(params, [0.95, 0.6, 0.3])
    current = np.array([1.9, 2.4, 0.8])[:, None] * np.ones((1, 600))
    volts, end = cells.simulate(start, current, 0.1)
    assert np.all(np.diff(volts[:, 5:], axis=1) <= 1e-12)
    recovered, end2 = cells.invert(start, volts, 0.1)
    assert np.allclose(recovered, current, rtol=0.0, atol=INVERSION_TOLERANCE_A)
    assert np.allclose(end.soc, end2.soc) and np.allclose(end.v_rc, end2.v_rc)
    charge = charge_mah(recovered[0], 0.1)
    assert charge == pytest.approx(1.9 * 60.0 / 3.6, rel=0.0, abs=INVERSION_TOLERANCE_A * 60.0 / 3.6)


def test_logged_history_calibrates_the_cell_resistance(params):
    truth = Cells(params, 2, resistance_factor=np.array([1.12, 0.9]))
    start = CellState(np.array([0.96, 0.96]), np.array([[-0.015], [0.0]]))
    current = np.concatenate([np.zeros((2, 1)), np.full((2, 60), 1.95)], axis=1)
    volts, end = truth.simulate(start, current, 0.1)
    soc = np.stack([np.r_[start.soc[i], start.soc[i] - np.cumsum(current[i, 1:]) * 0.1 / params.capacity_as]
                    for i in range(2)])
    calibrated = logged_state(params, list(soc), list(current), list(volts), 0.1, (0.5, 2.0), 0.2)
    assert np.allclose(calibrated.cells.resistance_factor, [1.12, 0.9], rtol=0.02)
    future, _ = truth.simulate(end, np.full((2, 200), 2.0), 0.1)
    recovered, _ = calibrated.cells.invert(calibrated.state, future, 0.1)
    assert np.allclose(recovered.mean(axis=1), 2.0, rtol=0.01)


def test_a_history_at_rest_does_not_calibrate_the_resistance(params):
    cells = Cells(params, 1)
    resting = rest(params, [0.9])
    volts, _ = cells.simulate(resting, np.zeros((1, 20)), 0.1)
    calibrated = logged_state(params, [np.full(20, 0.9)], [np.zeros(20)], [volts[0]], 0.1, (0.5, 2.0), 0.2)
    assert calibrated.cells.resistance_factor[0] == 1.0
    recovered, _ = calibrated.cells.invert(calibrated.state, cells.simulate(resting, np.full((1, 30), 1.9), 0.1)[0],
                                           0.1)
    assert np.allclose(recovered, 1.9, rtol=1e-3)


def test_steady_state_inverts_a_long_constant_draw(params):
    cells = Cells(params, 1)
    volts, end = cells.simulate(rest(params, [0.9]), np.full((1, 400), 2.0), 0.1)
    guess = cells.steady_state(volts[:, -1], np.array([2.0]), 40.0)
    assert guess.soc[0] == pytest.approx(end.soc[0], abs=0.01)
    assert np.allclose(guess.v_rc, end.v_rc, rtol=1e-6)


def test_paper_conversion_is_the_linear_regression():
    config = tiny_config()
    paper = energy_model_from_config(config, method="paper")
    volts = np.array([[3.7, 3.8, 3.9]])
    seg = constant_segment(np.full(30, 3.9), config)
    current = paper.currents(volts, paper.initial_state([seg], np.array([2.0])))
    assert np.allclose(current, -6.10 * volts + 24.6)
    with pytest.raises(ConfigError, match="battery or paper"):
        energy_model_from_config(config, method="magic")


def test_energy_of_true_future_vbat_is_close_to_the_logged_charge():
    config = tiny_config()
    model = energy_model_from_config(config)
    errors = []
    for s in sample_dataset().segments:
        k = len(s) // 5
        got = model.energies([s.vbat[k:]], [s.slice(0, k)], np.array([1.93]))[0]
        errors.append(abs(got - s.energy_mah(k)) / s.energy_mah(k))
    assert np.mean(errors) < 0.01

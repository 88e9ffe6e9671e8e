"""Battery, power and charger models against Crazyflie 2.1 figures (shipped fitted parameters)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from epds.core.errors import ConfigError
from epds.core.paths import shipped
from epds.core.cell import DEFAULT_CELL_PARAMS, CellParams, Cells, CellState, load_cell_params
from skysim.energy.bank import CellBank
from skysim.energy.charger import Charger
from skysim.energy.sensor import VoltageSensor
from skysim.energy.power import ThrustTable, fit_power_table, load_power_model

DT = 0.1
CRITICAL_V = 3.0


@pytest.fixture(scope="module")
def cell() -> CellParams:
    return load_cell_params()


@pytest.fixture(scope="module")
def power():
    return load_power_model()


def hover_thrust(power, masses_kg) -> np.ndarray:
    """Per-motor thrusts (N, 4) that hold drones of the given masses in a hover."""
    masses = np.atleast_1d(np.asarray(masses_kg, dtype=float))
    return np.repeat((masses * power.gravity_m_s2 / 4.0)[:, None], 4, axis=1)


def fly(bank: CellBank, power, thrust: np.ndarray, seconds: float):
    """Drive the bank with the power model's current at a fixed thrust; return current and voltage series."""
    volts = bank.terminal_voltage(np.zeros(bank.n))
    currents, voltages = [], []
    for _ in range(int(round(seconds / DT))):
        current = power.current(thrust, volts)
        volts = bank.terminal_voltage(current)
        currents.append(current)
        voltages.append(volts)
        bank.step(current, DT)
    return np.array(currents), np.array(voltages)


def hover_until_critical(cell: CellParams, power, mass_kg: float):
    """Hover from a 4.15 V rest until the loaded voltage reaches 3.0 V; current and voltage series."""
    bank = CellBank(cell.without_spread(), 1, np.random.default_rng(0))
    bank.set_rest_voltage([0], 4.15)
    thrust = hover_thrust(power, mass_kg)
    volts = bank.terminal_voltage(0.0)
    currents, voltages = [], []
    while len(voltages) * DT < 20 * 60:
        current = power.current(thrust, volts)
        volts = bank.terminal_voltage(current)
        if volts[0] <= CRITICAL_V:
            return np.array(currents), np.array(voltages)
        currents.append(current[0])
        voltages.append(volts[0])
        bank.step(current, DT)
    raise AssertionError("the hover never drained the battery")


def endurance_s(cell: CellParams, power, mass_kg: float) -> float:
    return len(hover_until_critical(cell, power, mass_kg)[1]) * DT


def test_hover_of_27g_draws_2_amps_sags_and_lasts_7_minutes(cell, power):
    currents, voltages = hover_until_critical(cell, power, 0.027)
    assert 2.0 <= currents.mean() <= 2.2
    assert 1.7 <= currents[0] and currents[-1] <= 2.6
    settled_sag = 4.15 - voltages[int(5.0 / DT)]
    assert 0.25 <= settled_sag <= 0.4
    assert 6 * 60 <= len(voltages) * DT <= 8 * 60


def test_hover_current_of_a_half_charged_battery_near_3_9_volts(cell, power):
    soc_at_3v9 = np.interp(3.9, cell.ocv_volts, cell.ocv_soc)
    bank = CellBank(cell.without_spread(), 1, np.random.default_rng(0), soc0=soc_at_3v9)
    currents, _ = fly(bank, power, hover_thrust(power, 0.027), 1.0)
    assert 2.0 <= currents[-1, 0] <= 2.2


def test_motors_off_jump_then_slow_recovery(cell, power):
    bank = CellBank(cell.without_spread(), 1, np.random.default_rng(0))
    bank.set_rest_voltage([0], 4.15)
    currents, voltages = fly(bank, power, hover_thrust(power, 0.027), 60.0)
    loaded = voltages[-1, 0]
    idle = power.current(np.zeros((1, 4)), loaded)
    polarised = bank.state.v_rc[0].copy()
    ocv_at_stop = bank.ocv()[0]
    taus = np.array([cell.tau1_s, cell.tau2_s])
    rested = []
    for _ in range(int(10.0 / DT)):
        rested.append(bank.terminal_voltage(idle)[0])
        bank.step(idle, DT)
    rested = np.array(rested)
    assert 0.2 <= rested[0] - loaded <= 0.3
    assert rested[10] > rested[0] and rested[50] > rested[10] and rested[-1] > rested[50]
    # After the jump each RC pair relaxes towards the small idle load's polarisation R I_idle:
    # over 10 s it gives back (v - R I_idle)(1 - exp(-10 / tau)), while the idle draw lowers
    # the open-circuit voltage a little.
    idle_rc = np.array([cell.r1_ohm, cell.r2_ohm]) * idle[0]
    relaxed = float(np.sum((polarised - idle_rc) * (1.0 - np.exp(-(len(rested) - 1) * DT / taus))))
    relaxed -= ocv_at_stop - bank.ocv()[0]
    assert rested[-1] - rested[0] == pytest.approx(relaxed, rel=0.1)
    assert rested[-1] - rested[0] > 0.0


def test_payload_draws_more_current_and_drains_faster(cell, power):
    bank = CellBank(cell.without_spread(), 2, np.random.default_rng(0))
    bank.set_rest_voltage([0, 1], 4.15)
    currents, voltages = fly(bank, power, hover_thrust(power, [0.027, 0.042]), 120.0)
    assert np.all(currents[:, 1] > currents[:, 0] * 1.3)
    assert voltages[-1, 1] < voltages[-1, 0] - 0.05
    assert bank.soc[1] < bank.soc[0]
    assert endurance_s(cell, power, 0.042) < 0.75 * endurance_s(cell, power, 0.027)


def test_soc_and_terminal_voltage_stay_in_range(cell):
    rng = np.random.default_rng(7)
    bank = CellBank(cell, 50, rng, soc0=rng.uniform(0.0, 1.0, 50))
    for _ in range(3000):
        current = rng.uniform(-6.0, 6.0, 50)
        bank.step(current, 1.0)
        soc = bank.soc
        assert np.all((soc >= 0.0) & (soc <= 1.0))
        assert np.all(bank.terminal_voltage(current) <= cell.v_full)
    full = CellBank(cell, 3, np.random.default_rng(1), soc0=1.0)
    charger = Charger()
    everyone = np.ones(3, dtype=bool)
    for _ in range(100):
        current = np.full(3, -2.0)
        assert np.all(full.terminal_voltage(current) <= cell.v_full)
        full.step(current, 1.0)
        charge = charger.charge_current(full.cells, full.state, everyone)
        assert np.all(full.terminal_voltage(charge) <= cell.v_full)
    assert np.all(full.soc == 1.0)


def test_same_seed_gives_the_same_cells_with_a_realistic_spread(cell):
    first = CellBank(cell, 400, np.random.default_rng(42), cycles=0.0)
    second = CellBank(cell, 400, np.random.default_rng(42), cycles=0.0)
    other = CellBank(cell, 400, np.random.default_rng(43), cycles=0.0)
    assert np.array_equal(first.capacity_c, second.capacity_c)
    assert np.array_equal(first.r0_ohm, second.r0_ohm)
    assert not np.array_equal(first.r0_ohm, other.r0_ohm)
    nominal_c = cell.capacity_mah * 3.6
    assert abs(np.std(first.capacity_c / nominal_c) - cell.capacity_rel_std) < 0.3 * cell.capacity_rel_std
    assert abs(np.std(first.r0_ohm / cell.r0_ohm) - cell.r0_rel_std) < 0.3 * cell.r0_rel_std


def test_a_fleet_flies_packs_of_every_age_drawn_with_the_seed(cell):
    """Packs age uniformly between new and the fleet's retirement age: older packs hold less
    charge and have more resistance, at the cell file's per-cycle rates."""
    assert cell.fleet_cycles_max > 0 and cell.cycle_capacity_fade > 0 and cell.cycle_resistance_growth > 0
    first = CellBank(cell, 400, np.random.default_rng(7))
    again = CellBank(cell, 400, np.random.default_rng(7))
    assert np.array_equal(first.cycles, again.cycles) and np.array_equal(first.capacity_c, again.capacity_c)
    assert first.cycles.min() >= 0.0 and first.cycles.max() <= cell.fleet_cycles_max
    assert np.mean(first.cycles) == pytest.approx(cell.fleet_cycles_max / 2, rel=0.1)
    young, old = first.cycles < cell.fleet_cycles_max / 3, first.cycles > 2 * cell.fleet_cycles_max / 3
    assert np.mean(first.capacity_c[old]) < np.mean(first.capacity_c[young])
    assert np.mean(first.r0_ohm[old]) > np.mean(first.r0_ohm[young])
    # one pack at its retirement age, without production spread
    nominal = cell.without_spread()
    new = CellBank(nominal, 1, np.random.default_rng(0), cycles=0.0)
    aged = CellBank(nominal, 1, np.random.default_rng(0), cycles=cell.fleet_cycles_max)
    fade = 1.0 - aged.capacity_c[0] / new.capacity_c[0]
    assert fade == pytest.approx(cell.cycle_capacity_fade * cell.fleet_cycles_max)
    assert 0.1 <= fade <= 0.3  # LiPo packs are retired at about 80 % of their capacity
    assert aged.r0_ohm[0] / new.r0_ohm[0] == pytest.approx(1 + cell.cycle_resistance_growth * cell.fleet_cycles_max)
    # an aged pack sags more under the same current
    assert aged.terminal_voltage(np.array([2.0]))[0] < new.terminal_voltage(np.array([2.0]))[0]
    with pytest.raises(ValueError):
        CellBank(cell, 2, np.random.default_rng(0), cycles=-1.0)


def test_without_spread_draws_the_nominal_new_cell(cell):
    bank = CellBank(cell.without_spread(), 50, np.random.default_rng(3))
    assert np.all(bank.cycles == 0.0)
    assert np.allclose(bank.capacity_c, cell.capacity_mah * 3.6) and np.allclose(bank.r0_ohm, cell.r0_ohm)


def test_rest_voltage_sets_the_open_circuit_voltage(cell):
    bank = CellBank(cell, 4, np.random.default_rng(0))
    bank.set_rest_voltage(np.array([True, False, True, False]), [3.7, 3.95])
    ocv = bank.ocv()
    assert ocv[0] == pytest.approx(3.7) and ocv[2] == pytest.approx(3.95)
    assert ocv[1] == pytest.approx(cell.v_full)


def test_charger_constant_current_then_constant_voltage_reaches_4_15(cell):
    bank = CellBank(cell.without_spread(), 1, np.random.default_rng(0))
    bank.set_rest_voltage([0], 3.0)
    charger = Charger()
    on_pad = np.ones(1, dtype=bool)
    currents, voltages = [], []
    full_at = None
    for second in range(3 * 3600):
        current = charger.charge_current(bank.cells, bank.state, on_pad)
        volts = bank.terminal_voltage(current)
        if full_at is None and charger.is_full(volts)[0]:
            full_at = second
        currents.append(-current[0])
        voltages.append(volts[0])
        if current[0] == 0.0:
            break
        bank.step(current, 1.0)
    currents, voltages = np.array(currents), np.array(voltages)
    cc = np.isclose(currents, charger.params.cc_current_a)
    first_cv = int(np.argmin(cc))
    assert cc[: first_cv].all() and first_cv > 600
    assert full_at is not None and full_at < first_cv
    assert voltages[full_at] >= 4.15
    taper = currents[first_cv:-1]
    assert np.all(np.diff(taper) <= 1e-12) and taper[-1] < 0.2 * charger.params.cc_current_a
    assert np.all(np.abs(voltages[first_cv + 1 : -1] - charger.params.cv_voltage_v) < 0.01)
    assert currents[-1] == 0.0 and bank.soc[0] > 0.97


def test_time_scale_makes_a_3v_cell_recharge_in_150_s(cell):
    real = Charger()
    scale = real.real_charge_seconds(cell) / 150.0
    fast = Charger(time_scale=scale)
    bank = CellBank(cell.without_spread(), 1, np.random.default_rng(0))
    bank.set_rest_voltage([0], 3.0)
    on_pad = np.ones(1, dtype=bool)
    elapsed = 0.0
    first_v = None
    while elapsed < 1000.0:
        current = fast.charge_current(bank.cells, bank.state, on_pad)
        volts = bank.terminal_voltage(current)
        first_v = volts[0] if first_v is None else first_v
        if fast.is_full(volts)[0]:
            break
        bank.step(current, fast.real_seconds(DT, on_pad))
        elapsed += DT
    assert 150.0 * 0.85 <= elapsed <= 150.0 * 1.15
    assert first_v < 3.5
    on_pad_s = real.real_charge_seconds(cell)
    assert 20 * 60 < on_pad_s < real.real_charge_seconds(cell, on_rest_voltage=True)


def test_sensor_reads_adc_steps_and_repeats_with_the_seed(cell):
    volts = np.linspace(3.0, 4.2, 257)
    first = VoltageSensor(cell, np.random.default_rng(5)).read(volts)
    again = VoltageSensor(cell, np.random.default_rng(5)).read(volts)
    counts = first / cell.adc_step_v
    assert np.allclose(counts, np.round(counts), atol=1e-9)
    assert np.array_equal(first, again)
    assert np.all(np.abs(first - volts) <= cell.adc_step_v / 2 + 6 * cell.sensor_noise_std_v)


def write_params(tmp_path: Path, **changes) -> Path:
    values = json.loads(shipped(*DEFAULT_CELL_PARAMS).read_text())
    for name, value in changes.items():
        if value is None:
            values.pop(name)
        else:
            values[name] = value
    path = tmp_path / "cell.json"
    path.write_text(json.dumps(values))
    return path


@pytest.mark.parametrize(
    "changes, field",
    [
        ({"r0_ohm": None}, "r0_ohm"),
        ({"capacity_mah": None}, "capacity_mah"),
        ({"r1_ohm": -0.01}, "r1_ohm"),
        ({"r0_ohm": -0.1}, "r0_ohm"),
        ({"ocv_volts": [3.0, 3.7, 3.6, 3.9, 4.0, 4.05, 4.1, 4.12, 4.14, 4.16, 4.18, 4.2]}, "ocv_volts"),
        ({"ocv_soc": [0.0, 0.5, 0.3, 1.0], "ocv_volts": [3.0, 3.8, 3.9, 4.2]}, "ocv_soc"),
        ({"capacitance": 3.0}, "capacitance"),
        ({"tau1_s": "fast"}, "tau1_s"),
    ],
)
def test_malformed_parameter_file_names_field_and_file(tmp_path, changes, field):
    path = write_params(tmp_path, **changes)
    with pytest.raises(ConfigError) as error:
        load_cell_params(path)
    message = str(error.value)
    assert f"'{field}'" in message and str(path) in message


def test_power_model_reproduces_the_bitcraze_thrust_stand(power):
    shipped = json.loads((Path(__file__).resolve().parents[1] / "data" / "power" / "cf21_power.json").read_text())
    refit = fit_power_table(power.table)
    assert refit["motor_power_w_per_g"] == pytest.approx(shipped["motor_power_w_per_g"], rel=1e-5)
    assert refit["fit_r2_current"] > 0.99
    table: ThrustTable = power.table
    grams = table.thrust_g[:, None] * power.gravity_m_s2 / 1000.0 / 4.0
    predicted = power.current(np.repeat(grams, 4, axis=1), table.voltage_v)
    assert np.sqrt(np.mean((predicted - table.current_a) ** 2)) < 0.03


def test_current_rises_as_the_battery_sags(power):
    thrust = hover_thrust(power, [0.027, 0.027, 0.027])
    currents = power.current(thrust, np.array([4.1, 3.7, 3.3]))
    assert currents[0] < currents[1] < currents[2]
    power_w = (currents - power.electronics_current_a) * np.array([4.1, 3.7, 3.3])
    assert np.allclose(power_w, power_w[0])
    assert power.current(np.zeros((1, 4)), 4.0)[0] == pytest.approx(power.electronics_current_a)


def test_a_constant_current_in_closed_form_is_the_step_repeated(cell):
    cells = Cells(cell, 3, resistance_factor=np.array([0.9, 1.0, 1.2]))
    start = CellState(np.array([0.2, 0.5, 0.9]), np.array([[0.01], [0.0], [-0.02]]))
    current = np.array([-0.5, -0.3, 1.8])
    soc, v_rc = cells.hold_current(start, current, 1.2, 40)
    state = start
    for k in range(40):
        state = cells.step(state, current, 1.2)
        assert np.allclose(soc[k], state.soc, atol=1e-12) and np.allclose(v_rc[k], state.v_rc, atol=1e-12)


@pytest.mark.parametrize("below_full_mah", [2.0, 12.0, 120.0])
def test_the_charge_time_is_the_charger_stepped_period_by_period(cell, below_full_mah):
    charger = Charger(time_scale=11.6)
    cells = Cells(cell.without_spread(), 1)
    state = cells.at_rest(cell.soc_at_ocv(4.15) - below_full_mah * 3.6 / cell.capacity_as)
    on_pad = np.ones(1, dtype=bool)
    periods = 0
    while True:
        current = charger.charge_current(cells, state, on_pad)
        state = cells.step(state, current, 0.1 * charger.time_scale)
        periods += 1
        if charger.is_full(cells.ocv(state))[0]:
            break
    start = cells.at_rest(cell.soc_at_ocv(4.15) - below_full_mah * 3.6 / cell.capacity_as)
    assert charger.charge_duration_s(cells, start, 0.1)[0] == pytest.approx(periods * 0.1, abs=1e-9)

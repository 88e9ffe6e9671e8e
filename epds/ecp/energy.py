"""From a vbat sequence to the charge a segment draws: I = func(Vbat), Q = sum(I dt).

The paper converts voltage to current with a linear regression, I = -6.10 V + 24.6, fitted
on Bitcraze's thrust-stand table. That table was measured on a lab supply, so its voltage
falls with current because of the supply cable, not because of a battery: on a real cell the
regression is not physical (at 3.9 V it gives 0.8 A, at 3.7 V 2.0 A, whatever the drone
does). It is kept as the ``paper`` option for comparison.

The default inverts the battery's equivalent circuit, V = OCV(SOC) - I R0(SOC) - V_rc, step by
step: given the cell's state at the start of the prediction and each predicted voltage, the
current is the one that, drawn for one period, leaves that voltage at the terminals. The
state (charge, polarisation) comes from the logged state of charge and current when the
telemetry has them; otherwise from vbat alone, assuming the flight current has been steady.
The circuit and its parameters are the simulator's own (:mod:`epds.core.cell`, the fitted
``data/battery/cf21_default.json``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from epds.core.cell import CellParams, Cells, CellState, load_cell_params, rc_response
from epds.core.errors import ConfigError
from epds.core.units import charge_mah


@dataclass(frozen=True)
class Calibrated:
    """Cells calibrated on their logged histories, and their state at the end of those histories."""

    cells: Cells
    state: CellState


def logged_state(params: CellParams, soc: Sequence[np.ndarray], current_a: Sequence[np.ndarray],
                 vbat: Sequence[np.ndarray], dt_s: float, factor_bounds: tuple[float, float],
                 min_current_a: float = 0.0) -> Calibrated:
    """The cells at the end of logged histories (one array per cell) of SOC, current and vbat.

    Cells differ (the simulator draws each drone's resistance around the nominal one), so the
    history calibrates this cell. With V_rc the logged current filtered through the nominal
    RC pairs from rest, three numbers per cell are fitted by least squares to
    OCV(SOC) - vbat = f (I R0(SOC) + V_rc) + a exp(-t / tau1) + b:
    the resistance factor f, the polarisation ``a`` the cell carried at the start of the
    history (after a charge it is negative) and an offset ``b`` the nominal OCV curve does not
    explain. A history that never drew ``min_current_a`` says nothing about the resistance:
    its factor stays 1. Histories of different lengths are aligned at their ends; the samples
    before a short history's start carry no current and no weight.
    """
    n = len(soc)
    k = max(len(x) for x in soc)
    pad = np.array([k - len(x) for x in soc])
    live = np.arange(k)[None, :] >= pad[:, None]

    def aligned(arrays: Sequence[np.ndarray]) -> np.ndarray:
        out = np.empty((n, k))
        for row, values, before in zip(out, arrays, pad):
            row[before:] = values
            row[:before] = values[0]
        return out

    nominal = Cells(params, n)
    soc_k, volts = aligned(soc), aligned(vbat)
    current = np.where(live, aligned(current_a), 0.0)
    v_rc = rc_response(current, nominal.rc_r_ohm[0], nominal.rc_tau_s, dt_s)
    drop = current * params.r0_ohm * params.r0_factor(soc_k) + v_rc.sum(axis=2)
    sag = params.ocv(soc_k) - volts
    decay = np.exp(-dt_s / nominal.rc_tau_s)
    steps_in = np.arange(k)[None, :] - pad[:, None] + 1
    carried = np.where(live, decay[0] ** np.maximum(steps_in, 0), 0.0)
    calibrate = np.max(np.abs(np.where(live, current, 0.0)), axis=1) >= max(min_current_a, 1e-12)
    target = np.where(live, sag - np.where(calibrate[:, None], 0.0, drop), 0.0)
    columns = np.stack([np.where(live & calibrate[:, None], drop, 0.0), carried, live.astype(float)], axis=2)
    factor, start, offset = _least_squares(columns, target, calibrate, live.sum(axis=1))
    clipped = np.clip(factor, *factor_bounds)
    offset = offset + (factor - clipped) * drop[:, -1]
    v_end = clipped[:, None] * v_rc[:, -1, :]
    v_end[:, 0] += start * carried[:, -1]
    cells = Cells(params, n, resistance_factor=clipped, v_offset=offset)
    return Calibrated(cells, CellState(soc_k[:, -1].copy(), v_end))


def _least_squares(columns: np.ndarray, target: np.ndarray, calibrate: np.ndarray, rows: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per cell, the least-squares (factor, start, offset) of :func:`logged_state`, for all cells
    at once: the minimum-norm solution through each cell's singular values, cut where
    ``numpy.linalg.lstsq`` cuts them. A cell that is not calibrated has no factor column (its
    factor is 1); one with fewer samples than unknowns is solved alone."""
    n, k, _ = columns.shape
    u, sing, vt = np.linalg.svd(columns, full_matrices=False)
    cut = sing > np.finfo(float).eps * k * sing[:, :1]
    coefficients = np.where(cut, np.einsum("nki,nk->ni", u, target) / np.where(cut, sing, 1.0), 0.0)
    solution = np.einsum("nji,nj->ni", vt, coefficients)
    for c in np.flatnonzero(rows < 3):
        live = slice(k - int(rows[c]), k)
        used = [0, 1, 2] if calibrate[c] else [1, 2]
        used = used[:int(rows[c])]
        solution[c] = 0.0
        solution[c, used] = np.linalg.lstsq(columns[c, live][:, used], target[c, live], rcond=None)[0]
    factor = np.where(calibrate, solution[:, 0], 1.0)
    return factor, solution[:, 1], solution[:, 2]


@dataclass(frozen=True)
class EnergyModel:
    """Charge (mAh) of predicted vbat sequences, by the battery circuit or the paper's line."""

    cell: CellParams
    method: str
    period_s: float
    paper_slope_a_per_v: float
    paper_intercept_a: float
    state_source: str
    anchor_samples: int
    factor_bounds: tuple[float, float]
    calibration_min_current_a: float

    def initial_state(self, histories: Sequence, nominal_current_a: np.ndarray) -> Calibrated:
        """The cells at the end of each history (cleaned Segments), see the module docstring."""
        k = self.anchor_samples
        if self._logged(histories):
            return logged_state(self.cell, [h.column("soc") for h in histories],
                                [h.column("current_a") for h in histories], [h.vbat for h in histories],
                                self.period_s, self.factor_bounds, self.calibration_min_current_a)
        anchor = np.array([float(np.mean(h.vbat[-k:])) for h in histories])
        loaded_s = np.array([len(h.vbat) * self.period_s for h in histories])
        cells = Cells(self.cell, len(histories))
        return Calibrated(cells, cells.steady_state(anchor, nominal_current_a, loaded_s))

    def _logged(self, histories: Sequence) -> bool:
        return self.state_source == "auto" and all(h.has("soc") and h.has("current_a") for h in histories)

    def state_kind(self, histories: Sequence) -> str:
        """Which information the initial state is built from, for reports."""
        return "logged soc and current" if self._logged(histories) else "vbat with steady nominal current"

    def currents(self, vbat: np.ndarray, start: Calibrated) -> np.ndarray:
        """Current (N, T) for predicted voltages (N, T), from the calibrated cells' state."""
        vbat = np.atleast_2d(vbat)
        if self.method == "paper":
            return self.paper_slope_a_per_v * vbat + self.paper_intercept_a
        return start.cells.invert(start.state, vbat, self.period_s)[0]

    def energies(self, sequences: Sequence[np.ndarray], histories: Sequence,
                 nominal_current_a: np.ndarray) -> list[float]:
        """mAh of each predicted sequence (ragged), each continuing its own history."""
        if not sequences:
            return []
        state = self.initial_state(histories, nominal_current_a)
        longest = max(len(s) for s in sequences)
        out = []
        if longest == 0:
            return [0.0] * len(sequences)
        padded = np.empty((len(sequences), longest))
        for row, seq, history in zip(padded, sequences, histories):
            row[:len(seq)] = seq
            row[len(seq):] = seq[-1] if len(seq) else history.vbat[-1]
        current = self.currents(padded, state)
        for row, seq in zip(current, sequences):
            out.append(charge_mah(row[:len(seq)], self.period_s))
        return out


def energy_model_from_config(config, method: str | None = None) -> EnergyModel:
    """The energy model the configuration describes (``method`` overrides its choice)."""
    e = config.energy
    method = method or e["method"]
    if method not in ("battery", "paper"):
        raise ConfigError(f"energy method '{method}' is unknown; choose battery or paper")
    return EnergyModel(cell=load_cell_params(config.battery_path()), method=method,
                       period_s=config.data["period_s"], paper_slope_a_per_v=e["paper_slope_a_per_v"],
                       paper_intercept_a=e["paper_intercept_a"], state_source=e["state"],
                       anchor_samples=e["anchor_samples"],
                       factor_bounds=(e["resistance_factor_min"], e["resistance_factor_max"]),
                       calibration_min_current_a=e["calibration_min_current_a"])

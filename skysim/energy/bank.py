"""The fleet's cells: one :class:`~epds.core.cell.Cells` drawn around the shipped parameters,
with their state, stepped in place.

No two packs of a fleet are alike. Each drone's pack differs from the nominal cell by a
production spread (relative standard deviations of capacity and resistance) and by its age:
a number of full cycles drawn uniformly between new and ``fleet_cycles_max``, as in a fleet
that retires its packs at the end of their life and so flies every age at once. Ageing takes
capacity away and adds resistance at the cell file's per-cycle rates (:meth:`CellParams.aged`).
The draws come from a seeded generator in a fixed order (capacity, resistance, cycles), so the
same seed gives the same fleet. The equations are the foundation's (:mod:`epds.core.cell`);
this class only keeps the state of the cells the simulator flies. All state is held in numpy
arrays of length N (one entry per drone), so a fleet costs the same number of Python calls as
one drone.
"""

from __future__ import annotations

import numpy as np

from epds.core.cell import SPREAD_CLIP_SIGMA, CellParams, Cells, CellState


class CellBank:
    """N cells drawn from one CellParams; positive current discharges."""

    def __init__(self, params: CellParams, n: int, rng: np.random.Generator, soc0: float | np.ndarray = 1.0,
                 cycles: float | np.ndarray | None = None):
        """``cycles`` gives each pack's age in full cycles; by default it is drawn (see the module)."""
        if n < 1:
            raise ValueError("a CellBank needs at least one cell")
        capacity_z = np.clip(rng.standard_normal(n), -SPREAD_CLIP_SIGMA, SPREAD_CLIP_SIGMA)
        resistance_z = np.clip(rng.standard_normal(n), -SPREAD_CLIP_SIGMA, SPREAD_CLIP_SIGMA)
        drawn_cycles = rng.uniform(0.0, params.fleet_cycles_max, n)
        ages = np.broadcast_to(np.asarray(drawn_cycles if cycles is None else cycles, dtype=float), (n,))
        if not np.all(np.isfinite(ages)) or np.any(ages < 0.0):
            raise ValueError("cycles must be finite and not negative")
        self.cycles = ages.copy()
        capacity_left, resistance_gain = params.aged(self.cycles)
        self.cells = Cells(params, n,
                           capacity_as=params.capacity_as * (1.0 + params.capacity_rel_std * capacity_z) * capacity_left,
                           resistance_factor=(1.0 + params.r0_rel_std * resistance_z) * resistance_gain)
        soc = np.broadcast_to(np.asarray(soc0, dtype=float), (n,))
        if not np.all(np.isfinite(soc)) or np.any((soc < 0.0) | (soc > 1.0)):
            raise ValueError("soc0 must lie in [0, 1]")
        self.state = self.cells.at_rest(soc)
        self._decay: dict[float, np.ndarray] = {}

    @property
    def params(self) -> CellParams:
        return self.cells.params

    @property
    def n(self) -> int:
        return self.cells.n

    @property
    def r0_ohm(self) -> np.ndarray:
        """Each cell's ohmic resistance at full charge (its drawn spread around the nominal)."""
        return self.cells.r0_ohm

    @property
    def capacity_c(self) -> np.ndarray:
        """Each cell's capacity in coulombs."""
        return self.cells.capacity_as

    @property
    def soc(self) -> np.ndarray:
        """State of charge of each cell, in [0, 1]."""
        return self.state.soc.copy()

    def ocv(self) -> np.ndarray:
        """Open-circuit (fully rested) voltage of each cell at its present charge."""
        return self.cells.ocv(self.state)

    def ohmic_resistance(self) -> np.ndarray:
        """Each cell's R0 at its present charge (higher towards empty)."""
        return self.cells.ohmic_resistance(self.state.soc)

    def polarisation_v(self) -> np.ndarray:
        """Total voltage across the RC pairs (positive after discharge, negative after charge)."""
        return self.state.polarisation_v

    def terminal_voltage(self, current_a) -> np.ndarray:
        """Voltage at the cell's terminals while ``current_a`` flows, in [0, v_full] (held there
        by ``minimum``/``maximum``: the numbers of ``clip``, faster on a fleet's small arrays)."""
        return np.minimum(np.maximum(self.cells.terminal_voltage(self.state, current_a), 0.0), self.params.v_full)

    def step(self, current_a, dt_s) -> None:
        """Advance ``dt_s`` seconds (scalar or per cell) with ``current_a`` held constant.

        A fleet steps by its telemetry period (on a pad, scaled by the charger's time scale):
        for one finite current per cell and positive finite periods, the step goes straight to
        the cells' equations (:meth:`Cells.step` without its checks of every argument), the RC
        pairs' decay over one period for all cells worked out once."""
        decay = self._checked_decay(current_a, dt_s)
        if decay is None:
            self.state = self.cells.step(self.state, current_a, dt_s)
        else:
            self.state = self.cells.advance_checked_inputs(self.state, current_a, dt_s, decay)

    def _checked_decay(self, current_a, dt_s) -> np.ndarray | None:
        """The RC pairs' decay (n, pairs) over ``dt_s``, or None where the arguments need
        :meth:`Cells.step`'s checks (not one finite current per cell and positive finite periods)."""
        n = self.n
        if not (isinstance(current_a, np.ndarray) and current_a.shape == (n,)
                and np.count_nonzero(np.isfinite(current_a)) == n):
            return None
        tau = self.cells.rc_tau_s[None, :]
        if isinstance(dt_s, float) and 0.0 < dt_s < np.inf:
            decay = self._decay.get(dt_s)
            if decay is None:
                decay = self._decay[dt_s] = np.exp(-np.full(n, dt_s)[:, None] / tau)
            return decay
        if (isinstance(dt_s, np.ndarray) and dt_s.shape == (n,)
                and np.count_nonzero(np.isfinite(dt_s) & (dt_s > 0.0)) == n):
            return np.exp(-dt_s[:, None] / tau)
        return None

    def set_rest_voltage(self, cells, volts) -> None:
        """Put the chosen cells (boolean mask or indices) at rest at the given open-circuit voltage."""
        index = np.arange(self.n)[np.asarray(cells)] if np.asarray(cells).dtype == bool else np.asarray(cells, dtype=int)
        target = np.broadcast_to(np.asarray(volts, dtype=float), index.shape)
        soc, v_rc = self.state.soc.copy(), self.state.v_rc.copy()
        soc[index] = np.interp(target, self.params.ocv_volts, self.params.ocv_soc)
        v_rc[index] = 0.0
        self.state = CellState(soc, v_rc)

"""A logged cell's charge, from its readings: at rest, or from the reading it ends on.

The fit starts the traces it has not seen from these, and so do the log replay and the
validation against real logs: one rule for where a real log's cell starts.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq

from epds.core.cell import CellParams, voltage_trace
from skysim.energy.fit_logs import Trace


def soc_from_rest(params: CellParams, rest_v: float, electronics_a: float) -> float:
    """Charge of a cell resting at ``rest_v`` while the electronics draw their idle current."""
    soc = float(np.interp(rest_v, params.ocv_volts, params.ocv_soc))
    for _ in range(2):
        ocv = rest_v + electronics_a * params.r0_ohm * float(params.r0_factor(soc))
        soc = float(np.interp(ocv, params.ocv_volts, params.ocv_soc))
    return soc


def soc_from_final_rest(params: CellParams, trace: Trace) -> float:
    """Initial charge whose simulated final sample equals the measured one (the test's last, rested reading)."""

    def mismatch(soc0: float) -> float:
        return float(voltage_trace(params, trace.current_a, trace.period_s, soc0)[-1] - trace.vbat[-1])

    low, high = mismatch(0.0), mismatch(1.0)
    if low >= 0.0:
        return 0.0
    if high <= 0.0:
        return 1.0
    return float(brentq(mismatch, 0.0, 1.0, xtol=1e-9))


def held_out_soc0(params: CellParams, trace: Trace, electronics_a: float) -> float:
    """The initial charge of a trace the fit has not seen: from its first rested reading when it
    has one, else from its final reading."""
    if np.isfinite(trace.rest_v):
        return soc_from_rest(params, trace.rest_v, electronics_a)
    return soc_from_final_rest(params, trace)

"""The vbat reading the Crazyflie firmware reports: a little noise, then the ADC's quantisation."""

from __future__ import annotations

import numpy as np

from epds.core.cell import CellParams


class VoltageSensor:
    """Readings of terminal voltages with the ADC step and noise of the cell parameters."""

    def __init__(self, params: CellParams, rng: np.random.Generator):
        self.step_v = params.adc_step_v
        self.noise_std_v = params.sensor_noise_std_v
        self._rng = rng

    def read(self, v_terminal) -> np.ndarray:
        """Quantised reading of each terminal voltage (multiples of the ADC step; ``rint`` is
        ``round`` to whole steps without its wrapper)."""
        volts = np.asarray(v_terminal, dtype=float)
        noisy = volts + self._rng.normal(0.0, self.noise_std_v, size=volts.shape)
        return np.rint(noisy / self.step_v) * self.step_v

"""The fleet's telemetry rows: at each telemetry instant, one row per logging drone, taken
from the fleet's state, its energy system and its flight plans, into the
:class:`~skysim.flight.telemetry_log.TelemetryLog`.
"""

from __future__ import annotations

import numpy as np

from skysim.energy.system import EnergySystem
from skysim.flight.departures import Departures
from skysim.flight.fleet_state import FLYING, WRECKED, FleetState
from skysim.flight.plan import Leg, ReferenceTracker
from skysim.flight.telemetry_log import TelemetryLog
from skysim.world.wind import WindField


class TelemetrySampler:
    """Rows of the drones in ``state`` into ``log``."""

    def __init__(self, state: FleetState, log: TelemetryLog, energy: EnergySystem, tracker: ReferenceTracker,
                 departures: Departures, wind: WindField):
        self.state = state
        self.log = log
        self.energy = energy
        self.tracker = tracker
        self.departures = departures
        self.wind = wind
        self._wind_now: tuple[int, np.ndarray, np.ndarray] | None = None

    def saw_wind(self, drones: np.ndarray, wind: np.ndarray) -> None:
        """The wind the controller update of this instant worked out at ``drones``, kept for
        their row (the field is a pure function of time and position)."""
        self._wind_now = (self.state.step_count, drones, wind)

    def record(self) -> None:
        """Log this instant's row of every logging drone that is not wrecked."""
        state = self.state
        rows = np.flatnonzero(state.logging & (state.mode != WRECKED))
        if rows.size == 0:
            return
        t = state.now
        energy = self.energy
        self.log.record(t, rows, flight_id=state.flight_id[rows], segment=state.segment[rows],
                        pos=state.pos[rows], vel=state.vel[rows], rot=state.rot[rows],
                        vbat=energy.read_vbat(rows), v_terminal=energy.v_terminal[rows],
                        current=energy.current[rows], soc=energy.bank.state.soc[rows], charging=energy.charging[rows],
                        payload_g=state.payload_g[rows], wind=self._logged_wind(t, rows),
                        course=state.course[rows], distance=state.distance[rows],
                        places=[self._where(int(d)) for d in rows])

    def _logged_wind(self, t: float, rows: np.ndarray) -> np.ndarray:
        """The wind at the logged drones: this controller update's, when it was worked out for
        the same drones at this instant."""
        if self._wind_now is not None:
            step, drones, wind = self._wind_now
            if step == self.state.step_count and len(drones) == len(rows) and np.count_nonzero(drones != rows) == 0:
                return wind
        return self.wind.velocity(t, self.state.pos[rows])

    def _where(self, drone: int) -> tuple[str, str, str]:
        """(location role, location, phase) of a drone for its telemetry row."""
        if self.state.mode[drone] == FLYING:
            leg: Leg = self.tracker.leg(drone)
            phase = "descend" if leg.phase == "landing" else leg.phase
            return leg.loc_role, leg.location, phase
        phase = "charging" if self.energy.charging[drone] else "landed"
        role = "start" if self.departures.waiting(drone) else "destination"
        return role, self.state.node[drone] or "", phase

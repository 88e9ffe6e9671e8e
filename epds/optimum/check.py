"""The replay check: a schedule flown by the delivery simulation itself.

The scheduled requests are composed with their chosen paths (:func:`epds.composition.compose`)
and run through :class:`~epds.simulation.scheduler.Scheduler` in the ``oracle`` regime, on a
fresh replay with the same seed, with a control center that grants each request the
schedule's take-off (never before the drone is ready, nor in the past) and pad. The flights,
stays, pad rules and delivery times are then the simulation's, not the solver's: the check
passes when no drone hovers or fails and every delivery time equals the schedule's.
"""

from __future__ import annotations

import time
from collections.abc import Mapping

from epds.composition import ControlCenter, Regime, compose
from epds.composition.control_center import _Request
from epds.definitions import ReservationError
from epds.network import SkywayNetwork
from epds.optimum.options import Instance
from epds.optimum.solver import OptimumResult
from epds.planning import evaluate_path
from epds.replay import ReplayBackend
from epds.simulation import DELIVERED, SimulationResult, collect
from epds.simulation.scheduler import Scheduler

TOLERANCE_S = 1e-6
"""How far a replayed time may lie from the schedule's."""


class ReplayMismatch(RuntimeError):
    """The simulation did not fly the schedule as the solver computed it: a bug in one of them."""


class ScheduleCenter(ControlCenter):
    """The ``oracle`` control center granting each request from a schedule: ``planned`` maps
    (drone, node) to the take-off for that node and the pad there."""

    def __init__(self, network: SkywayNetwork, planned: Mapping[tuple[int, str], tuple[float, int]]):
        super().__init__(network, Regime.ORACLE)
        self.planned = dict(planned)

    def _slot(self, node: str, request: _Request, now_s: float) -> tuple[int, float]:
        takeoff, pad = self.planned[request.drone, node]
        return pad, max(now_s, request.ready_s, takeoff)

    def _takeoff_s(self, request: _Request, free_s: float, now_s: float) -> float:
        return max(super()._takeoff_s(request, free_s, now_s), self.planned[request.drone, request.node][0])


def replay(result: OptimumResult, instance: Instance, *, approach_name: str = "optimum") -> SimulationResult:
    """Fly the result's schedule (any with its ``delivered`` outcomes) in the delivery simulation;
    raise :class:`ReplayMismatch` unless it flies exactly as scheduled."""
    network, settings = instance.network, instance.settings
    delivered = result.delivered
    requests = [o.request for o in delivered]
    plans = {o.request.id: evaluate_path(network, o.path, speed=settings.speed_mps,
                                         recharge_rate=settings.drone.recharge_rate_mah_per_s,
                                         payload_g=o.request.payload_g) for o in delivered}
    initial = compose(requests, network, plans, speed=settings.speed_mps, drone=settings.drone,
                      recharge_at_destination=settings.recharge_at_destination)
    planned = {(o.request.id, leg.dst): (leg.takeoff_s, leg.pad) for o in delivered for leg in o.legs}
    backend = ReplayBackend(network, speed_mps=settings.speed_mps, seed=settings.seed)
    started = time.perf_counter()
    run = Scheduler(network, settings, Regime.ORACLE, backend, None, initial,
                    center=ScheduleCenter(network, planned))
    try:
        run.run()
    except ReservationError as error:
        raise ReplayMismatch(f"the simulation could not reserve the schedule's pads: {error}") from error
    flown = collect(run, requests, approach_name, started)
    problems = differences(result, flown)
    if problems:
        shown = "; ".join(problems[:5]) + (f"; and {len(problems) - 5} more" if len(problems) > 5 else "")
        raise ReplayMismatch(f"the simulation flew the schedule differently: {shown}")
    return flown


def differences(result: OptimumResult, flown: SimulationResult) -> list[str]:
    """Where the simulation's flights differ from the schedule: failures, hovers, times, pads."""
    found = []
    by_id = {o.request.id: o for o in flown.outcomes}
    for planned in result.delivered:
        rid = planned.request.id
        real = by_id.get(rid)
        if real is None or real.status != DELIVERED:
            found.append(f"request {rid} was not delivered ({'not flown' if real is None else real.message})")
            continue
        if real.hover_s > 1e-9:
            found.append(f"request {rid} hovered {real.hover_s:.3f} s")
        if abs(real.delivery_s - planned.delivery_s) > TOLERANCE_S:
            found.append(f"request {rid} was delivered in {real.delivery_s:.6f} s, not {planned.delivery_s:.6f} s")
        if len(real.legs) != len(planned.legs):
            found.append(f"request {rid} flew {len(real.legs)} legs, not {len(planned.legs)}")
            continue
        for leg, want in zip(real.legs, planned.legs):
            if leg.pad != want.pad or abs(leg.takeoff_s - want.takeoff_s) > TOLERANCE_S \
                    or abs(leg.landing_s - want.landing_s) > TOLERANCE_S:
                found.append(f"request {rid} flew {leg.src}-{leg.dst} at {leg.takeoff_s:.6f}-{leg.landing_s:.6f} s "
                             f"on pad {leg.pad}, not {want.takeoff_s:.6f}-{want.landing_s:.6f} s on pad {want.pad}")
    return found

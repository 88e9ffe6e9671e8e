"""The online re-optimiser: the CP-SAT schedule of :mod:`epds.optimum.solver` solved again at
each event over the requests not yet flown, with the stays the information regime knows
(approaches ``online/oracle`` and ``online/landing-report``).

Events are the releases of requests and, under ``landing-report``, the landings (when a stay
becomes known). At each event time ``t`` the model holds every released request not yet
delivered, in the free order (:data:`~epds.optimum.solver.FREE`):

- a leg that took off before ``t`` is frozen: a landed one's pad interval is held as it was
  (its drawn flight and stay, which the center knows once it landed), and so is an airborne
  one's under ``oracle``. Under ``landing-report`` an airborne leg's landing is a fact of
  physics the center does not yet know: it stays in the model with the planned flight
  (``network.flight_s``) and the planned stay (the recharge of ``network.energy_mah``), taking
  off no earlier than it did (later only where its planned landing meets a stay known to be
  held, so that the model stays feasible);
- a request that has taken off keeps its path; one that has not may take any of its options
  (:func:`~epds.optimum.options.build_instance`), taking off no earlier than ``t``;
- requests not yet released are not known.

The take-offs the solve plans before the next event are committed and flown with the true
durations (the replay's draws, the instance's legs): each takes off at its planned time or
later, once its drone is ready and its drawn landing finds a pad free for the drawn stay (the
lowest-numbered such pad), so a plan made on an estimate that proves wrong waits on the
ground and never lands on a held pad. That wait is judged on the drawn durations of the legs
committed so far, some still in the air: the center is credited with seeing, at a take-off,
whether its pad will be free, where a real landing-report center would sometimes have the
drone hover instead (no hover is ever flown here). The realised schedule is then flown by the delivery
simulation itself (:func:`epds.optimum.check.replay`: the scheduler with a
:class:`~epds.optimum.check.ScheduleCenter`), which checks that it flies exactly so.

Under ``oracle`` with every request released at once (the default) there is one event, and
the schedule is the offline optimum's integer schedule (:func:`~epds.optimum.solver.solve_optimum`,
same limits), flown from its integer take-offs (a drawn stay that ends within a step after the
next landing on its pad delays that landing as much): the same paths and, up to the model's
rounding (at most 2 steps a leg), the same average as ``epds optimum``, exact, not a result of
re-optimising. Each solve searches with one worker under ``online_work_limit`` and
``online_conflict_limit`` (``configs/optimum.toml``), so a run repeats exactly; the wall time
of every solve is kept, and counted in the run's scheduling time.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace

from epds.backend import FlightBackend
from epds.composition import Regime, approach
from epds.composition.approaches import ONLINE_REGIMES, REPLAY_ONLY_REASON
from epds.core.errors import ConfigError
from epds.definitions import ER
from epds.network import SkywayNetwork
from epds.optimum.check import replay
from epds.optimum.config import OptimumConfig, load_optimum_config
from epds.optimum.options import Instance, Leg, PathOption, build_instance
from epds.optimum.solver import FREE, _failed, leg_record, solve_steps
from epds.replay import ReplayBackend
from epds.simulation import DELIVERED, SimulationResult, SimulationSettings, summarise
from epds.simulation.results import Outcome, outcome


@dataclass(frozen=True)
class _Flown:
    """One committed leg as it happens: the drawn flight and stay, its pad."""

    takeoff_s: float
    landing_s: float
    stay_s: float
    pad: int


@dataclass(frozen=True)
class OnlineSchedule:
    """The realised schedule (each request's outcome, as the simulation must fly it) and the
    wall time of each solve, in order."""

    outcomes: tuple[Outcome, ...]
    solve_s: tuple[float, ...]

    @property
    def delivered(self) -> tuple[Outcome, ...]:
        return tuple(o for o in self.outcomes if o.status == DELIVERED)


def online_config(config: OptimumConfig) -> OptimumConfig:
    """The solver's settings for one re-solve: one worker and the online work and conflict
    limits, both deterministic, so that a run repeats exactly."""
    return replace(config, workers=1, work_limit=config.online_work_limit,
                   conflict_limit=config.online_conflict_limit)


def reoptimise(instance: Instance, config: OptimumConfig, regime: Regime) -> OnlineSchedule:
    """The schedule the re-optimiser flies for the instance under ``regime`` (module docstring);
    ``config`` is used as it is (see :func:`online_config`)."""
    if regime not in ONLINE_REGIMES:
        raise ConfigError(f"the online re-optimiser runs under {', '.join(map(str, ONLINE_REGIMES))}, not {regime}")
    return _Rollout(instance, config, regime).run()


class _Rollout:
    """The rolling horizon: what has been committed, and the solve at each event."""

    def __init__(self, instance: Instance, config: OptimumConfig, regime: Regime):
        self.instance, self.config, self.regime = instance, config, regime
        self.network, self.settings = instance.network, instance.settings
        self.requests = {r.id: r for r in instance.scheduled}
        self.chosen: dict[int, int] = {}
        self.flown: dict[int, list[_Flown]] = {rid: [] for rid in self.requests}
        self.pads: dict[tuple[str, int], list[tuple[float, float]]] = {}
        self.solves: list[float] = []
        self.shortest_hold_s = config.resolution_s
        """A zero-length stay (no recharge at the destination) still holds its pad one step, as in the model."""

    def run(self) -> OnlineSchedule:
        releases = sorted({r.release_s for r in self.requests.values()})
        t = releases[0] if releases else math.inf
        while math.isfinite(t):
            plan = self._solve(t)
            next_release = next((r for r in releases if r > t), math.inf)
            t = self._commit(plan, t, next_release)
        outcomes = {rid: self._outcome(rid) for rid in self.requests}
        failed = {f.request.id: _failed(f) for f in self.instance.undeliverable}
        every = tuple(outcomes.get(r.id) or failed[r.id] for r in self.instance.requests
                      if r.id in outcomes or r.id in failed)
        return OnlineSchedule(every, tuple(self.solves))

    def _legs(self, rid: int, option: int) -> tuple[Leg, ...]:
        return self.instance.options[rid][option].legs

    def _open(self, t: float) -> list[ER]:
        """The released requests with a leg not yet committed or, under ``landing-report``, one
        still in the air (whose landing the center does not yet know)."""
        return [r for r in self.requests.values() if r.release_s <= t
                and (r.id not in self.chosen or len(self.flown[r.id]) < len(self._legs(r.id, self.chosen[r.id]))
                     or self._airborne(r.id, t))]

    def _airborne(self, rid: int, t: float) -> bool:
        """Under ``landing-report``, the request's last committed leg has not landed by ``t``."""
        flown = self.flown[rid]
        return self.regime is Regime.LANDING_REPORT and bool(flown) and flown[-1].landing_s > t

    def _solve(self, t: float) -> list[tuple[float, int, int, int]]:
        """Solve over the open requests at ``t``: (planned take-off, request, option, leg), every leg planned."""
        open_requests = self._open(t)
        if not open_requests:
            return []
        requests, options, first_leg = [], {}, {}
        for r in open_requests:
            flown = self.flown[r.id]
            if r.id in self.chosen:
                airborne = self._airborne(r.id, t)
                start = len(flown) - 1 if airborne else len(flown)
                ready = flown[-1].takeoff_s if airborne else max(t, flown[-1].landing_s + flown[-1].stay_s)
                indices = (self.chosen[r.id],)
            else:
                start, ready, indices = 0, t, tuple(range(len(self.instance.options[r.id])))
            requests.append(replace(r, release_s=ready))
            first_leg[r.id] = (indices, start)
            options[r.id] = tuple(self._option(r, o, start, t) for o in indices)
        known = replace(self.instance, requests=tuple(requests), options=options, undeliverable=())
        found = solve_steps(known, self.config, order=FREE, held=self._held(t, min(r.release_s for r in requests)))
        self.solves.append(found.solve_s)
        step = self.config.resolution_s
        plan = []
        for (rid, o, i), takeoff in found.takeoffs.items():
            indices, start = first_leg[rid]
            plan.append((takeoff * step, rid, indices[o], start + i))
        return sorted(plan)

    def _option(self, request: ER, option: int, start: int, t: float) -> PathOption:
        """The option from its leg ``start`` on, each leg's flight and stay as the regime knows them at ``t``."""
        whole = self.instance.options[request.id][option]
        flown = self.flown[request.id]
        legs = []
        for index in range(start, len(whole.legs)):
            leg = whole.legs[index]
            landed = index < len(flown) and flown[index].landing_s <= t
            if self.regime is Regime.LANDING_REPORT and not landed:
                leg = replace(leg, flight_s=self.network.flight_s(leg.src, leg.dst, self.settings.speed_mps),
                              stay_s=self._planned_stay(request, leg, index == len(whole.legs) - 1))
            legs.append(leg)
        return replace(whole, path=whole.path[start:], legs=tuple(legs))

    def _planned_stay(self, request: ER, leg: Leg, last: bool) -> float:
        """The stay the plan expects: the recharge of the planned energy (none at the destination unless recharged)."""
        if last and not self.settings.recharge_at_destination:
            return 0.0
        return self.network.drone.recharge_s(leg.planned_energy_mah)

    def _held(self, t: float, since: float) -> dict[str, list[tuple[float, float]]]:
        """Pad intervals the center knows to be held after ``since``: landed stays (every committed
        one under ``oracle``, whose landings are known)."""
        held: dict[str, list[tuple[float, float]]] = {}
        for (node, _), spans in self.pads.items():
            for landing, end in spans:
                if end > since and (self.regime is Regime.ORACLE or landing <= t):
                    held.setdefault(node, []).append((landing, end))
        return held

    def _commit(self, plan: list[tuple[float, int, int, int]], t: float, next_release: float) -> float:
        """Fly the plan's take-offs due before the next event; return that event's time."""
        landings = [f.landing_s for flown in self.flown.values() for f in flown if f.landing_s > t]
        upcoming = min([next_release, *landings]) if self.regime is Regime.LANDING_REPORT else next_release
        for planned, rid, option, index in plan:
            if planned >= upcoming:
                break
            if len(self.flown[rid]) != index:
                continue
            leg = self._legs(rid, option)[index]
            before = self.flown[rid][-1] if index else None
            ready = self.requests[rid].release_s if before is None else before.landing_s + before.stay_s
            earliest = max(planned, ready)
            landing, pad = self._free_pad(leg, earliest + leg.flight_s)
            takeoff = earliest if landing == earliest + leg.flight_s else landing - leg.flight_s
            if takeoff >= upcoming:
                continue
            self.chosen[rid] = option
            self.flown[rid].append(_Flown(takeoff, landing, leg.stay_s, pad))
            self.pads.setdefault((leg.dst, pad), []).append((landing, landing + max(leg.stay_s, self.shortest_hold_s)))
            self.pads[leg.dst, pad].sort()
            if self.regime is Regime.LANDING_REPORT:
                upcoming = min(upcoming, landing)
        return upcoming if self._open(upcoming) or math.isfinite(next_release) else math.inf

    def _free_pad(self, leg: Leg, not_before_s: float) -> tuple[float, int]:
        """The earliest landing from ``not_before_s`` at which a pad of the leg's end is free
        for its drawn stay, and that pad (the lowest-numbered of those free soonest)."""
        hold = max(leg.stay_s, self.shortest_hold_s)
        best = None
        for pad in range(self.network.pad_count(leg.dst)):
            landing = not_before_s
            for start, end in self.pads.get((leg.dst, pad), ()):
                if start < landing + hold and end > landing:
                    landing = end
            if best is None or landing < best[0]:
                best = (landing, pad)
        return best

    def _outcome(self, rid: int) -> Outcome:
        request, option = self.requests[rid], self.instance.options[rid][self.chosen[rid]]
        capacity = self.settings.drone.capacity_mah
        records, ready = [], request.release_s
        for leg, flown in zip(option.legs, self.flown[rid]):
            records.append(leg_record(leg, ready, flown.takeoff_s, flown.pad, capacity))
            ready = records[-1].leave_s
        return outcome(request, option.path, tuple(records), DELIVERED, None, "delivered")


def run_online(network: SkywayNetwork, requests: Sequence[ER], *, approach_name: str, settings: SimulationSettings,
               backend: FlightBackend | None = None, regime: Regime | None = None,
               config: OptimumConfig | None = None) -> SimulationResult:
    """Re-optimise online and fly the schedule in the delivery simulation (what
    :func:`epds.simulation.simulate` runs for an ``online/...`` approach)."""
    started = time.perf_counter()
    regime = regime or approach(approach_name).regime
    if backend is not None and not isinstance(backend, ReplayBackend):
        raise ConfigError(f"approach '{approach_name}' runs on the replay only, not the {backend.name} backend: "
                          f"{REPLAY_ONLY_REASON}")
    if any(r.drone is not None for r in requests):
        raise ConfigError(f"approach '{approach_name}' gives every request a drone of its own; run it without "
                          "[simulation] requests (drones serving several requests in turn)")
    instance = build_instance(network, requests, settings)
    planned_s = time.perf_counter() - started
    schedule = reoptimise(instance, online_config(config or load_optimum_config()), regime)
    flown = replay(schedule, instance, approach_name=approach_name)
    by_id = {o.request.id: o for o in (*flown.outcomes, *(o for o in schedule.outcomes if o.status != DELIVERED))}
    outcomes = tuple(by_id[r.id] for r in requests)
    solves = schedule.solve_s
    summary = summarise(outcomes, planning_s=planned_s, scheduling_s=sum(solves) + flown.summary["scheduling_s"],
                        prediction_s=0.0, predictions=0, failed_predictions=0,
                        wall_s=time.perf_counter() - started, events=flown.summary["events"])
    summary.update(solves=len(solves), median_solve_s=statistics.median(solves) if solves else None,
                   max_solve_s=max(solves, default=None))
    return replace(flown, outcomes=outcomes, summary=summary)

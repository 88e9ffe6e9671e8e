"""The initial composition (the paper's "Initial Composition" and Algorithm 2, lines 1-9):
every request gets a path from the chosen planner; the compositions are sorted first come,
first served (the drone that reaches a station first has priority: the estimated landing at
the first node of the path, then the request id); then, one composition after the other,
each segment takes off at the next node's available time minus its flight time, and
reserves a pad there for the recharge its estimated energy needs. This plan uses estimates
only; its times are the pending plan that execution updates. A planner that reads the pads'
timelines (:data:`~epds.planning.TIMELINE_PLANNERS`) finds A*'s path here, nothing being
reserved yet; the scheduler plans its requests again (:func:`replan`) when each drone is
ready to leave."""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from epds.composition.approaches import REASON_INVALID, REASON_PAYLOAD, REASON_UNREACHABLE
from epds.core.errors import RouteError, SkywayError
from epds.definitions import ECS, EPDS, ER, PRED_RECHARGING, RSC, DroneSpec, Node, PayloadError, detect_congestion
from epds.network import SkywayNetwork
from epds.planning import TIMELINE_PLANNERS, NoFeasiblePath, Planner, PlanResult, planner
from epds.planning.pad_aware import Stop  # noqa: F401  (the scheduler's)
from epds.planning.pad_promised import PromisedStays, promised_stays  # noqa: F401  (the scheduler's)

@dataclass(frozen=True)
class Failure:
    """A request that cannot be served, with the reason class and what to do about it."""

    request: ER
    reason: str
    message: str


@dataclass(frozen=True)
class InitialComposition:
    """Paths and estimated times of every servable request, in FCFS order."""

    compositions: tuple[ECS, ...]
    plans: Mapping[int, PlanResult]
    failures: tuple[Failure, ...]
    congestion: tuple[RSC, ...]
    planning_s: float
    scheduling_s: float
    planner_name: str | None = None
    """The planner that made ``plans``, when the scheduler is to plan again with it
    (:data:`epds.planning.TIMELINE_PLANNERS`)."""

    def rank(self) -> dict[int, int]:
        """Request id -> FCFS position."""
        return {ecs.request.id: position for position, ecs in enumerate(self.compositions)}


def classify(error: SkywayError) -> str:
    if isinstance(error, PayloadError):
        return REASON_PAYLOAD
    if isinstance(error, NoFeasiblePath):
        return REASON_UNREACHABLE
    return REASON_INVALID


def plan_requests(requests: Sequence[ER], network: SkywayNetwork, planner_name: str, *, speed: float,
                  drone: DroneSpec) -> tuple[dict[int, PlanResult], list[Failure]]:
    """A path for every request (Algorithm 2, lines 1-4); bad requests become failures."""
    plan = planner(planner_name)
    plans: dict[int, PlanResult] = {}
    failures: list[Failure] = []
    for request in requests:
        try:
            plans[request.id] = plan_one(plan, request, network, speed=speed, drone=drone)
        except (RouteError, PayloadError) as error:
            failures.append(Failure(request, classify(error), str(error)))
    return plans, failures


def plan_one(plan: Planner, request: ER, network: SkywayNetwork, *, speed: float, drone: DroneSpec,
             **timelines) -> PlanResult:
    """One request's path from ``plan`` for ``drone``; ``timelines`` (``depart_s``, ``nodes``,
    ``recharge_at_destination``) go to a planner that reads them."""
    return plan(network, request.source, request.destination, speed=speed, recharge_rate=drone.recharge_rate_mah_per_s,
                payload_g=request.payload_g, capacity_mah=drone.capacity_mah, **timelines)


def replan(request: ER, network: SkywayNetwork, planner_name: str, *, speed: float, drone: DroneSpec,
           depart_s: float, nodes: Mapping[str, Node], recharge_at_destination: bool,
           promised: PromisedStays | None = None, avoid: frozenset[str] = frozenset(),
           incumbent: Sequence[str] | None = None) -> PlanResult | None:
    """The request planned again when its drone is ready to leave its ``request.source`` at
    ``depart_s`` (a station on its way, for a drone planned again there), over the stations
    ``nodes`` as the control center expects them, through none of ``avoid`` (and around
    ``promised``, for a planner that reads it: :func:`epds.planning.pad_promised.promised_stays`,
    the request's own promises withdrawn first), keeping the path ``incumbent`` it has from
    here where that is still a fastest one; None when no path lands anywhere they tell
    (every pad of a node held for a stay of unknown end): the request then keeps its path."""
    extra = {} if promised is None else {"promised": promised, "owner": request.id}
    try:
        return plan_one(planner(planner_name), request, network, speed=speed, drone=drone, depart_s=depart_s,
                        nodes=nodes, recharge_at_destination=recharge_at_destination, avoid=avoid,
                        incumbent=incumbent, **extra)
    except NoFeasiblePath:
        return None


def fcfs_key(request: ER, plan: PlanResult, network: SkywayNetwork, speed: float) -> tuple[float, int]:
    """Estimated landing at the first node of the path, then the request id."""
    return request.release_s + network.flight_s(plan.path[0], plan.path[1], speed), request.id


def initial_composition(requests: Sequence[ER], network: SkywayNetwork, planner_name: str, *, speed: float,
                        drone: DroneSpec, recharge_at_destination: bool = True) -> InitialComposition:
    """Algorithm 2, lines 1-9, with estimated energies: paths, FCFS order, take-off times."""
    plans, failures = plan_requests(requests, network, planner_name, speed=speed, drone=drone)
    initial = compose(requests, network, plans, failures, speed=speed, drone=drone,
                      recharge_at_destination=recharge_at_destination)
    return replace(initial, planner_name=planner_name) if planner_name in TIMELINE_PLANNERS else initial


def compose(requests: Sequence[ER], network: SkywayNetwork, plans: Mapping[int, PlanResult],
            failures: Sequence[Failure] = (), *, speed: float, drone: DroneSpec,
            recharge_at_destination: bool = True) -> InitialComposition:
    """Algorithm 2, lines 5-9, for paths already planned: FCFS order, take-off times."""
    planning_s = sum(p.compute_s for p in plans.values())
    started = time.perf_counter()
    by_id = {r.id: r for r in requests}
    order = sorted(plans, key=lambda rid: fcfs_key(by_id[rid], plans[rid], network, speed))
    nodes = {n: Node(n, network.pad_count(n), network.neighbours(n)) for n in network.nodes}
    compositions = []
    for rid in order:
        request, path = by_id[rid], plans[rid].path
        ready = request.release_s
        services = []
        visited: set[str] = set()
        for index, (u, v) in enumerate(itertools.pairwise(path)):
            flight = network.flight_s(u, v, speed)
            energy = network.energy_mah(u, v, speed, request.payload_g)
            last = index == len(path) - 2
            stay = drone.recharge_s(energy) if (not last or recharge_at_destination) else 0.0
            pad, landing = nodes[v].earliest_slot(ready + flight, stay)
            takeoff = landing - flight
            nodes[v], _ = nodes[v].reserve(rid, landing, landing + stay, PRED_RECHARGING, pad,
                                           fresh=v not in visited)
            visited.add(v)
            services.append(EPDS(f"{rid}/{index}", u, v, takeoff, flight, landing, energy))
            ready = landing + stay
        compositions.append(ECS(rid, tuple(services), path, request))
    congestion = detect_congestion(compositions, drone.full_charge_s)
    return InitialComposition(tuple(compositions), plans, tuple(failures), congestion, planning_s,
                              time.perf_counter() - started)

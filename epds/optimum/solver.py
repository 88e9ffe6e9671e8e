"""The joint take-off and pad schedule of least average delivery time, solved with CP-SAT.

The instance (:mod:`epds.optimum.options`) is what ``epds simulate`` flies with the same
seed: the requests, each with its path options, and for each leg the flight time ``f`` and
energy ``e`` the replay draws for it; the stay ``s`` at the leg's end is the recharge of
``e`` (:meth:`~epds.replay.ReplayBackend.recharge_s`), or 0 at the destination when
``recharge_at_destination`` is off. Every stay is known exactly (the ``oracle`` information).

The model:

- a boolean per path option, exactly one per request;
- per leg a take-off ``t_i >= ready_i``, with ``ready_0`` the release and ``ready_i =
  L_{i-1} + s_{i-1}``; the landing is ``L_i = t_i + f_i``;
- per leg a pad interval ``[L_i, L_i + s_i)`` at its end node, present iff its option is
  chosen; per node a cumulative of unit demands with the node's pad count as capacity (a
  no-overlap where it has one pad). Its pads are identical, and unit intervals fit on ``c``
  pads exactly when no more than ``c`` overlap anywhere (interval graphs are perfect), so the
  cumulative is the pad assignment; the pads are then given greedily in order of landing,
  each stay the lowest-numbered pad free by then. A stay of zero length (no recharge at the
  destination) still needs a free pad at its landing, so it counts one time step in the
  cumulative;
- no hovering: a drone hovering ``h`` before it lands holds nothing a drone taking off ``h``
  later does not, and spends energy that lengthens its recharge, so waiting on the ground
  never does worse and an optimal schedule never hovers. A recharged drone that waits leaves
  its pad (:mod:`epds.composition.control_center`), so waiting never holds a pad;
- energy: a drone is recharged fully at every stop, so the one energy constraint is that each
  leg's energy fits in a full battery, which the options already satisfy;
- the objective: the sum over requests of their last landing less their release (the
  simulation's delivery time), the average times the number of requests.

With ``fcfs`` the order of the first come, first served rule is kept as well: at each node,
drones land in the order they asked for it. A drone asks at its release for its first leg
and at its landing at the previous node for the next (the control center's priority), ties
going to the lower FCFS rank of the initial composition, then the lower id
(``ControlCenter``'s order). For every two stays at a node, a boolean ``b <=> P_A <= P_B``
(A the lower rank) gives ``L_A <= L_B`` when true and ``L_B <= L_A`` when false, both only
when the two options are chosen. This is the order of landings, close to but not the same as
the control center's order of grants: a drone granted first with a longer stay before its
take-off may land after one granted later.

Integers: CP-SAT's times are integers, in steps of ``resolution_s`` (``res``). Every duration
and release is rounded up to a step, so each schedule of the integer model is feasible with
the true durations; the true schedule reported is the earliest one with the integer
schedule's options and its orders (on each pad, at each node with ``fcfs``), which lands
every drone no later than the integer one. A lower bound: take an optimal schedule with the
true durations and its order of stays on each pad. Rounding its take-offs up to the grid and
then delaying each leg by 2 steps for every leg before it on the longest chain of
predecessors (the drone's previous leg, the previous stay on its pad) gives an integer
schedule that keeps every constraint, since rounding a take-off, a flight and a stay up
moves their sum by less than 2 steps more than rounding the sum. No chain is longer than the
legs flown, so no drone is delayed by more than ``2 * res * L``, with ``L`` the legs of the
longest option of every request summed. Hence the true optimum's average is at least the
CP-SAT bound's average less ``2 * res * L``: ``lower_bound_s``. The argument holds for the
free order; with ``fcfs`` the rounded priorities may order two asks differently, so the
bound is that of the integer FCFS model. The simulation's float tolerance (1e-9 s) is taken
as exact.

The solver starts from a schedule it is given (a hint): each planner's paths flown by the
``oracle`` control center's rule in integer time (each ask, in priority order, granted the
pad free first after its reservations), the best of them; it satisfies the model, so CP-SAT
has a feasible schedule from the start.
"""

from __future__ import annotations

import heapq
import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction

from ortools.sat.python import cp_model

from epds.composition import Failure
from epds.core.errors import SkywayError
from epds.core.interrupts import keeping
from epds.definitions import ER
from epds.optimum.config import OptimumConfig
from epds.optimum.options import Instance, Leg
from epds.simulation.results import DELIVERED, FAILED, LegRecord, Outcome, outcome, summarise

FREE, FCFS = "free", "fcfs"
"""The two orders: any the pads allow, or first come, first served."""


class OptimumError(SkywayError):
    """No schedule could be found or proven (infeasible, out of time)."""


@dataclass(frozen=True)
class OptimumResult:
    """The schedule found, how good it is proven to be, and its breakdown.

    ``average_delivery_s`` is the schedule's with the true durations, ``cp_average_s`` the
    integer model's objective for it, ``lower_bound_s`` what no schedule of these paths can
    beat, ``gap`` the share of the average above it.
    """

    network: str
    order: str
    status: str
    optimal: bool
    average_delivery_s: float
    cp_average_s: float
    cp_bound_s: float
    lower_bound_s: float
    gap: float
    solve_s: float
    start_average_s: float
    resolution_s: float
    time_limit_s: float
    work_limit: float
    workers: int
    random_seed: int
    planners: tuple[str, ...]
    k_paths: int
    options: int
    rounding_legs: int
    outcomes: tuple[Outcome, ...]
    summary: dict = field(repr=False)

    @property
    def delivered(self) -> tuple[Outcome, ...]:
        return tuple(o for o in self.outcomes if o.status == DELIVERED)

    def to_dict(self) -> dict:
        """The result as plain JSON data: the figures, then each request's path and legs."""
        figures = {name: getattr(self, name) for name in (
            "network", "order", "status", "optimal", "average_delivery_s", "cp_average_s", "cp_bound_s",
            "lower_bound_s", "gap", "solve_s", "start_average_s", "resolution_s", "time_limit_s", "work_limit",
            "workers", "random_seed", "planners", "k_paths", "options", "rounding_legs")}
        requests = []
        for o in self.outcomes:
            row = {"request": o.request.id, "source": o.request.source, "destination": o.request.destination,
                   "release_s": o.request.release_s, "status": o.status, "path": list(o.path),
                   "delivery_s": o.delivery_s}
            if o.status != DELIVERED:
                row.update(reason=o.reason, message=o.message)
            row["legs"] = [{"src": leg.src, "dst": leg.dst, "takeoff_s": leg.takeoff_s, "landing_s": leg.landing_s,
                            "stay_s": leg.recharge_s, "pad": leg.pad, "energy_mah": leg.energy_mah,
                            "battery_at_takeoff_mah": leg.battery_at_takeoff_mah} for leg in o.legs]
            requests.append(row)
        return {**figures, "summary": self.summary, "requests": requests}


@dataclass
class _Stay:
    """One leg of one option: its integer durations and, once built, its variables."""

    request: ER
    option: int
    leg: int
    node: str
    flight: int
    stay: int
    key: tuple[float, int]
    takeoff: cp_model.IntVar | None = None

    @property
    def size(self) -> int:
        """Steps held in the cumulative: a zero-length stay still takes its landing's step."""
        return max(self.stay, 1)


@dataclass(frozen=True)
class StepSchedule:
    """The integer schedule CP-SAT found: each request's option (``choice``), each chosen leg's
    take-off in steps (``takeoffs``, keyed by request, option, leg), the sums of last landings
    it reached and proved (``objective_steps``, ``bound_steps``) and of the start it was given."""

    status: int
    choice: dict[int, int]
    takeoffs: dict[tuple[int, int, int], int]
    stays: dict = field(repr=False)
    release: dict[int, int] = field(repr=False)
    objective_steps: float = 0.0
    bound_steps: float = 0.0
    start_total: int = 0
    solve_s: float = 0.0


def solve_optimum(instance: Instance, config: OptimumConfig, *, order: str = FREE) -> OptimumResult:
    """The schedule of least average delivery time for the instance (see the module docstring)."""
    found = solve_steps(instance, config, order=order)
    requests, fcfs = instance.scheduled, order == FCFS
    status, choice, takeoffs, stays, release = found.status, found.choice, found.takeoffs, found.stays, found.release
    start_total, solve_s = found.start_total, found.solve_s
    res = Fraction(config.resolution_s)
    step = float(res)
    released = sum(r.release_s for r in requests)
    count = len(requests)
    cp_average = (found.objective_steps * step - released) / count
    cp_bound = (found.bound_steps * step - released) / count
    lower_bound = cp_bound - 2 * step * instance.most_legs
    outcomes = _true_schedule(instance, stays, choice, takeoffs, release, fcfs)
    delivered = {o.request.id: o for o in outcomes}
    failed = {f.request.id: _failed(f) for f in instance.undeliverable}
    every = tuple(delivered.get(r.id) or failed[r.id] for r in instance.requests if r.id in delivered or r.id in failed)
    summary = summarise(every, planning_s=0.0, scheduling_s=solve_s, prediction_s=0.0, predictions=0,
                        failed_predictions=0, wall_s=solve_s, events=0)
    average = summary["average_delivery_s"]
    return OptimumResult(
        instance.network.name, order, "optimal" if status == cp_model.OPTIMAL else "feasible",
        status == cp_model.OPTIMAL, average, cp_average, cp_bound, lower_bound,
        (average - lower_bound) / average if average > 0 else 0.0, solve_s,
        (start_total * step - released) / count, config.resolution_s, config.time_limit_s, config.work_limit,
        config.workers, config.random_seed, instance.planners, instance.k_paths,
        sum(len(o) for o in instance.options.values()), instance.most_legs, every, summary)


def solve_steps(instance: Instance, config: OptimumConfig, *, order: str = FREE,
                held: Mapping[str, Sequence[tuple[float, float]]] | None = None) -> StepSchedule:
    """The integer schedule of least sum of last landings (each request's release is its
    earliest take-off). ``held``: pad intervals ``[start, end)`` in seconds at a node that are
    already taken (stays that began before: the online re-optimiser's, :mod:`epds.optimum.online`),
    each kept on a pad of its own for its span, rounded up to steps at both ends (so stays
    that do not overlap stay apart)."""
    if order not in (FREE, FCFS):
        raise OptimumError(f"order '{order}' is unknown; choose {FREE} or {FCFS}")
    requests = instance.scheduled
    if not requests:
        raise OptimumError("no request can be delivered on any path (see the failures); dispatch other requests")
    fcfs = order == FCFS
    res = Fraction(config.resolution_s)
    release = {r.id: _steps(r.release_s, res) for r in requests}
    stays = {(r.id, o, i): _Stay(r, o, i, leg.dst, _steps(leg.flight_s, res), _steps(leg.stay_s, res),
                                 instance.fcfs_key(r, option))
             for r in requests for o, option in enumerate(instance.options[r.id])
             for i, leg in enumerate(option.legs)}
    taken = {node: sorted((_steps(start, res), max(_steps(end, res), _steps(start, res) + 1))
                          for start, end in spans) for node, spans in (held or {}).items() if spans}
    start_choice, start_takeoffs = _best_start(instance, stays, release, fcfs, taken)
    start_total = _total(instance, stays, start_choice, start_takeoffs)
    model, chosen = _model(instance, stays, release, start_choice, start_takeoffs,
                           start_total - sum(release.values()), fcfs, taken)
    solver = cp_model.CpSolver()
    solver.parameters.max_time_in_seconds = config.time_limit_s
    solver.parameters.num_workers = config.workers
    solver.parameters.random_seed = config.random_seed
    if config.work_limit > 0.0:
        solver.parameters.max_deterministic_time = config.work_limit
    if config.conflict_limit > 0:
        solver.parameters.max_number_of_conflicts = config.conflict_limit
    started = time.perf_counter()
    status = _solve_interruptibly(solver, model)
    solve_s = time.perf_counter() - started
    if status not in (cp_model.OPTIMAL, cp_model.FEASIBLE):
        raise _no_schedule(status, model, config)
    choice = {r.id: next(o for o in range(len(instance.options[r.id])) if solver.boolean_value(chosen[r.id, o]))
              for r in requests}
    takeoffs = {key: solver.value(s.takeoff) for key, s in stays.items() if choice[key[0]] == key[1]}
    return StepSchedule(status, choice, takeoffs, stays, release, solver.objective_value,
                        solver.best_objective_bound, start_total, solve_s)


def _model(instance: Instance, stays: dict, release: dict[int, int], start_choice: dict[int, int],
           start_takeoffs: dict, horizon: int, fcfs: bool,
           taken: Mapping[str, list[tuple[int, int]]]) -> tuple[cp_model.CpModel, dict]:
    """The CP-SAT model and its option booleans, hinted with the start. No delivery of a schedule
    better than the start takes longer than the start's sum of deliveries (``horizon``, in steps)."""
    model = cp_model.CpModel()
    chosen, done = {}, {}
    earliest = _earliest(stays, release)
    for r in instance.scheduled:
        count = len(instance.options[r.id])
        for o in range(count):
            chosen[r.id, o] = model.new_bool_var(f"x{r.id}_{o}")
        model.add_exactly_one(chosen[r.id, o] for o in range(count))
        done[r.id] = model.new_int_var(release[r.id], release[r.id] + horizon, f"d{r.id}")
        lasts = [_last_leg(instance, r.id, o) for o in range(count)]
        model.add(done[r.id] >= sum(chosen[r.id, o] * (earliest[r.id, o, last] + stays[r.id, o, last].flight)
                                    for o, last in enumerate(lasts)))
    for (rid, o, i), s in stays.items():
        top = release[rid] + horizon
        s.takeoff = model.new_int_var(min(earliest[rid, o, i], top), top, f"t{rid}_{o}_{i}")
    by_node: dict[str, list[_Stay]] = {}
    for (rid, o, i), s in stays.items():
        present = chosen[rid, o]
        if i > 0:
            before = stays[rid, o, i - 1]
            model.add(s.takeoff >= before.takeoff + before.flight + before.stay).only_enforce_if(present)
        if i == _last_leg(instance, rid, o):
            model.add(done[rid] == s.takeoff + s.flight).only_enforce_if(present)
        by_node.setdefault(s.node, []).append(s)
    for node, at_node in by_node.items():
        pads = instance.network.pad_count(node)
        held_here = taken.get(node, [])
        if len(at_node) + len(held_here) <= pads:
            continue
        intervals = [model.new_optional_fixed_size_interval_var(s.takeoff + s.flight, s.size,
                                                                chosen[s.request.id, s.option], f"p{node}_{n}")
                     for n, s in enumerate(at_node)]
        intervals += [model.new_fixed_size_interval_var(start, end - start, f"h{node}_{n}")
                      for n, (start, end) in enumerate(held_here)]
        if pads == 1:
            model.add_no_overlap(intervals)
        else:
            model.add_cumulative(intervals, [1] * len(intervals), pads)
    hint = _hint_values(stays, release, start_choice, start_takeoffs, horizon)
    if fcfs:
        _first_come_first_served(model, by_node, stays, chosen, release, hint)
    model.minimize(sum(done.values()))
    for (rid, o), x in chosen.items():
        model.add_hint(x, start_choice[rid] == o)
    for key, s in stays.items():
        model.add_hint(s.takeoff, hint[key])
    for rid, o in start_choice.items():
        last = _last_leg(instance, rid, o)
        model.add_hint(done[rid], hint[rid, o, last] + stays[rid, o, last].flight)
    return model, chosen


def _last_leg(instance: Instance, rid: int, option: int) -> int:
    return len(instance.options[rid][option].legs) - 1


def _steps(seconds: float, res: Fraction) -> int:
    """``seconds`` rounded up to whole steps, exactly (no float rounding down)."""
    return math.ceil(Fraction(seconds) / res)


def _earliest(stays: dict, release: dict[int, int]) -> dict[tuple[int, int, int], int]:
    """Each leg's take-off with nobody else about: the release plus the flights and stays before it."""
    earliest = {}
    for (rid, o, i) in sorted(stays):
        before = stays.get((rid, o, i - 1))
        earliest[rid, o, i] = release[rid] if before is None else earliest[rid, o, i - 1] + before.flight + before.stay
    return earliest


def _best_start(instance: Instance, stays: dict, release: dict[int, int], fcfs: bool,
                taken: Mapping[str, list[tuple[int, int]]]) -> tuple[dict[int, int], dict[tuple[int, int, int], int]]:
    """The best of every planner's paths flown by the oracle control center's rule, in steps."""
    best = None
    for name in instance.planners:
        choice = {r.id: next((o for o, option in enumerate(instance.options[r.id]) if name in option.found_by), 0)
                  for r in instance.scheduled}
        takeoffs = _granted(instance, stays, choice, release, fcfs, taken)
        total = _total(instance, stays, choice, takeoffs)
        if best is None or total < best[0]:
            best = (total, choice, takeoffs)
    return best[1], best[2]


def _granted(instance: Instance, stays: dict, choice: dict[int, int], release: dict[int, int],
             fcfs: bool, taken: Mapping[str, list[tuple[int, int]]]) -> dict[tuple[int, int, int], int]:
    """Take-offs when each ask, in priority order (time asked, FCFS rank, id), is granted the pad
    free first after its node's reservations, and, with ``fcfs``, lands no earlier than the
    ask before it at that node: what the oracle control center does, in steps. A pad that holds
    ``taken`` stays is free after the last of them."""
    free = {node: [-math.inf] * instance.network.pad_count(node) for node in instance.network.nodes}
    for node, spans in taken.items():
        for start, end in spans:
            pad = next((p for p, last in enumerate(free[node]) if last <= start), None)
            if pad is None:
                raise RuntimeError(f"more held stays than pads at {node} at step {start}; this is a bug")
            free[node][pad] = end
    last_landing: dict[str, float] = {}
    asks = [(release[rid], stays[rid, o, 0].key, rid, 0, release[rid]) for rid, o in choice.items()]
    heapq.heapify(asks)
    takeoffs = {}
    while asks:
        _, key, rid, leg, ready = heapq.heappop(asks)
        s = stays[rid, choice[rid], leg]
        pads = free[s.node]
        pad = min(range(len(pads)), key=lambda p: (pads[p], p))
        landing = max(ready + s.flight, pads[pad], last_landing.get(s.node, -math.inf) if fcfs else -math.inf)
        takeoffs[rid, choice[rid], leg] = landing - s.flight
        pads[pad] = landing + s.size
        last_landing[s.node] = landing
        if (rid, choice[rid], leg + 1) in stays:
            heapq.heappush(asks, (landing, key, rid, leg + 1, landing + s.stay))
    return takeoffs


def _total(instance: Instance, stays: dict, choice: dict[int, int], takeoffs: dict) -> int:
    """The sum of last landings, in steps."""
    return sum(takeoffs[rid, o, _last_leg(instance, rid, o)] + stays[rid, o, _last_leg(instance, rid, o)].flight
               for rid, o in choice.items())


def _hint_values(stays: dict, release: dict[int, int], choice: dict[int, int], takeoffs: dict,
                 horizon: int) -> dict:
    """Take-offs of every option for the hint: the start's for the chosen, back to back for the
    others (within their domain: nothing binds an option not chosen)."""
    values = {}
    for (rid, o, i), s in sorted(stays.items(), key=lambda item: item[0]):
        if choice[rid] == o:
            values[rid, o, i] = takeoffs[rid, o, i]
        elif i == 0:
            values[rid, o, i] = release[rid]
        else:
            before = stays[rid, o, i - 1]
            values[rid, o, i] = min(values[rid, o, i - 1] + before.flight + before.stay, release[rid] + horizon)
    return values


def _first_come_first_served(model: cp_model.CpModel, by_node: dict[str, list[_Stay]], stays: dict, chosen: dict,
                             release: dict[int, int], hint: dict) -> None:
    """At each node, drones land in the order they asked (time asked, FCFS rank, id)."""

    def asked(s: _Stay):
        if s.leg == 0:
            return release[s.request.id], release[s.request.id]
        before = stays[s.request.id, s.option, s.leg - 1]
        return before.takeoff + before.flight, hint[s.request.id, s.option, s.leg - 1] + before.flight

    for node, at_node in by_node.items():
        for n, one in enumerate(at_node):
            for other in at_node[n + 1:]:
                if one.request.id == other.request.id:
                    continue
                a, b = (one, other) if one.key < other.key else (other, one)
                both = [chosen[a.request.id, a.option], chosen[b.request.id, b.option]]
                land_a, land_b = a.takeoff + a.flight, b.takeoff + b.flight
                (asked_a, hint_a), (asked_b, hint_b) = asked(a), asked(b)
                if a.leg == 0 and b.leg == 0:
                    first, second = (land_a, land_b) if asked_a <= asked_b else (land_b, land_a)
                    model.add(first <= second).only_enforce_if(both)
                    continue
                a_first = model.new_bool_var(f"f{node}_{a.request.id}_{a.option}_{b.request.id}_{b.option}")
                model.add(asked_a <= asked_b).only_enforce_if(a_first)
                model.add(asked_a >= asked_b + 1).only_enforce_if(~a_first)
                model.add(land_a <= land_b).only_enforce_if([a_first, *both])
                model.add(land_b <= land_a).only_enforce_if([~a_first, *both])
                model.add_hint(a_first, hint_a <= hint_b)


SOLVE_POLL_S = 0.2
"""How often the main thread wakes while the solver searches, so that a signal is acted on at once."""


def _solve_interruptibly(solver: cp_model.CpSolver, model: cp_model.CpModel):
    """``solver.solve(model)`` in a thread of its own, the main thread waiting: Python runs signal
    handlers in the main thread only, between its own instructions, and would not see SIGINT or
    SIGTERM (:mod:`epds.core.interrupts`) until the search ended. CP-SAT is kept from catching
    SIGINT itself (it would end the search quietly and its best schedule would look finished).
    Interrupted, the search is stopped and the interruption goes on, with no result."""
    solver.parameters.catch_sigint_signal = False
    finished = threading.Event()
    answer: dict = {}

    def search() -> None:
        try:
            answer["status"] = solver.solve(model)
        except BaseException as exc:  # handed to the main thread, which raises it
            answer["error"] = exc
        finally:
            finished.set()

    started = time.perf_counter()
    worker = threading.Thread(target=search, name="cp-sat", daemon=True)
    worker.start()
    try:
        with keeping(lambda: f"the search was stopped after {time.perf_counter() - started:.1f} s, no schedule "
                             "printed and nothing written"):
            while not finished.wait(SOLVE_POLL_S):
                pass
    except KeyboardInterrupt:
        solver.stop_search()
        finished.wait()
        raise
    worker.join()
    if "error" in answer:
        raise answer["error"]
    return answer["status"]


def _no_schedule(status, model: cp_model.CpModel, config: OptimumConfig) -> OptimumError:
    if status == cp_model.INFEASIBLE:
        return OptimumError("CP-SAT proved the schedule model infeasible, though the schedule it was started "
                            "from satisfies it; rerun with another random_seed in the solver's config, and "
                            "report the instance")
    if status == cp_model.MODEL_INVALID:
        return OptimumError(f"the schedule model is invalid ({model.validate()}); report the instance")
    return OptimumError(f"CP-SAT found no schedule within the time limit of {config.time_limit_s:g} s; "
                        "raise --time-limit (or time_limit_s in the solver's config)")


def _true_schedule(instance: Instance, stays: dict, choice: dict[int, int], takeoffs: dict, release: dict[int, int],
                   fcfs: bool) -> list[Outcome]:
    """The earliest schedule with the true durations that keeps the integer schedule's options,
    its order of stays on each pad and, with ``fcfs``, its order of landings at each node; each
    stay on the pad the integer schedule gives it."""
    landing = {key: takeoffs[key] + stays[key].flight for key in takeoffs}

    def asked(key) -> int:
        rid, o, i = key
        return release[rid] if i == 0 else landing[rid, o, i - 1]

    ordered = sorted(takeoffs, key=lambda k: (landing[k], asked(k), stays[k].key))
    pads = _pads(instance, stays, ordered, landing)
    legs_of = {key: instance.options[key[0]][key[1]].legs[key[2]] for key in ordered}
    requests = {r.id: r for r in instance.scheduled}
    capacity = instance.settings.drone.capacity_mah
    pad_free: dict[tuple[str, int], float] = {}
    node_landed: dict[str, float] = {}
    records: dict[int, list[LegRecord]] = {rid: [] for rid in choice}
    for key in ordered:
        rid, o, i = key
        leg = legs_of[key]
        ready = requests[rid].release_s if i == 0 else records[rid][-1].leave_s
        takeoff = max(ready, pad_free.get((leg.dst, pads[key]), -math.inf) - leg.flight_s)
        if fcfs:
            takeoff = max(takeoff, node_landed.get(leg.dst, -math.inf) - leg.flight_s)
        landed = takeoff + leg.flight_s
        pad_free[leg.dst, pads[key]] = landed + leg.stay_s
        node_landed[leg.dst] = landed
        records[rid].append(leg_record(leg, ready, takeoff, pads[key], capacity))
    return [outcome(requests[rid], instance.options[rid][o].path, tuple(records[rid]), DELIVERED, None, "delivered")
            for rid, o in sorted(choice.items())]


def leg_record(leg: Leg, ready_s: float, takeoff_s: float, pad: int, capacity_mah: float) -> LegRecord:
    """A scheduled leg as the simulation records it: no hover, the drawn flight and stay, a full battery."""
    landed = takeoff_s + leg.flight_s
    return LegRecord(leg.src, leg.dst, ready_s, takeoff_s, landed, landed, landed + leg.stay_s, leg.flight_s, 0.0,
                     leg.energy_mah, 0.0, leg.stay_s, capacity_mah, leg.planned_energy_mah, None, pad)


def _pads(instance: Instance, stays: dict, ordered: list, landing: dict) -> dict:
    """Each chosen stay's pad: in order of landing, the lowest-numbered pad free by then (never
    short of one, since no more stays overlap than the node has pads)."""
    free: dict[str, list[float]] = {}
    pads = {}
    for key in ordered:
        s = stays[key]
        ends = free.setdefault(s.node, [-math.inf] * instance.network.pad_count(s.node))
        pad = next((p for p, end in enumerate(ends) if end <= landing[key]), None)
        if pad is None:
            raise RuntimeError(f"more stays than pads at {s.node} at step {landing[key]}; this is a bug")
        pads[key] = pad
        ends[pad] = landing[key] + s.size
    return pads


def _failed(failure: Failure) -> Outcome:
    return outcome(failure.request, (), (), FAILED, failure.reason, failure.message)

"""The approaches a delivery can be scheduled with: a planner, an information regime and a pad discipline.

The planner chooses each request's path (:mod:`epds.planning`). The *regime* says when the
control center learns how long a drone will hold the pad it flies to, which is what a drone
waiting for that pad is timed by:

- ``pad-free``: when the pad is actually free (the occupant is charged to 4.15 V and has
  left): the paper's testbed, where that recharge "triggered the drone with the highest
  priority on the waiting list to take off";
- ``landing-report``: when the occupant lands and reports its battery (the paper's naive,
  reactive approach);
- ``predicted``: from the energy prediction made during the occupant's flight (Algorithm 2);
- ``oracle``: exactly, when the plan is made (every flight's duration and energy known in
  advance): the bound no predictor can beat.

The *discipline* says which of the requests pending at a node the control center grants
first (:class:`Discipline`): arrival order (``fcfs``, the paper's and every name's without a
third part), the shortest expected stay (``shortest-stay``), or the shortest stay within a
bound on each request's wait (``bounded-wait``).

An approach is named ``planner/regime`` (``astar/pad-free``, ``epds/oracle``), FCFS, or
``planner/regime/discipline`` (``astar/oracle/shortest-stay``); ``online/oracle`` and
``online/landing-report`` are the online re-optimiser (:mod:`epds.optimum.online`: no planner
of its own, the replay only). The paper's names stay as
aliases: ``epds`` is the EPDS heuristic with prediction; ``astar``,
``dijkstra``, ``bellman-ford`` and ``brute-force`` are those planners with the landing report,
the no-prediction rule of the paper's baselines (a reactive scheduler that learns of a stay
when the drone lands, not when the pad empties).

>>> approach("astar")
Approach(planner='astar', regime=<Regime.LANDING_REPORT: 'landing-report'>, discipline=<Discipline.FCFS: 'fcfs'>)
>>> approach("epds/pad-free").regime.predictive
False
>>> str(approach("astar/oracle/bounded-wait").discipline)
'bounded-wait'
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from epds.core.errors import ConfigError
from epds.core.events import Outcome
from epds.planning import PLANNER_MODULES


class _Word(str, Enum):
    """An axis of an approach, written as the word of its name."""

    def __str__(self) -> str:
        return self.value


class Regime(_Word):
    """When a drone's stay on its next pad becomes known to the control center."""

    PAD_FREE = "pad-free"
    LANDING_REPORT = "landing-report"
    PREDICTED = "predicted"
    ORACLE = "oracle"

    @property
    def predictive(self) -> bool:
        """The energy prediction runs during the flights."""
        return self is Regime.PREDICTED


class Discipline(_Word):
    """The order in which a node's pending requests are granted its pads
    (:class:`~epds.composition.control_center.ControlCenter` applies it)."""

    FCFS = "fcfs"
    SHORTEST_STAY = "shortest-stay"
    BOUNDED_WAIT = "bounded-wait"

    @property
    def by_stay(self) -> bool:
        """The discipline orders requests by their expected stay, so it needs one with each."""
        return self is not Discipline.FCFS


@dataclass(frozen=True)
class Approach:
    planner: str
    regime: Regime
    discipline: Discipline = Discipline.FCFS

    @property
    def replay_only(self) -> bool:
        """Only the replay backend can run it (:data:`REPLAY_ONLY`).

        >>> approach("online/landing-report").replay_only, approach("astar").replay_only
        (True, False)
        """
        return self.planner in REPLAY_ONLY


PLANNERS = tuple(PLANNER_MODULES)
"""The planners an approach can use."""

ALIASES: dict[str, Approach] = {
    "epds": Approach("epds", Regime.PREDICTED),
    **{name: Approach(name, Regime.LANDING_REPORT) for name in PLANNERS if name != "epds"},
}
"""The paper's approach names."""

APPROACHES: dict[str, Approach] = {
    **ALIASES,
    **{f"{planner}/{regime}": Approach(planner, regime) for planner in PLANNERS for regime in Regime},
}
"""Every FCFS approach by name: the aliases and each planner with each regime."""

PRIORITY_APPROACHES: dict[str, Approach] = {
    f"{planner}/{regime}/{discipline}": Approach(planner, regime, discipline)
    for planner in PLANNERS for regime in Regime for discipline in Discipline if discipline is not Discipline.FCFS
}
"""Each planner with each regime and a discipline other than FCFS (``planner/regime/discipline``)."""

ONLINE = "online"
"""The planner part of the online re-optimiser's approaches: the CP-SAT schedule of
:mod:`epds.optimum` re-solved at each event, paths and take-offs together."""

ONLINE_REGIMES = (Regime.ORACLE, Regime.LANDING_REPORT)
"""The regimes it runs under: stays known with the request, or when the drone lands."""

ONLINE_APPROACHES: dict[str, Approach] = {f"{ONLINE}/{regime}": Approach(ONLINE, regime) for regime in ONLINE_REGIMES}
"""The online re-optimiser by name (``online/oracle``, ``online/landing-report``)."""

RUNNERS: dict[str, str] = {ONLINE: "epds.optimum.online:run_online"}
"""Approaches not flown by a planner's composition, by planner part: the function that runs one
(``module:function``, called as :func:`epds.simulation.simulate` is), imported by name as the
module sits above the simulation (:mod:`epds.optimum` imports it)."""

REPLAY_ONLY = frozenset(RUNNERS)
"""Planner parts whose approaches need the replay's draws (the whole instance known to solve
it): no other backend can run them."""
REPLAY_ONLY_REASON = ("they solve over every flight's drawn time and energy, which no backend but the replay can "
                      "tell before it flies; run them with `epds simulate`")
"""Why, in the words of every refusal."""

EVERY_APPROACH: dict[str, Approach] = {**APPROACHES, **PRIORITY_APPROACHES, **ONLINE_APPROACHES}
"""Every approach by name, whatever its discipline."""


def describe_approaches() -> str:
    """Every approach name in a few words, for a command line's help and a bad name's error."""
    return (f"an alias ({', '.join(ALIASES)}), planner/regime or planner/regime/discipline, with a planner of "
            f"{', '.join(PLANNERS)}, a regime of {', '.join(str(r) for r in Regime)} and a discipline of "
            f"{', '.join(str(d) for d in Discipline if d is not Discipline.FCFS)} ({Discipline.FCFS} without one), "
            f"or the online re-optimiser ({', '.join(ONLINE_APPROACHES)}, replay only)")


REASON_UNREACHABLE = "unreachable within battery range"
REASON_PAYLOAD = "payload too heavy"
REASON_INVALID = "invalid request"
REASON_CRASH = str(Outcome.CRASH)
"""A flight that ended in the air (a crash, a battery spent hovering); a failed landing gives
its own outcome, ``off_pad`` or ``blown_away`` (:class:`~epds.core.events.Outcome`)."""
REASON_NO_DRONE = "its drone was lost"
"""A request whose drone failed an earlier request it served (drones that serve several in turn)."""


def approach(name: str) -> Approach:
    try:
        return EVERY_APPROACH[name]
    except KeyError:
        raise ConfigError(f"approach '{name}' is unknown; choose {describe_approaches()}") from None


def approach_names(text: str) -> tuple[str, ...]:
    """Comma-separated approach names (an option's value), each known and given once.

    >>> approach_names("astar/oracle, epds")
    ('astar/oracle', 'epds')
    """
    names = tuple(name.strip() for name in text.split(","))
    for name in names:
        approach(name)
    if len(set(names)) != len(names):
        raise ConfigError(f"{text!r} names an approach twice; give each once")
    return names


def regime(name: str) -> Regime:
    try:
        return Regime(name)
    except ValueError:
        raise ConfigError(f"regime '{name}' is unknown; choose one of {', '.join(str(r) for r in Regime)}") from None

"""Pad-aware routing around the stays earlier plans promised too: the `pad-aware-promised` approach.

:mod:`epds.planning.pad_aware` sees the pads' timelines as the control center holds them, and
the control center holds only the leg each drone has asked for: the later stops of the plans
made before are not there yet. On a city's day every request then plans through the same
central stations, lands in gaps that other drones' later legs will take first, and queues
there leg after leg. This planner also keeps each plan's stops after its first
(:class:`PromisedStays`: per node, the pads' timelines of the stays promised but not
necessarily reserved yet) and lands only where both the control center's timelines and the
promises leave the pad free for the whole stay (:meth:`epds.definitions.Node.earliest_slot`
with ``also``). Each request thus plans around every path planned before it, in the order
the drones became ready (prioritised planning): the gaps it finds are still free when it asks
for them unless a flight or a stay ran longer than planned.

The search is pad-aware's, exact over the timelines it is given; what differs is what it is
given, so it is an approach of its own and ``pad-aware`` keeps its meaning. With nothing
promised it is ``pad-aware``: the same path, pads and landings. A promise is kept after its
drone has reserved the pad (the same interval in both sets), until it has ended before the
simulation's clock (:meth:`PromisedStays.forget_before`): no search made from then on reaches
back to it, and a day's promises would otherwise pile up at every station.

>>> from epds.simulation import load_settings, load_network
>>> net = load_network("cbd7", load_settings())
>>> rate = net.drone.recharge_rate_mah_per_s
>>> promised = PromisedStays(net)
>>> first = plan(net, "N1", "N6", speed=0.06, recharge_rate=rate, payload_g=0, promised=promised)
>>> first.path, sorted(promised.nodes)
(('N1', 'N2', 'N5', 'N6'), ['N5', 'N6'])
>>> second = plan(net, "N1", "N6", speed=0.06, recharge_rate=rate, payload_g=0, promised=promised)
>>> second.stops[-1].landing_s > first.stops[-1].landing_s or second.stops[-1].pad != first.stops[-1].pad
True
"""

from __future__ import annotations

import itertools
from dataclasses import replace
from collections.abc import Mapping, Sequence

from epds.definitions import Node, ReservationError
from epds.network import SkywayNetwork
from epds.planning import PROMISING_PLANNERS, WaitFunction
from epds.planning.pad_aware import PadAwarePlan
from epds.planning.pad_aware import plan as pad_aware_plan


class PromisedStays:
    """The stays the plans of one simulation have promised the stations after their first leg
    (that one is asked for at once), as one :class:`Node` per station promised to."""

    def __init__(self, network: SkywayNetwork):
        self.network = network
        self.nodes: dict[str, Node] = {}
        self._anonymous = itertools.count(-1, -1)
        self._promised_by: dict[int, list[str]] = {}
        self._added = 0
        self._kept = 0

    def promise(self, plan: PadAwarePlan, owner: int | None = None) -> None:
        """Add the stops of ``plan`` after its first on the pads it chose, for request ``owner``
        (its earlier promises withdrawn first: a plan made again replaces them); a plan of no
        request gets an id of its own. A stop that no longer fits among the promises (the
        timelines changed it) is left out."""
        if owner is None:
            owner = next(self._anonymous)
        self.withdraw(owner)
        kept = self._promised_by.setdefault(owner, [])
        for stop in plan.stops[1:]:
            station = self.nodes.get(stop.node) or Node(stop.node, self.network.pad_count(stop.node))
            try:
                self.nodes[stop.node], _ = station.reserve(owner, stop.landing_s, stop.landing_s + stop.stay_s,
                                                          pad=stop.pad, fresh=True)
            except ReservationError:
                continue
            kept.append(stop.node)
            self._added += 1

    def withdraw(self, owner: int) -> None:
        """Take back every stay promised for request ``owner``."""
        for node in self._promised_by.pop(owner, ()):
            self.nodes[node] = self.nodes[node].release(owner)

    def forget_before(self, now_s: float) -> None:
        """Forget the promised stays that ended before ``now_s``, the simulation's clock, which
        only moves on: every later search starts at ``now_s`` or after, where a stay that has
        ended changes no landing (:meth:`Node.earliest_on_pad`). The stations are swept once
        as many stays have been promised since the last sweep as it kept, so a promise costs
        a constant share of the sweeps."""
        if self._added <= max(self._kept, len(self.nodes)):
            return
        kept = 0
        for node_id, node in list(self.nodes.items()):
            status = []
            for timeline in node.status:
                current = []
                for interval in timeline:
                    if interval.end_s is not None and interval.end_s < now_s:
                        self._forget(interval.drone, node_id)
                    else:
                        current.append(interval)
                status.append(tuple(current))
                kept += len(current)
            self.nodes[node_id] = replace(node, status=tuple(status))
        self._added, self._kept = 0, kept

    def _forget(self, owner: int, node: str) -> None:
        nodes = self._promised_by.get(owner)
        if nodes is not None:
            nodes.remove(node)
            if not nodes:
                del self._promised_by[owner]


def promised_stays(network: SkywayNetwork, planner_name: str | None) -> PromisedStays | None:
    """The stays one simulation's plans promise the stations, for a planner that plans around
    them (:data:`~epds.planning.PROMISING_PLANNERS`); None for every other."""
    return PromisedStays(network) if planner_name in PROMISING_PLANNERS else None


def plan(network: SkywayNetwork, src: str, dst: str, *, speed: float, recharge_rate: float, payload_g: float,
         capacity_mah: float | None = None, wait_at: WaitFunction | None = None, depart_s: float = 0.0,
         nodes: Mapping[str, Node] | None = None, recharge_at_destination: bool = True,
         promised: PromisedStays | None = None, avoid: frozenset[str] = frozenset(),
         owner: int | None = None, incumbent: Sequence[str] | None = None) -> PadAwarePlan:
    """The pad-aware plan around the timelines ``nodes`` and the stays ``promised`` (none
    where it is not given, as in the up-front composition); it is promised in turn, for
    request ``owner``. Request ``owner``'s own earlier promises are not in its way: a plan
    made again for it reads the stays promised without them."""
    if promised is not None and owner is not None:
        promised.withdraw(owner)
    found = pad_aware_plan(network, src, dst, speed=speed, recharge_rate=recharge_rate, payload_g=payload_g,
                           capacity_mah=capacity_mah, wait_at=wait_at, depart_s=depart_s, nodes=nodes,
                           recharge_at_destination=recharge_at_destination,
                           promised=None if promised is None else promised.nodes, avoid=avoid,
                           incumbent=incumbent, algorithm="pad-aware-promised")
    if promised is not None:
        promised.promise(found, owner)
    return found

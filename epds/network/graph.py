"""The skyway network the planners and the scheduler ask: a ``networkx.DiGraph`` of rooftop
nodes with pads and directed segments, each with its time and energy at any cruise speed and
payload, and the tables derived from it once (adjacency per speed, :meth:`SkywayNetwork.memo`).

Every directed segment ``u -> v`` carries its geometry (horizontal ``length_m``, flown
``path_m``: climb + cruise + descent), the time of its vertical legs and hovers
(``fixed_s``), so that at cruise speed V its flight time is ``fixed_s + length_m / V``, and
its energy flown empty at the dataset's speed (``energy_ref_mah``). Energy scales with flight
time at other speeds (a nano-quadcopter at 2-10 cm/s draws about its hover power all along)
and with the payload through the drone's current-mass line
(:meth:`epds.definitions.DroneSpec.payload_factor`). Where those values come from is
:mod:`epds.network.segments`.
"""

from __future__ import annotations

import math

import networkx as nx

from epds.core.errors import ConfigError, RouteError
from epds.definitions import DroneSpec
from epds.network.measurements import Measurements
from epds.network.sites import XYZ


class SkywayNetwork:
    """A directed skyway graph with the time and energy of every segment.

    ``graph`` is the networkx storage (node attributes ``position``, ``pad_count``; edge
    attributes as described in the module docstring); the methods answer what the planners
    and the scheduler ask.
    """

    def __init__(self, name: str, graph: nx.DiGraph, drone: DroneSpec, measurements: Measurements):
        self.name = name
        self.graph = graph
        self.drone = drone
        self.measurements = measurements
        self.reference_speed_mps = measurements.speed_mps
        self._adjacency: dict[float, dict[str, tuple[tuple[str, float, float], ...]]] = {}
        self._energy_per_m: dict[float, float] = {}
        self._xy = {node: tuple(data["position"][:2]) for node, data in graph.nodes(data=True)}
        self._segments = {(u, v): data for u, v, data in graph.edges(data=True)}
        self._memo: dict[tuple, object] = {}

    def with_drone(self, drone: DroneSpec) -> SkywayNetwork:
        """The same network flown by another drone (its graph and measurements shared)."""
        return SkywayNetwork(self.name, self.graph, drone, self.measurements)

    def __repr__(self) -> str:
        return f"SkywayNetwork({self.name!r}, {self.graph.number_of_nodes()} nodes, " \
               f"{self.graph.number_of_edges()} directed segments)"

    @property
    def nodes(self) -> tuple[str, ...]:
        return tuple(self.graph.nodes)

    def check_node(self, node: str) -> None:
        if node not in self.graph:
            shown = ", ".join(self.nodes[:12]) + (", ..." if len(self.nodes) > 12 else "")
            raise RouteError(f"unknown node '{node}' in network {self.name}; known nodes: {shown}")

    def position(self, node: str) -> XYZ:
        self.check_node(node)
        return self.graph.nodes[node]["position"]

    def pad_count(self, node: str) -> int:
        self.check_node(node)
        return int(self.graph.nodes[node]["pad_count"])

    def neighbours(self, node: str) -> tuple[str, ...]:
        self.check_node(node)
        return tuple(self.graph.successors(node))

    def segment(self, u: str, v: str) -> dict:
        """Attributes of the directed segment ``u -> v``."""
        data = self._segments.get((u, v))
        if data is not None:
            return data
        self.check_node(u)
        self.check_node(v)
        if not self.graph.has_edge(u, v):
            raise RouteError(f"no skyway segment from {u} to {v} in network {self.name}; "
                             f"{u} connects to {', '.join(self.neighbours(u)) or 'nothing'}")
        return self.graph.edges[u, v]

    def flight_s(self, u: str, v: str, speed_mps: float) -> float:
        data = self.segment(u, v)
        return data["fixed_s"] + data["length_m"] / speed_mps

    def energy_mah(self, u: str, v: str, speed_mps: float, payload_g: float = 0.0) -> float:
        data = self.segment(u, v)
        flight = data["fixed_s"] + data["length_m"] / speed_mps
        return data["energy_ref_mah"] * flight / data["flight_ref_s"] * self.drone.payload_factor(payload_g)

    def horizontal_m(self, a: str, b: str) -> float:
        pa, pb = self._xy.get(a), self._xy.get(b)
        if pa is None or pb is None:
            self.check_node(a)
            self.check_node(b)
        return math.hypot(pa[0] - pb[0], pa[1] - pb[1])

    def memo(self, key: tuple, build):
        """A table derived from this network once and kept (``build()`` makes it): the planners'
        per-request costs, which thousands of requests with the same drone share."""
        value = self._memo.get(key)
        if value is None:
            value = self._memo[key] = build()
        return value

    def adjacency(self, speed_mps: float) -> dict[str, tuple[tuple[str, float, float], ...]]:
        """``{u: ((v, flight_s, empty energy mAh), ...)}`` at ``speed_mps``, neighbours sorted."""
        speed_mps = _check_speed(speed_mps)
        cached = self._adjacency.get(speed_mps)
        if cached is None:
            cached = {}
            for u in self.graph.nodes:
                rows = []
                for v in sorted(self.graph.successors(u)):
                    data = self.graph.edges[u, v]
                    flight = data["fixed_s"] + data["length_m"] / speed_mps
                    rows.append((v, flight, data["energy_ref_mah"] * flight / data["flight_ref_s"]))
                cached[u] = tuple(rows)
            self._adjacency[speed_mps] = cached
        return cached

    def min_energy_per_m(self, speed_mps: float) -> float:
        """Smallest empty-drone energy per metre of horizontal length over all segments."""
        speed_mps = _check_speed(speed_mps)
        cached = self._energy_per_m.get(speed_mps)
        if cached is None:
            rates = [energy / self.graph.edges[u, v]["length_m"]
                     for u, rows in self.adjacency(speed_mps).items() for v, _, energy in rows]
            cached = min(rates) if rates else 0.0
            self._energy_per_m[speed_mps] = cached
        return cached


def _check_speed(speed_mps: float) -> float:
    speed = float(speed_mps)
    if not math.isfinite(speed) or speed <= 0:
        raise ConfigError(f"cruise speed {speed_mps!r} m/s is not a speed; give a positive value (paper: 0.02-0.10)")
    return speed

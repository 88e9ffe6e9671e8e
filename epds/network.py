"""Skyway networks: rooftop nodes with pads, and directed segments with time and energy.

A network is a ``networkx.DiGraph``. Every directed segment ``u -> v`` carries its geometry
(horizontal ``length_m``, flown ``path_m``: climb + cruise + descent), the time of its
vertical legs and hovers (``fixed_s``), so that at cruise speed V its flight time is
``fixed_s + length_m / V``, and its energy flown empty at the dataset's speed
(``energy_ref_mah``). Energy scales with flight time at other speeds (a nano-quadcopter at
2-10 cm/s draws about its hover power all along) and with the payload through the drone's
current-mass line (:meth:`epds.model.DroneSpec.payload_factor`).

Where the energies come from, as in the paper:

- a segment flown in the dataset (``cbd7``, in the direction it was flown) takes the mean of
  its recorded energies and flight times;
- any other segment (the other networks, and a cbd7 direction the dataset never flew) takes
  the recorded segment whose direction vector (roof to roof, 3-D) is most similar by cosine
  similarity, its energy multiplied by the ratio of the flown path lengths.

Networks by name (:func:`build_network`): ``cbd7`` (the shipped layout), ``cbd36`` (cbd7 plus
29 generated nodes in a larger CBD, neighbours joined), ``full:N`` (the first N nodes of
cbd36, every pair joined, 7 <= N <= 36), ``random:N[:SEED]`` (a random geometric network
of N nodes at cbd7's density, for scale tests), ``city:N[:SEED]`` (a city-sized skyway,
:mod:`epds.city`) and ``file:PATH`` (a skyway read from a GeoJSON or CSV file, also named by a
path ending in .geojson, .json or .csv). Every one takes its segments' times and energies from
:func:`assemble`.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import networkx as nx
import numpy as np

from epds.core.config import Field, check_section, read_toml
from epds.core.dataset_files import FLIGHTS, MANIFEST, verified_dataset
from epds.core.errors import ConfigError, RouteError
from epds.core.layout import CityLayout, load_layout
from epds.core.limits import MAX_NODES, MAX_SEED
from epds.model import DroneSpec
from epds.core.flight_plan import PlanSettings, load_plan_settings
from epds.core.paths import resolve, shipped

XYZ = tuple[float, float, float]

_NETWORK_SPEC = {
    "cbd36_ground": Field(list),
    "cbd36_nodes": Field(int, minimum=8, maximum=500),
    "cbd36_seed": Field(int, minimum=0),
    "min_spacing_m": Field(float, minimum=0.0, exclusive_minimum=True),
    "max_segment_m": Field(float, minimum=0.0, exclusive_minimum=True),
    "roof_min_m": Field(float, minimum=0.0, exclusive_minimum=True),
    "roof_max_m": Field(float, minimum=0.0, exclusive_minimum=True),
    "two_pad_share": Field(float, minimum=0.0, maximum=1.0),
    "clearance_m": Field(float, minimum=0.0, exclusive_minimum=True),
    "random_density_per_m2": Field(float, minimum=0.0, exclusive_minimum=True),
    "random_radius_m": Field(float, minimum=0.0, exclusive_minimum=True),
    "random_seed": Field(int, minimum=0),
    "city": Field(str, required=False, default="assets/cities/city.toml"),
}
_FLIGHT_SPEC = {"plan": Field(str)}
MAX_FULL_NODES = 36
MIN_FULL_NODES = 7


@dataclass(frozen=True)
class NetworkSettings:
    """The ``[network]`` and ``[flight]`` sections of ``configs/simulation.toml``."""

    cbd36_ground: tuple[float, float, float, float]
    cbd36_nodes: int
    cbd36_seed: int
    min_spacing_m: float
    max_segment_m: float
    roof_min_m: float
    roof_max_m: float
    two_pad_share: float
    clearance_m: float
    random_density_per_m2: float
    random_radius_m: float
    random_seed: int
    kinematics: PlanSettings
    city: str = "assets/cities/city.toml"
    """The city generator's parameter file (:func:`epds.city.load_city_settings`)."""


def network_settings(network: dict, flight: dict, where: str) -> NetworkSettings:
    """Validate the ``[network]`` and ``[flight]`` tables."""
    values = check_section(network, _NETWORK_SPEC, f"{where} [network]")
    ground = values["cbd36_ground"]
    if len(ground) != 4 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in ground):
        raise ConfigError(f"{where} [network] cbd36_ground must be [xmin, xmax, ymin, ymax], got {ground!r}")
    xmin, xmax, ymin, ymax = (float(v) for v in ground)
    if xmin >= xmax or ymin >= ymax:
        raise ConfigError(f"{where} [network] cbd36_ground {ground} is empty; use xmin < xmax, ymin < ymax")
    if values["roof_min_m"] > values["roof_max_m"]:
        raise ConfigError(f"{where} [network] roof_min_m is above roof_max_m; swap them")
    values["cbd36_ground"] = (xmin, xmax, ymin, ymax)
    plan = check_section(flight, _FLIGHT_SPEC, f"{where} [flight]")["plan"]
    return NetworkSettings(kinematics=load_plan_settings(resolve(plan)), **values)


def load_network_settings(path: str | Path | None = None) -> NetworkSettings:
    path = Path(path) if path is not None else shipped("configs", "simulation.toml")
    raw = read_toml(path)
    for section in ("network", "flight"):
        if section not in raw:
            raise ConfigError(f"{path}: missing section [{section}]")
    return network_settings(raw["network"], raw["flight"], str(path))


@dataclass(frozen=True)
class RecordedSegment:
    """One flown segment of the dataset; ``energy_mah`` is normalised to an empty drone."""

    flight_id: int
    segment: int
    src: str
    dst: str
    flight_s: float
    energy_mah: float
    payload_g: float
    wind: str
    outcome: str


@dataclass(frozen=True)
class Measurements:
    """The dataset's segments grouped by direction, and the speed they were flown at.

    ``by_segment`` holds the completed segments (their means are the network's estimates);
    ``crashes`` the segments that ended in a crash, which a replay serves as crashes.
    """

    source: str
    speed_mps: float
    by_segment: dict[tuple[str, str], tuple[RecordedSegment, ...]]
    crashes: dict[tuple[str, str], tuple[RecordedSegment, ...]]

    def mean_flight_s(self, key: tuple[str, str]) -> float:
        return self._means[key][0]

    def mean_energy_mah(self, key: tuple[str, str]) -> float:
        return self._means[key][1]

    @cached_property
    def _means(self) -> dict[tuple[str, str], tuple[float, float]]:
        """Each direction's mean flight time and energy, worked out once (a replay asks for
        them at every segment it serves)."""
        return {key: (float(np.mean([r.flight_s for r in records])), float(np.mean([r.energy_mah for r in records])))
                for key, records in self.by_segment.items()}


def load_measurements(dataset: str | Path, drone: DroneSpec) -> Measurements:
    """Recorded segments of a generated dataset (``flights.parquet`` + ``manifest.json``)."""
    import pyarrow.parquet as pq

    folder = resolve(dataset)
    manifest = verified_dataset(folder)
    flights = folder / FLIGHTS
    speed = _dataset_speed(folder, manifest)
    table = pq.read_table(flights).to_pylist()
    grouped: dict[tuple[str, str], list[RecordedSegment]] = {}
    crashed: dict[tuple[str, str], list[RecordedSegment]] = {}
    for row in table:
        payload = float(row["payload_g"])
        energy = float(row["energy_mah"]) / drone.payload_factor(payload)
        record = RecordedSegment(int(row["flight_id"]), int(row["segment"]), str(row["src"]),
                                 str(row["dst"]), float(row["flight_s"]), energy, payload,
                                 str(row["wind"]), str(row["outcome"]))
        if record.flight_s <= 0:
            continue
        if record.outcome == "ok" and record.energy_mah > 0:
            grouped.setdefault((record.src, record.dst), []).append(record)
        elif record.outcome != "ok":
            crashed.setdefault((record.src, record.dst), []).append(record)
    if not grouped:
        raise ConfigError(f"{flights} holds no completed segment to take energies from")

    def ordered(groups):
        return {k: tuple(sorted(v, key=lambda r: (r.flight_id, r.segment))) for k, v in sorted(groups.items())}

    return Measurements(str(folder), speed, ordered(grouped), ordered(crashed))


def _dataset_speed(folder: Path, manifest: dict) -> float:
    try:
        speed = float(manifest["config"]["speed_mps"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ConfigError(
            f"{folder / MANIFEST}: cannot read the cruise speed the dataset was flown at ({exc}); "
            "regenerate the dataset with `skysim dataset`"
        ) from exc
    if not math.isfinite(speed) or speed <= 0:
        raise ConfigError(f"{folder / MANIFEST}: speed_mps {speed} is not a speed")
    return speed


@dataclass(frozen=True)
class Site:
    """A rooftop node: roof centre and pad count."""

    id: str
    position: XYZ
    pad_count: int


@dataclass(frozen=True)
class Corridor:
    """An undirected skyway flown at ``cruise_m``; flown from ``b`` to ``a`` one lane higher."""

    a: str
    b: str
    cruise_m: float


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


def cosine_similarity(a: Sequence[float], b: Sequence[float]) -> float:
    na, nb = math.sqrt(sum(x * x for x in a)), math.sqrt(sum(x * x for x in b))
    if na == 0 or nb == 0:
        return 0.0
    return sum(x * y for x, y in zip(a, b)) / (na * nb)


@dataclass(frozen=True)
class Reference:
    """A recorded cbd7 direction that other segments are matched to (mean time and energy)."""

    key: tuple[str, str]
    vector: XYZ
    path_m: float
    flight_s: float
    energy_mah: float


def _segment_geometry(u: Site, v: Site, corridor: Corridor, kin: PlanSettings) -> dict:
    length = math.hypot(v.position[0] - u.position[0], v.position[1] - u.position[1])
    lane = 0.0 if u.id == corridor.a else kin.return_lane_offset_m
    climb, descent, fixed = kin.vertical_legs(u.position[2], v.position[2], corridor.cruise_m + lane)
    vector = tuple(v.position[i] - u.position[i] for i in range(3))
    return {"length_m": length, "path_m": climb + length + descent, "model_fixed_s": fixed,
            "vector": vector}


def _references(sites: dict[str, Site], corridors: dict[frozenset, Corridor], kin: PlanSettings,
                measurements: Measurements) -> list[Reference]:
    out = []
    for (src, dst) in measurements.by_segment:
        corridor = corridors.get(frozenset((src, dst)))
        if corridor is None or src not in sites or dst not in sites:
            continue
        geometry = _segment_geometry(sites[src], sites[dst], corridor, kin)
        out.append(Reference((src, dst), geometry["vector"], geometry["path_m"],
                              measurements.mean_flight_s((src, dst)),
                              measurements.mean_energy_mah((src, dst))))
    if not out:
        raise ConfigError(f"{measurements.source}: no recorded segment lies on the cbd7 layout; "
                          "use a dataset flown on cbd7")
    return out


def best_match(vector: Sequence[float], path_m: float, references: Sequence[Reference]) -> tuple[Reference, float]:
    """The reference most similar in direction (cosine), ties to the closest length."""
    scored = [(-cosine_similarity(vector, r.vector), abs(math.log(path_m / r.path_m)), r.key, r)
              for r in references]
    best = min(scored, key=lambda s: s[:3])
    return best[3], -best[0]


def _calibration(references: Sequence[Reference], sites: dict[str, Site],
                 corridors: dict[frozenset, Corridor], kin: PlanSettings, speed: float) -> float:
    """Measured over modelled time of the vertical legs and hovers, over the recorded segments."""
    ratios = []
    for ref in references:
        src, dst = ref.key
        geometry = _segment_geometry(sites[src], sites[dst], corridors[frozenset(ref.key)], kin)
        measured_fixed = ref.flight_s - geometry["length_m"] / speed
        if geometry["model_fixed_s"] > 0 and measured_fixed > 0:
            ratios.append(measured_fixed / geometry["model_fixed_s"])
    return float(np.mean(ratios)) if ratios else 1.0


def assemble(name: str, sites: Sequence[Site], corridors: Iterable[Corridor], drone: DroneSpec,
             measurements: Measurements, settings: NetworkSettings, reference_sites: dict[str, Site],
             reference_corridors: dict[frozenset, Corridor]) -> SkywayNetwork:
    """Build the directed graph: measured directions first, the others cosine-matched."""
    kin = settings.kinematics
    speed = measurements.speed_mps
    references = _references(reference_sites, reference_corridors, kin, measurements)
    calibration = _calibration(references, reference_sites, reference_corridors, kin, speed)
    by_key = {r.key: r for r in references}
    site_of = {s.id: s for s in sites}
    graph = nx.DiGraph(name=name)
    for site in sites:
        graph.add_node(site.id, position=site.position, pad_count=site.pad_count)
    for corridor in corridors:
        for u, v in ((corridor.a, corridor.b), (corridor.b, corridor.a)):
            geometry = _segment_geometry(site_of[u], site_of[v], corridor, kin)
            measured = by_key.get((u, v))
            same_place = measured is not None and reference_sites.get(u) == site_of[u] \
                and reference_sites.get(v) == site_of[v]
            if same_place:
                fixed = max(measured.flight_s - geometry["length_m"] / speed, 0.0)
                flight_ref = fixed + geometry["length_m"] / speed
                energy_ref = measured.energy_mah * flight_ref / measured.flight_s
                count = len(measurements.by_segment[(u, v)])
                attrs = {"fixed_s": fixed, "energy_ref_mah": energy_ref, "draw_from": (u, v),
                         "similarity": 1.0, "distance_ratio": 1.0,
                         "source": f"measured: mean of {count} recorded flight{'' if count == 1 else 's'} of {u}-{v}"}
            else:
                match, similarity = best_match(geometry["vector"], geometry["path_m"], references)
                ratio = geometry["path_m"] / match.path_m
                fixed = geometry["model_fixed_s"] * calibration
                attrs = {"fixed_s": fixed, "energy_ref_mah": match.energy_mah * ratio,
                         "draw_from": match.key, "similarity": similarity, "distance_ratio": ratio,
                         "source": f"cosine-matched to {match.key[0]}-{match.key[1]} "
                                   f"(similarity {similarity:.3f}) x distance ratio {ratio:.3f}"}
            attrs["flight_ref_s"] = attrs["fixed_s"] + geometry["length_m"] / speed
            graph.add_edge(u, v, length_m=geometry["length_m"], path_m=geometry["path_m"],
                           vector=geometry["vector"], **attrs)
    return SkywayNetwork(name, graph, drone, measurements)


def layout_sites(layout: CityLayout) -> tuple[dict[str, Site], dict[frozenset, Corridor]]:
    sites = {n.id: Site(n.id, tuple(float(c) for c in n.position), n.pad_count) for n in layout.nodes.values()}
    corridors = {frozenset((e.a, e.b)): Corridor(e.a, e.b, e.cruise_altitude) for e in layout.edges}
    return sites, corridors


def cbd7(drone: DroneSpec, measurements: Measurements, settings: NetworkSettings,
         layout: CityLayout | None = None) -> SkywayNetwork:
    """The shipped 7-node CBD, its 12 corridors flown both ways."""
    layout = layout or load_layout()
    sites, corridors = layout_sites(layout)
    return assemble("cbd7", list(sites.values()), corridors.values(), drone, measurements, settings,
                    sites, corridors)


def _generated_sites(base: Sequence[Site], count: int, ground: tuple[float, float, float, float],
                     rng: np.random.Generator, settings: NetworkSettings, prefix: str) -> list[Site]:
    """``count`` new roofs placed one by one, each at least ``min_spacing_m`` from all others."""
    xmin, xmax, ymin, ymax = ground
    margin = 0.12
    placed = [np.array(s.position[:2]) for s in base]
    sites = []
    attempts = 0
    limit = 2000 * max(count, 1)
    while len(sites) < count:
        attempts += 1
        if attempts > limit:
            raise ConfigError(
                f"cannot place {count} nodes {settings.min_spacing_m} m apart on ground {list(ground)}; "
                "enlarge the ground or lower min_spacing_m"
            )
        point = np.array([rng.uniform(xmin + margin, xmax - margin), rng.uniform(ymin + margin, ymax - margin)])
        if placed and min(float(np.hypot(*(point - p))) for p in placed) < settings.min_spacing_m:
            continue
        roof = float(rng.uniform(settings.roof_min_m, settings.roof_max_m))
        pads = 2 if rng.random() < settings.two_pad_share else 1
        placed.append(point)
        sites.append(Site(f"{prefix}{len(base) + len(sites) + 1}", (float(point[0]), float(point[1]), roof), pads))
    return sites


def level_corridor(a: Site, b: Site, settings: NetworkSettings) -> Corridor:
    """A generated segment's corridor: the taller end roof plus the clearance."""
    return Corridor(a.id, b.id, max(a.position[2], b.position[2]) + settings.clearance_m)


def gabriel_pairs(sites: Sequence[Site], max_length: float) -> list[tuple[int, int]]:
    """Pairs no closer third node sits between (Gabriel graph), up to ``max_length`` long."""
    xy = np.array([s.position[:2] for s in sites])
    pairs = []
    for i in range(len(sites)):
        lengths = np.hypot(*(xy[i + 1:] - xy[i]).T)
        for offset in np.flatnonzero(lengths <= max_length):
            j = i + 1 + int(offset)
            length = float(lengths[offset])
            middle = (xy[i] + xy[j]) / 2
            radius = length / 2
            distances = np.hypot(*(xy - middle).T)
            distances[[i, j]] = np.inf
            if np.all(distances >= radius):
                pairs.append((i, j))
    return pairs


def _connect(sites: Sequence[Site], pairs: set[tuple[int, int]]) -> set[tuple[int, int]]:
    """Add the shortest links between components until every node is reachable."""
    xy = np.array([s.position[:2] for s in sites])
    graph = nx.Graph()
    graph.add_nodes_from(range(len(sites)))
    graph.add_edges_from(pairs)
    pairs = set(pairs)
    while not nx.is_connected(graph):
        components = [sorted(c) for c in nx.connected_components(graph)]
        first = components[0]
        rest = [i for c in components[1:] for i in c]
        gaps = np.hypot(*(xy[first][:, None, :] - xy[rest][None, :, :]).transpose(2, 0, 1))
        a, b = np.unravel_index(int(np.argmin(gaps)), gaps.shape)
        pair = tuple(sorted((first[a], rest[b])))
        pairs.add(pair)
        graph.add_edge(*pair)
    return pairs


def cbd36_sites(settings: NetworkSettings, layout: CityLayout | None = None) -> list[Site]:
    """cbd7's seven nodes followed by the generated ones, in a fixed order."""
    layout = layout or load_layout()
    base, _ = layout_sites(layout)
    rng = np.random.default_rng(settings.cbd36_seed)
    extra = _generated_sites(list(base.values()), settings.cbd36_nodes - len(base), settings.cbd36_ground,
                             rng, settings, "N")
    return list(base.values()) + extra


def cbd36(drone: DroneSpec, measurements: Measurements, settings: NetworkSettings,
          layout: CityLayout | None = None) -> SkywayNetwork:
    """The paper's augmented network: cbd7's corridors plus Gabriel neighbours of the new nodes."""
    layout = layout or load_layout()
    base_sites, base_corridors = layout_sites(layout)
    sites = cbd36_sites(settings, layout)
    index = {s.id: i for i, s in enumerate(sites)}
    pairs = {tuple(sorted((index[c.a], index[c.b]))) for c in base_corridors.values()}
    for i, j in gabriel_pairs(sites, settings.max_segment_m):
        if sites[i].id in base_sites and sites[j].id in base_sites:
            continue
        pairs.add((i, j))
    pairs = _connect(sites, pairs)
    corridors = []
    for i, j in sorted(pairs):
        key = frozenset((sites[i].id, sites[j].id))
        corridors.append(base_corridors.get(key) or level_corridor(sites[i], sites[j], settings))
    name = "cbd36" if settings.cbd36_nodes == 36 else f"cbd{settings.cbd36_nodes}"
    return assemble(name, sites, corridors, drone, measurements, settings, base_sites, base_corridors)


def full(count: int, drone: DroneSpec, measurements: Measurements, settings: NetworkSettings,
         layout: CityLayout | None = None) -> SkywayNetwork:
    """The first ``count`` nodes of cbd36 with every pair joined (paper: 7-36 nodes)."""
    if not MIN_FULL_NODES <= count <= min(MAX_FULL_NODES, settings.cbd36_nodes):
        raise ConfigError(f"full:{count}: a fully connected network takes {MIN_FULL_NODES} to "
                          f"{min(MAX_FULL_NODES, settings.cbd36_nodes)} nodes (the nodes of cbd36)")
    layout = layout or load_layout()
    base_sites, base_corridors = layout_sites(layout)
    sites = cbd36_sites(settings, layout)[:count]
    corridors = []
    for i in range(len(sites)):
        for j in range(i + 1, len(sites)):
            key = frozenset((sites[i].id, sites[j].id))
            corridors.append(base_corridors.get(key) or level_corridor(sites[i], sites[j], settings))
    return assemble(f"full:{count}", sites, corridors, drone, measurements, settings, base_sites, base_corridors)


def random_geometric(count: int, seed: int, drone: DroneSpec, measurements: Measurements,
                     settings: NetworkSettings, layout: CityLayout | None = None) -> SkywayNetwork:
    """``count`` nodes on a square at cbd7's density, joined when closer than the radius."""
    if count < 2:
        raise ConfigError(f"random:{count}: a network needs at least 2 nodes")
    side = math.sqrt(count / settings.random_density_per_m2)
    rng = np.random.default_rng(seed)
    sites = _generated_sites([], count, (0.0, side, 0.0, side), rng, settings, "R")
    sites = [Site(f"R{i + 1}", s.position, s.pad_count) for i, s in enumerate(sites)]
    xy = np.array([s.position[:2] for s in sites])
    corridors = []
    for i in range(count):
        gaps = np.hypot(*(xy[i + 1:] - xy[i]).T)
        for offset in np.flatnonzero(gaps <= settings.random_radius_m):
            corridors.append(level_corridor(sites[i], sites[i + 1 + int(offset)], settings))
    return generated(f"random:{count}:{seed}", sites, corridors, drone, measurements, settings, layout)


def generated(name: str, sites: Sequence[Site], corridors: Iterable[Corridor], drone: DroneSpec,
              measurements: Measurements, settings: NetworkSettings,
              layout: CityLayout | None = None) -> SkywayNetwork:
    """A network of new sites, every segment's time and energy matched to cbd7's measured ones."""
    base_sites, base_corridors = layout_sites(layout or load_layout())
    return assemble(name, sites, corridors, drone, measurements, settings, base_sites, base_corridors)


SKYWAY_FILE_SUFFIXES = (".geojson", ".json", ".csv")
"""A network name ending in one of these is a skyway file (:mod:`epds.city`)."""
NETWORK_KINDS = "cbd7, cbd36, full:N (7-36), random:N[:SEED], city:N[:SEED] or file:PATH (.geojson, .json or .csv)"


def network_file(spec: str) -> Path | None:
    """The skyway file a network name stands for (``file:PATH`` or a path with a file suffix)."""
    text = spec.strip()
    path = text[len("file:"):] if text.startswith("file:") else text
    if not text.startswith("file:") and not path.lower().endswith(SKYWAY_FILE_SUFFIXES):
        return None
    if not path.lower().endswith(SKYWAY_FILE_SUFFIXES):
        raise ConfigError(f"network '{spec}': a skyway file must end in {', '.join(SKYWAY_FILE_SUFFIXES)} "
                          "(GeoJSON or CSV; see epds.city)")
    return Path(path)


def parse_network_name(spec: str) -> tuple[str, int | None, int | None]:
    """``("cbd7"|"cbd36"|"full"|"random"|"city"|"file", N, seed)`` from a network name on the
    command line; a file's path is :func:`network_file`'s."""
    text = spec.strip()
    if text in ("cbd7", "cbd36"):
        return text, None, None
    if network_file(text) is not None:
        return "file", None, None
    kind, _, rest = text.partition(":")
    parts = rest.split(":") if rest else []
    try:
        numbers = [int(p) for p in parts]
    except ValueError:
        numbers = []
    if kind == "full" and len(numbers) == 1:
        return kind, numbers[0], None
    if kind in ("random", "city") and len(numbers) in (1, 2):
        if not 2 <= numbers[0] <= MAX_NODES or (len(numbers) == 2 and not 0 <= numbers[1] <= MAX_SEED):
            raise ConfigError(f"network '{spec}': {kind}:N takes 2 to {MAX_NODES} nodes and a seed of 0 to "
                              f"{MAX_SEED}")
        return kind, numbers[0], numbers[1] if len(numbers) == 2 else None
    raise ConfigError(f"network '{spec}' is unknown; use {NETWORK_KINDS}")


def build_network(spec: str, drone: DroneSpec, measurements: Measurements,
                  settings: NetworkSettings | None = None) -> SkywayNetwork:
    """A network by name: ``cbd7``, ``cbd36``, ``full:N``, ``random:N[:SEED]``, ``city:N[:SEED]``
    or ``file:PATH``.

    >>> from epds.simulation import load_settings
    >>> s = load_settings()
    >>> net = build_network("cbd7", s.drone, load_measurements(s.dataset, s.drone), s.network)
    >>> len(net.nodes), net.graph.number_of_edges()
    (7, 24)
    """
    settings = settings or load_network_settings()
    kind, count, seed = parse_network_name(spec)
    if kind == "cbd7":
        return cbd7(drone, measurements, settings)
    if kind == "cbd36":
        return cbd36(drone, measurements, settings)
    if kind == "full":
        return full(count, drone, measurements, settings)
    if kind in ("city", "file"):
        from epds.city import skyway_geometry

        name, sites, corridors = skyway_geometry(spec, settings)
        return generated(name, sites, corridors, drone, measurements, settings)
    return random_geometric(count, settings.random_seed if seed is None else seed, drone, measurements, settings)


__all__ = [
    "Corridor",
    "Measurements",
    "NETWORK_KINDS",
    "NetworkSettings",
    "RecordedSegment",
    "Site",
    "SkywayNetwork",
    "best_match",
    "build_network",
    "cbd7",
    "cbd36",
    "cbd36_sites",
    "cosine_similarity",
    "full",
    "gabriel_pairs",
    "generated",
    "level_corridor",
    "load_measurements",
    "load_network_settings",
    "network_file",
    "network_settings",
    "parse_network_name",
    "random_geometric"
]

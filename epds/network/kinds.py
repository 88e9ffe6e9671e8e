"""The network kinds the paper names: ``cbd7`` (the shipped layout), ``cbd36`` (cbd7 plus 29
generated nodes in a larger CBD, neighbours joined), ``full:N`` (the first N nodes of cbd36,
every pair joined, 7 <= N <= 36) and ``random:N[:SEED]`` (a random geometric network of N
nodes at cbd7's density, for scale tests); each one's segments from
:func:`epds.network.segments.assemble`."""

from __future__ import annotations

import math
from collections.abc import Sequence

import networkx as nx
import numpy as np

from epds.core.errors import ConfigError
from epds.core.layout import CityLayout, load_layout
from epds.definitions import DroneSpec
from epds.network.graph import SkywayNetwork
from epds.network.measurements import Measurements
from epds.network.segments import assemble, generated, layout_sites
from epds.network.settings import NetworkSettings
from epds.network.sites import Site, gabriel_pairs, level_corridor

MAX_FULL_NODES = 36
MIN_FULL_NODES = 7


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

"""Every segment's time and energy, as in the paper (:func:`assemble`, the one rule every
network kind follows):

- a segment flown in the dataset (``cbd7``, in the direction it was flown) takes the mean of
  its recorded energies and flight times;
- any other segment (the other networks, and a cbd7 direction the dataset never flew) takes
  the recorded segment whose direction vector (roof to roof, 3-D) is most similar by cosine
  similarity, its energy multiplied by the ratio of the flown path lengths.

The time of the vertical legs and hovers of a segment never flown is the flight plan's,
calibrated by the ratio of measured to modelled time over the recorded segments.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import networkx as nx
import numpy as np

from epds.core.errors import ConfigError
from epds.core.flight_plan import PlanSettings
from epds.core.layout import CityLayout, load_layout
from epds.definitions import DroneSpec
from epds.network.graph import SkywayNetwork
from epds.network.measurements import Measurements
from epds.network.settings import NetworkSettings
from epds.network.sites import XYZ, Corridor, Site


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


def generated(name: str, sites: Sequence[Site], corridors: Iterable[Corridor], drone: DroneSpec,
              measurements: Measurements, settings: NetworkSettings,
              layout: CityLayout | None = None) -> SkywayNetwork:
    """A network of new sites, every segment's time and energy matched to cbd7's measured ones."""
    base_sites, base_corridors = layout_sites(layout or load_layout())
    return assemble(name, sites, corridors, drone, measurements, settings, base_sites, base_corridors)

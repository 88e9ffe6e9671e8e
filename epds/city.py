"""City-sized skyways: a generated city (``city:N[:SEED]``) and skyways read from a file.

*Real scale* is a city's size: hundreds of rooftop nodes at a dense CBD's spacing, described in
the real city's metres (``assets/cities/city.toml``) and built as a model of it at the scale
of the testbed the dataset was flown on (1:100), so that every segment lies within the lengths
the measured segments cover. A city's segments take their times and energies from
:func:`epds.network.assemble`, the rule every network follows.

The generator puts one node per block of a square grid, each moved off its block's centre by
a seeded jitter, with roof heights and pad counts drawn from the file's ranges, and joins
Gabriel neighbours no farther apart than the segment limit. Every grid neighbour lies within
the limit (checked on load), so the city is connected; the same seed gives the same city.

Skyway files hold the network's metres (the model's: x East, y North, z the roof height, as in
``assets/cities/cbd7.toml``; not longitude and latitude, and not the real city's metres):

- GeoJSON (``.geojson``, ``.json``): a FeatureCollection. A node is a Point feature with
  coordinates ``[x, y, z]`` (or ``[x, y]`` and a ``z`` or ``height`` property) and properties
  ``id`` and ``pads``, and optionally ``edges``, the ids of the nodes it is joined to. A segment
  is a LineString feature from one node's ``[x, y]`` to the other's, properties ``from``, ``to``.
- CSV (``.csv``): one row per node, header ``id,x,y,z,pads,edges``; ``edges`` (optional column)
  holds the ids of the nodes it is joined to, separated by spaces.

A pair may be listed from either end or both. Every segment cruises at its taller end roof
plus the clearance (:func:`epds.network.level_corridor`). A file is validated on load, and
:func:`write_skyway` writes one that reads back as the same network.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epds.core.atomic import atomic_path, check_writable
from epds.core.config import Field, check_section, check_sections, parse_json, read_text_file, read_toml
from epds.core.errors import ConfigError
from epds.core.limits import MAX_EDGES, MAX_NODES, MAX_PADS, MAX_SEED, MAX_SKYWAY_EXTENT_M, MAX_SKYWAY_FILE_BYTES
from epds.core.paths import resolve
from epds.network import (
    SKYWAY_FILE_SUFFIXES, Corridor, NetworkSettings, Site, gabriel_pairs, level_corridor, network_file,
    parse_network_name,
)

_CITY_SPEC = {
    "model_scale": Field(float, minimum=0.0, exclusive_minimum=True, maximum=1.0),
    "block_m": Field(float, minimum=0.0, exclusive_minimum=True, unit="m"),
    "jitter": Field(float, minimum=0.0, maximum=0.25, exclusive_maximum=True),
    "max_segment_m": Field(float, minimum=0.0, exclusive_minimum=True, unit="m"),
    "roof_min_m": Field(float, minimum=0.0, unit="m"),
    "roof_max_m": Field(float, minimum=0.0, unit="m"),
    "pad_counts": Field(list),
    "pad_shares": Field(list),
    "seed": Field(int, minimum=0, maximum=MAX_SEED),
}
CSV_COLUMNS = ("id", "x", "y", "z", "pads", "edges")
_CSV_REQUIRED = CSV_COLUMNS[:5]
_NAMED_COLUMNS = 12
"""Header names a message about a skyway CSV's header quotes (twice the columns it may have); the
rest are counted, so that a runaway header of 10^6 columns is one short line."""
_POINT_PROPERTIES = ("id", "pads", "z", "height", "edges")
_LINE_PROPERTIES = ("from", "to")
_NODE_ID = re.compile(r"[A-Za-z0-9_.\-]{1,64}")
_ENDPOINT_TOLERANCE_M = 1e-6
"""How far a LineString's end may lie from its node's roof centre (rounding in other tools)."""


@dataclass(frozen=True)
class CitySettings:
    """The generator's parameters, lengths already in the model's metres (``model_scale`` applied)."""

    source: str
    model_scale: float
    block_m: float
    jitter: float
    max_segment_m: float
    roof_min_m: float
    roof_max_m: float
    pad_counts: tuple[int, ...]
    pad_shares: tuple[float, ...]
    seed: int

    def real_m(self, model_m: float) -> float:
        """A model length in the real city's metres, for messages."""
        return model_m / self.model_scale


def load_city_settings(path: str | Path) -> CitySettings:
    """Read and validate a city file (``assets/cities/city.toml``)."""
    path = Path(path)
    where = str(path)
    raw = read_toml(path)
    check_sections(raw, ("city",), where)
    values = check_section(raw["city"], _CITY_SPEC, f"{where} [city]")
    if values["roof_min_m"] > values["roof_max_m"]:
        raise ConfigError(f"{where} [city]: roof_min_m is above roof_max_m; swap them")
    counts, shares = values["pad_counts"], values["pad_shares"]
    if not counts or not all(isinstance(c, int) and not isinstance(c, bool) and 1 <= c <= MAX_PADS for c in counts):
        raise ConfigError(f"{where} [city]: pad_counts {counts!r} must be a non-empty list of whole numbers "
                          f"from 1 to {MAX_PADS}")
    if len(set(counts)) != len(counts):
        raise ConfigError(f"{where} [city]: pad_counts {counts} names a count twice; merge their shares")
    numeric = all(isinstance(s, (int, float)) and not isinstance(s, bool) and math.isfinite(s) and s >= 0
                  for s in shares)
    if len(shares) != len(counts) or not numeric or abs(sum(shares) - 1.0) > 1e-6:
        raise ConfigError(f"{where} [city]: pad_shares {shares!r} must give one share >= 0 per pad count "
                          f"({len(counts)}) and add up to 1")
    scale = values["model_scale"]
    reach = values["block_m"] * math.hypot(1.0 + 2.0 * values["jitter"], 2.0 * values["jitter"])
    if values["max_segment_m"] < reach:
        raise ConfigError(f"{where} [city]: max_segment_m {values['max_segment_m']:g} m cannot reach a grid "
                          f"neighbour {reach:.1f} m away at the largest jitter, so the city could fall apart; "
                          "raise max_segment_m, or lower block_m or jitter")
    total = float(sum(shares))
    return CitySettings(where, scale, values["block_m"] * scale, values["jitter"], values["max_segment_m"] * scale,
                        values["roof_min_m"] * scale, values["roof_max_m"] * scale, tuple(counts),
                        tuple(float(s) / total for s in shares), values["seed"])


def city_geometry(count: int, seed: int, city: CitySettings,
                  settings: NetworkSettings) -> tuple[list[Site], list[Corridor]]:
    """The sites and corridors of ``city:count:seed``, checked as a file's would be."""
    if not 2 <= count <= MAX_NODES:
        raise ConfigError(f"city:{count}: a city takes 2 to {MAX_NODES} nodes")
    columns = math.ceil(math.sqrt(count))
    cells = np.arange(count)
    grid = np.stack([cells % columns, cells // columns], axis=1) + 0.5
    rng = np.random.default_rng(seed)
    xy = (grid + rng.uniform(-city.jitter, city.jitter, size=(count, 2))) * city.block_m
    roofs = rng.uniform(city.roof_min_m, city.roof_max_m, size=count)
    pads = rng.choice(len(city.pad_counts), size=count, p=city.pad_shares)
    sites = [Site(f"C{i + 1}", (float(xy[i, 0]), float(xy[i, 1]), float(roofs[i])), city.pad_counts[int(pads[i])])
             for i in range(count)]
    pairs = [(sites[i].id, sites[j].id, "a generated segment") for i, j in gabriel_pairs(sites, city.max_segment_m)]
    return sites, _corridors(sites, pairs, f"city:{count}:{seed} ({city.source})", city, settings)


def skyway_geometry(spec: str, settings: NetworkSettings) -> tuple[str, list[Site], list[Corridor]]:
    """The name, sites and corridors of a ``city:`` or file network name."""
    kind, count, seed = parse_network_name(spec)
    city = load_city_settings(resolve(settings.city))
    if kind == "city":
        seed = city.seed if seed is None else seed
        sites, corridors = city_geometry(count, seed, city, settings)
        return f"city:{count}:{seed}", sites, corridors
    path = network_file(spec)
    if path is None:
        raise ConfigError(f"network '{spec}' is neither a city nor a skyway file; use city:N[:SEED] or file:PATH")
    sites, corridors = read_skyway(path, city, settings)
    return f"file:{path}", sites, corridors


# -- reading ----------------------------------------------------------------------------------

def read_skyway(path: str | Path, city: CitySettings,
                settings: NetworkSettings) -> tuple[list[Site], list[Corridor]]:
    """The sites and corridors of a GeoJSON or CSV skyway file, every problem refused on load."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SKYWAY_FILE_SUFFIXES:
        raise ConfigError(f"{path}: a skyway file must end in {', '.join(SKYWAY_FILE_SUFFIXES)}")
    text = read_text_file(path, "skyway file", "skyway (.geojson, .json or .csv)", MAX_SKYWAY_FILE_BYTES)
    where = str(path)
    sites, links = _parse_csv(text, where) if suffix == ".csv" else _parse_geojson(text, where)
    return sites, _corridors(sites, links, where, city, settings)


def _site(where: str, label: str, node_id, x, y, z, pads) -> Site:
    """One node, its every value checked."""
    if not isinstance(node_id, str) or not _NODE_ID.fullmatch(node_id):
        raise ConfigError(f"{where}: {label} has id {node_id!r}; an id is 1-64 letters, digits, '_', '.' or '-'")
    name = f"node {node_id}"
    values = []
    for axis, value in (("x", x), ("y", y), ("z", z)):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise ConfigError(f"{where}: {name} {axis} must be a number of metres, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: {name} {axis} is {value!r}, not a finite number; give its metres")
        values.append(float(value))
    if max(abs(values[0]), abs(values[1]), values[2]) > MAX_SKYWAY_EXTENT_M or values[2] < 0:
        raise ConfigError(f"{where}: {name} at {values} lies beyond {MAX_SKYWAY_EXTENT_M:g} m of the origin or "
                          "below the ground; coordinates are the model's metres (the real city's times "
                          "model_scale), and a roof height is not negative")
    if not isinstance(pads, int) or isinstance(pads, bool) or not 1 <= pads <= MAX_PADS:
        raise ConfigError(f"{where}: {name} has pads {pads!r}; a node has 1 to {MAX_PADS} pads (a whole number)")
    return Site(node_id, (values[0], values[1], values[2]), pads)


def _corridors(sites: Sequence[Site], links: Sequence[tuple[str, str, str]], where: str, city: CitySettings,
               settings: NetworkSettings) -> list[Corridor]:
    """The corridors of the listed pairs, in a fixed order, after the checks every skyway passes."""
    if len(sites) < 2:
        raise ConfigError(f"{where}: holds {len(sites)} node(s); a skyway needs at least 2")
    if len(sites) > MAX_NODES:
        raise ConfigError(f"{where}: holds {len(sites)} nodes, more than {MAX_NODES}; split the city")
    index: dict[str, int] = {}
    for position, site in enumerate(sites):
        if site.id in index:
            raise ConfigError(f"{where}: node id {site.id} is given twice; node ids must be unique")
        index[site.id] = position
    pairs: set[tuple[int, int]] = set()
    for a, b, label in links:
        for end in (a, b):
            if end not in index:
                raise ConfigError(f"{where}: {label} joins unknown node '{end}'; add the node or fix the id")
        if a == b:
            raise ConfigError(f"{where}: {label} joins {a} to itself; a segment joins two different nodes")
        pairs.add((min(index[a], index[b]), max(index[a], index[b])))
    if not pairs:
        raise ConfigError(f"{where}: holds no segment; join the nodes with edges (see epds.city for the formats)")
    if len(pairs) > MAX_EDGES:
        raise ConfigError(f"{where}: holds {len(pairs)} segments, more than {MAX_EDGES}; join neighbours only")
    for i, j in sorted(pairs):
        a, b = sites[i], sites[j]
        length = math.hypot(b.position[0] - a.position[0], b.position[1] - a.position[1])
        if length == 0.0:
            raise ConfigError(f"{where}: segment {a.id}-{b.id} joins two roofs at the same x, y; move one of them")
        if length > city.max_segment_m + 1e-9:
            raise ConfigError(
                f"{where}: segment {a.id}-{b.id} is {length:.3f} m long, more than max_segment_m "
                f"{city.max_segment_m:g} m ({city.real_m(city.max_segment_m):g} m of the real city at "
                f"{city.model_scale:g} scale, {city.source}); coordinates are the model's metres: scale a real "
                "city's by model_scale, or split the segment")
    _check_connected(sites, pairs, where)
    return [level_corridor(sites[i], sites[j], settings) for i, j in sorted(pairs)]


def _check_connected(sites: Sequence[Site], pairs: set[tuple[int, int]], where: str) -> None:
    neighbours: list[list[int]] = [[] for _ in sites]
    for i, j in pairs:
        neighbours[i].append(j)
        neighbours[j].append(i)
    reached = {0}
    frontier = deque([0])
    while frontier:
        for nxt in neighbours[frontier.popleft()]:
            if nxt not in reached:
                reached.add(nxt)
                frontier.append(nxt)
    if len(reached) < len(sites):
        cut = [sites[i].id for i in range(len(sites)) if i not in reached]
        shown = ", ".join(cut[:8]) + (f" and {len(cut) - 8} more" if len(cut) > 8 else "")
        raise ConfigError(f"{where}: the skyway is not connected: {shown} cannot be reached from {sites[0].id}; "
                          "add segments joining them to the rest")


def _neighbour_ids(value, where: str, label: str) -> list[str]:
    ids = value.split() if isinstance(value, str) else value
    if not isinstance(ids, list) or not all(isinstance(i, str) for i in ids):
        raise ConfigError(f"{where}: {label} edges must list node ids, got {value!r}")
    if len(set(ids)) != len(ids):
        raise ConfigError(f"{where}: {label} lists a neighbour twice in its edges; list each once")
    return ids


def _parse_csv(text: str, where: str) -> tuple[list[Site], list[tuple[str, str, str]]]:
    rows = csv.reader(io.StringIO(text, newline=""))
    try:
        header = [h.strip() for h in next(rows)]
    except StopIteration:
        raise ConfigError(f"{where}: empty; a skyway CSV starts with the header {','.join(CSV_COLUMNS)}") from None
    except csv.Error as exc:
        raise ConfigError(f"{where}: not readable CSV ({exc}); fix the file") from None
    unknown = [h for h in header if h not in CSV_COLUMNS]
    missing = [h for h in _CSV_REQUIRED if h not in header]
    if unknown or missing or len(set(header)) != len(header):
        shown = ",".join(header[:_NAMED_COLUMNS])
        if len(header) > _NAMED_COLUMNS:
            shown += f",... ({len(header)} columns)"
        more = f" and {len(unknown) - _NAMED_COLUMNS} more" if len(unknown) > _NAMED_COLUMNS else ""
        raise ConfigError(f"{where}: header {shown} must name the columns {','.join(_CSV_REQUIRED)} "
                          f"and optionally edges, each once (unknown: {unknown[:_NAMED_COLUMNS] or 'none'}{more}, "
                          f"missing: {missing or 'none'})")
    sites, links = [], []
    try:
        for line, row in enumerate(rows, start=2):
            if not row:
                continue
            if len(sites) >= MAX_NODES:
                raise ConfigError(f"{where}: holds more than {MAX_NODES} nodes; split the city")
            if len(row) != len(header):
                raise ConfigError(f"{where}: line {line} has {len(row)} values, the header {len(header)}; "
                                  "give one value per column")
            cells = dict(zip(header, (c.strip() for c in row)))
            label = f"line {line}"
            numbers = [_csv_number(cells[axis], where, label, axis) for axis in ("x", "y", "z")]
            site = _site(where, label, cells["id"], *numbers, _csv_whole(cells["pads"], where, label))
            sites.append(site)
            for other in _neighbour_ids(cells.get("edges", ""), where, f"node {site.id}"):
                links.append((site.id, other, f"the edge {site.id}-{other} on {label}"))
    except csv.Error as exc:
        raise ConfigError(f"{where}: not readable CSV ({exc}); fix the file") from None
    return sites, links


def _csv_number(text: str, where: str, label: str, axis: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ConfigError(f"{where}: {label} {axis} {text!r} is not a number; give metres") from None


def _csv_whole(text: str, where: str, label: str) -> int | str:
    try:
        return int(text)
    except ValueError:
        return text


def _parse_geojson(text: str, where: str) -> tuple[list[Site], list[tuple[str, str, str]]]:
    data = parse_json(text, where)
    if not isinstance(data, dict) or data.get("type") != "FeatureCollection" \
            or not isinstance(data.get("features"), list):
        raise ConfigError(f"{where}: must hold a GeoJSON FeatureCollection: "
                          '{"type": "FeatureCollection", "features": [...]}')
    points, lines = [], []
    for position, feature in enumerate(data["features"]):
        label = f"feature {position}"
        if not isinstance(feature, dict) or feature.get("type") != "Feature" \
                or not isinstance(feature.get("geometry"), dict):
            raise ConfigError(f"{where}: {label} must be a Feature with a geometry")
        kind = feature["geometry"].get("type")
        properties = feature.get("properties") or {}
        if not isinstance(properties, dict):
            raise ConfigError(f"{where}: {label} properties must be an object")
        allowed = {"Point": _POINT_PROPERTIES, "LineString": _LINE_PROPERTIES}.get(kind)
        if allowed is None:
            raise ConfigError(f"{where}: {label} is a {kind!r}; a node is a Point and a segment a LineString")
        unknown = sorted(set(properties) - set(allowed))
        if unknown:
            raise ConfigError(f"{where}: {label} ({kind}) has unknown properties {unknown}; "
                              f"allowed: {', '.join(allowed)}")
        (points if kind == "Point" else lines).append((label, feature["geometry"].get("coordinates"), properties))
    if len(points) > MAX_NODES:
        raise ConfigError(f"{where}: holds {len(points)} nodes, more than {MAX_NODES}; split the city")
    sites, links = [], []
    for label, coordinates, properties in points:
        site = _point_site(where, label, coordinates, properties)
        sites.append(site)
        for other in _neighbour_ids(properties.get("edges", []), where, f"node {site.id}"):
            links.append((site.id, other, f"the edge {site.id}-{other} of {label}"))
    links += _line_links(where, lines, {s.id: s for s in sites})
    return sites, links


def _point_site(where: str, label: str, coordinates, properties: dict) -> Site:
    if not isinstance(coordinates, list) or len(coordinates) not in (2, 3):
        raise ConfigError(f"{where}: {label} Point coordinates must be [x, y, z] or [x, y], got {coordinates!r}")
    heights = [properties[k] for k in ("z", "height") if k in properties] + coordinates[2:]
    if len(heights) != 1:
        raise ConfigError(f"{where}: {label} must give its roof height once: as the third coordinate, or as "
                          "a z or height property")
    if "id" not in properties or "pads" not in properties:
        raise ConfigError(f"{where}: {label} Point needs the properties id and pads")
    return _site(where, label, properties["id"], coordinates[0], coordinates[1], heights[0], properties["pads"])


def _line_links(where: str, lines: list, sites: dict[str, Site]) -> list[tuple[str, str, str]]:
    links, seen = [], set()
    for label, coordinates, properties in lines:
        ends = properties.get("from"), properties.get("to")
        if not all(isinstance(e, str) for e in ends):
            raise ConfigError(f"{where}: {label} LineString needs the node ids from and to")
        name = f"segment {ends[0]}-{ends[1]} ({label})"
        key = frozenset(ends)
        if key in seen:
            raise ConfigError(f"{where}: {name} is given twice; give each segment once")
        seen.add(key)
        if not isinstance(coordinates, list) or len(coordinates) != 2:
            raise ConfigError(f"{where}: {name} must be straight: two positions, [[x, y], [x, y]]")
        for end, point in zip(ends, coordinates):
            site = sites.get(end)
            if site is None:
                continue
            ok = isinstance(point, list) and len(point) in (2, 3) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in point)
            if not ok or math.hypot(point[0] - site.position[0], point[1] - site.position[1]) \
                    > _ENDPOINT_TOLERANCE_M:
                raise ConfigError(f"{where}: {name} ends at {point!r}, not at node {end} "
                                  f"{list(site.position[:2])}; make the LineString join its nodes' x, y")
        links.append((ends[0], ends[1], name))
    return links


# -- writing ----------------------------------------------------------------------------------

def write_skyway(path: str | Path, sites: Sequence[Site], corridors: Sequence[Corridor]) -> Path:
    """Write a skyway file (GeoJSON or CSV by its suffix), atomically; it reads back the same."""
    path = check_writable(path, SKYWAY_FILE_SUFFIXES, "skyway file")
    text = _csv_text(sites, corridors) if path.suffix.lower() == ".csv" else _geojson_text(sites, corridors)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


def _geojson_text(sites: Sequence[Site], corridors: Sequence[Corridor]) -> str:
    at = {s.id: s.position for s in sites}
    features = [{"type": "Feature", "geometry": {"type": "Point", "coordinates": list(s.position)},
                 "properties": {"id": s.id, "pads": s.pad_count}} for s in sites]
    features += [{"type": "Feature",
                  "geometry": {"type": "LineString", "coordinates": [list(at[c.a][:2]), list(at[c.b][:2])]},
                  "properties": {"from": c.a, "to": c.b}} for c in corridors]
    lines = ",\n".join(json.dumps(f, allow_nan=False) for f in features)
    return '{"type": "FeatureCollection", "features": [\n' + lines + "\n]}\n"


def _csv_text(sites: Sequence[Site], corridors: Sequence[Corridor]) -> str:
    joined: dict[str, list[str]] = {s.id: [] for s in sites}
    for c in corridors:
        joined[c.a].append(c.b)
    out = io.StringIO(newline="")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for s in sites:
        writer.writerow([s.id, *(repr(v) for v in s.position), s.pad_count, " ".join(joined[s.id])])
    return out.getvalue()


__all__ = [
    "CSV_COLUMNS",
    "CitySettings",
    "city_geometry",
    "load_city_settings",
    "read_skyway",
    "skyway_geometry",
    "write_skyway",
]

"""Skyway files: a network's nodes and segments read from GeoJSON or CSV, validated on load,
and written so that they read back as the same network.

A skyway file holds the network's metres (the model's: x East, y North, z the roof height, as
in ``assets/cities/cbd7.toml``; not longitude and latitude, and not the real city's metres):

- GeoJSON (``.geojson``, ``.json``): a FeatureCollection. A node is a Point feature with
  coordinates ``[x, y, z]`` (or ``[x, y]`` and a ``z`` or ``height`` property) and properties
  ``id`` and ``pads``, and optionally ``edges``, the ids of the nodes it is joined to. A segment
  is a LineString feature from one node's ``[x, y]`` to the other's, properties ``from``, ``to``.
- CSV (``.csv``): one row per node, header ``id,x,y,z,pads,edges``; ``edges`` (optional column)
  holds the ids of the nodes it is joined to, separated by spaces.

A pair may be listed from either end or both. Every segment cruises at its taller end roof
plus the clearance (:func:`epds.network.sites.level_corridor`), and a file's skyway passes the
checks a generated city's does (:func:`epds.network.cities.checked_corridors`).
:func:`write_skyway` writes a file that reads back as the same network.
"""

from __future__ import annotations

import csv
import io
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path

from epds.core.atomic import atomic_path, check_writable
from epds.core.config import parse_json, read_text_file
from epds.core.errors import ConfigError
from epds.core.limits import MAX_NODES, MAX_PADS, MAX_SKYWAY_EXTENT_M, MAX_SKYWAY_FILE_BYTES
from epds.network.cities import CitySettings, checked_corridors
from epds.network.names import SKYWAY_FILE_SUFFIXES
from epds.network.settings import NetworkSettings
from epds.network.sites import Corridor, Site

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
    return sites, checked_corridors(sites, links, where, city, settings)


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

"""Generated cities (``city:N[:SEED]``), and the checks every city-sized skyway passes.

*Real scale* is a city's size: hundreds of rooftop nodes at a dense CBD's spacing, described in
the real city's metres (``assets/cities/city.toml``) and built as a model of it at the scale
of the testbed the dataset was flown on (1:100), so that every segment lies within the lengths
the measured segments cover. A city's segments take their times and energies from
:func:`epds.network.segments.assemble`, the rule every network follows.

The generator puts one node per block of a square grid, each moved off its block's centre by
a seeded jitter, with roof heights and pad counts drawn from the file's ranges, and joins
Gabriel neighbours no farther apart than the segment limit. Every grid neighbour lies within
the limit (checked on load), so the city is connected; the same seed gives the same city.
A skyway read from a file (:mod:`epds.network.skyway_files`) passes the same checks
(:func:`checked_corridors`).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from epds.core.config import check_section, check_sections, read_toml, setting, spec_of
from epds.core.errors import ConfigError
from epds.core.limits import MAX_EDGES, MAX_NODES, MAX_PADS, MAX_SEED
from epds.network.settings import NetworkSettings
from epds.network.sites import Corridor, Site, gabriel_pairs, level_corridor


@dataclass(frozen=True)
class CitySettings:
    """The generator's parameters, lengths already in the model's metres (``model_scale`` applied;
    the file gives them, and its checks read them, in the real city's metres)."""

    source: str
    model_scale: float = setting(float, minimum=0.0, exclusive_minimum=True, maximum=1.0)
    block_m: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="m")
    jitter: float = setting(float, minimum=0.0, maximum=0.25, exclusive_maximum=True)
    max_segment_m: float = setting(float, minimum=0.0, exclusive_minimum=True, unit="m")
    roof_min_m: float = setting(float, minimum=0.0, unit="m")
    roof_max_m: float = setting(float, minimum=0.0, unit="m")
    pad_counts: tuple[int, ...] = setting(list)
    pad_shares: tuple[float, ...] = setting(list)
    seed: int = setting(int, minimum=0, maximum=MAX_SEED)

    def real_m(self, model_m: float) -> float:
        """A model length in the real city's metres, for messages."""
        return model_m / self.model_scale


def load_city_settings(path: str | Path) -> CitySettings:
    """Read and validate a city file (``assets/cities/city.toml``)."""
    path = Path(path)
    where = str(path)
    raw = read_toml(path)
    check_sections(raw, ("city",), where)
    spec = spec_of(CitySettings)
    values = check_section(raw["city"], spec, f"{where} [city]")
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
    lengths = {name: values[name] * scale for name, check in spec.items() if check.unit == "m"}
    return CitySettings(where, **{**values, **lengths, "pad_counts": tuple(counts),
                                  "pad_shares": tuple(float(s) / total for s in shares)})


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
    return sites, checked_corridors(sites, pairs, f"city:{count}:{seed} ({city.source})", city, settings)


def checked_corridors(sites: Sequence[Site], links: Sequence[tuple[str, str, str]], where: str,
                      city: CitySettings, settings: NetworkSettings) -> list[Corridor]:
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
        raise ConfigError(f"{where}: holds no segment; join the nodes with edges "
                          "(see epds.network.skyway_files for the formats)")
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

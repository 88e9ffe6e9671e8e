"""What a skyway is built from: rooftop sites and the corridors joining them, and the two
rules generated skyways share (a corridor cruises above its taller roof; Gabriel neighbours)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from epds.network.settings import NetworkSettings

XYZ = tuple[float, float, float]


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

"""A wind field that meets the city: the mean flow a wind makes round box buildings.

:class:`CityFlow` wraps any base field (a fan's jet, a uniform wind) and changes it only near
buildings, from the base's own local velocity, so the base's gusts and its jet profile stay as
they are and still air stays still. Two effects, both from the wind-tunnel picture of flow
round a surface-mounted block (Hosker 1984; Castro & Robins 1977):

- upwash: in front of the windward face the flow is deflected up above the stagnation height
  and over the windward roof edge (and down below the stagnation height);
- shelter: in the wake behind the lee face, below about roof height, the horizontal speed is
  reduced (strongly in the recirculation cavity, then recovering downstream), and the flow
  descends into the cavity. The wake's top and sides are shear layers that leave the windward
  roof and side edges and thicken downstream (Wilson 1979), so a thin sheltered layer also
  lies on the roof and along the side faces, and the field has no step at any face's plane.

A footprint meets an oblique wind as the box it spans in the wind's frame (its extent along
and across the wind).

Each building's zones follow the wind: the local horizontal velocity of the base field sets
which face is windward, and its speed (after the shelter of the other buildings upstream)
sets the size of the vertical flow. All zones have compact support, so far from buildings the
field equals the base exactly. Coefficients come from ``assets/wind/city_flow.toml``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable

import numpy as np

from epds.core.config import check_sections, read_section, read_toml, setting
from epds.core.errors import ConfigError
from epds.core.layout import Building
from epds.core.paths import shipped
from skysim.world.wind import CALM_MS, Summable, WindField, as_points


def _positive():
    """A length or exponent above zero (a fresh dataclass field for each use)."""
    return setting(float, minimum=0.0, exclusive_minimum=True)


def _share():
    """A share of the approach speed, 0 to 1 (a fresh dataclass field for each use)."""
    return setting(float, minimum=0.0, maximum=1.0)


@dataclass(frozen=True)
class UpwashSettings:
    """The vertical flow a windward face makes; lengths in scaling lengths R."""

    stagnation_height_fraction: float = setting(float, minimum=0.0, maximum=1.0, exclusive_minimum=True,
                                                exclusive_maximum=True)
    share: float = _share()
    below_stagnation_share: float = _share()
    upstream_reach_in_R: float = _positive()
    over_roof_reach_in_R: float = _positive()
    depth_above_roof_in_R: float = _positive()
    edge_fade_in_R: float = _positive()


@dataclass(frozen=True)
class WakeSettings:
    """The shelter and downwash behind a lee face; lengths in scaling lengths R."""

    cavity_length_in_R: float = _positive()
    shelter_depth: float = setting(float, minimum=0.0, maximum=1.0, exclusive_maximum=True)
    decay_exponent: float = _positive()
    length_in_cavities: float = setting(float, minimum=1.0, exclusive_minimum=True)
    shear_layer_growth_in_R: float = _positive()
    lee_downwash_share: float = _share()


@dataclass(frozen=True)
class CityFlowSettings:
    upwash: UpwashSettings
    wake: WakeSettings


def load_city_flow_settings(path: Path | str | None = None) -> CityFlowSettings:
    """Read and validate the city-flow file (default ``assets/wind/city_flow.toml``)."""
    path = Path(path) if path is not None else shipped("assets", "wind", "city_flow.toml")
    doc = read_toml(path)
    check_sections(doc, ("upwash", "wake"), str(path))
    return CityFlowSettings(read_section(UpwashSettings, doc["upwash"], f"{path} [upwash]"),
                            read_section(WakeSettings, doc["wake"], f"{path} [wake]"))


_TINY = np.finfo(float).tiny


def _unit(u: np.ndarray) -> np.ndarray:
    """``u`` held within 0-1 (the numbers of ``clip``, faster on a fleet's small arrays)."""
    return np.minimum(np.maximum(u, 0.0), 1.0)


def _fade(u: np.ndarray) -> np.ndarray:
    """Exactly 1 for u <= 0 and exactly 0 for u >= 1, a smooth cosine step between: the edge
    of every zone, so outside it the base field is left bit for bit."""
    return 0.5 + 0.5 * np.cos(math.pi * _unit(u))


def scaling_length(height: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Wilson's building scaling length R = Bs^(2/3) Bl^(1/3) (H for a cube)."""
    small, large = np.minimum(height, width), np.maximum(height, width)
    return np.cbrt(small * small * large)


class CityFlow(Summable):
    """``base`` as it blows through ``buildings``: upwash at windward faces, shelter in wakes."""

    def __init__(self, base: WindField, buildings: Iterable[Building],
                 settings: CityFlowSettings | None = None):
        towers = list(buildings)
        centre = np.array([b.center for b in towers], dtype=float).reshape(-1, 2)
        size = np.array([b.size for b in towers], dtype=float).reshape(-1, 2)
        height = np.array([b.height for b in towers], dtype=float)
        finite = np.all(np.isfinite(centre)) and np.all(np.isfinite(size)) and np.all(np.isfinite(height))
        if not finite or np.any(size <= 0) or np.any(height <= 0):
            raise ConfigError("city flow needs buildings with finite centres and positive sizes "
                              "and heights; check the city layout")
        self.base = base
        self.settings = settings or load_city_flow_settings()
        self._x, self._y = centre[:, 0], centre[:, 1]
        self._half_x, self._half_y = size[:, 0] / 2, size[:, 1] / 2
        self._height = height
        up, wake = self.settings.upwash, self.settings.wake
        self._cavity = wake.cavity_length_in_R
        self._wake_end = wake.length_in_cavities * wake.cavity_length_in_R
        self._recovered = (1.0 / wake.length_in_cavities) ** wake.decay_exponent
        half_diagonal = np.hypot(self._half_x, self._half_y)
        widest = scaling_length(height, 2 * half_diagonal)
        widest_edge = wake.shear_layer_growth_in_R * np.cbrt(
            widest * widest * (2 * half_diagonal + self._wake_end * widest))
        self._upstream_bound = half_diagonal + up.upstream_reach_in_R * widest
        self._upstream_limit = -self._upstream_bound
        self._downstream_bound = half_diagonal + self._wake_end * widest
        self._side_bound = half_diagonal + np.maximum(up.edge_fade_in_R * widest, widest_edge)
        self._top_bound = height + np.maximum(up.depth_above_roof_in_R * widest, widest_edge)

    def velocity(self, t: float, positions: np.ndarray) -> np.ndarray:
        pts = as_points(positions)
        return self.meet(self.base.velocity(t, pts), pts)

    def mean_velocity(self, positions: np.ndarray) -> np.ndarray:
        """The city flow of the base's gust-free field (the base must have ``mean_velocity``)."""
        pts = as_points(positions)
        return self.meet(self.base.mean_velocity(pts), pts)

    def meet(self, base_velocity: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """The air velocity (N, 3) once ``base_velocity`` at ``positions`` meets the buildings.

        Every (point, building) pair is placed in the building's wind-aligned frame; only pairs
        within a bound of the building's zones (for any wind direction) are worked out further,
        then each point's shelter factors multiply and its vertical flows add. (Where the wind
        moves at every point, as it nearly always does, the points are taken by slices, not by
        an index: a fleet asks at every controller update.)
        """
        pts = as_points(positions)
        vel = np.array(base_velocity, dtype=float, copy=True)
        if self._height.size == 0:
            return vel
        speed = np.hypot(vel[:, 0], vel[:, 1])
        moving = speed > CALM_MS
        count = np.count_nonzero(moving)
        if count == 0:
            return vel
        if count == len(pts):
            heading = vel[:, :2] / speed[:, None]
            at = pts
        else:
            moving = np.flatnonzero(moving)
            heading = vel[moving, :2] / speed[moving, None]
            at = pts[moving]
        east, north = heading[:, 0:1], heading[:, 1:2]
        dx, dy, z = at[:, 0:1] - self._x, at[:, 1:2] - self._y, at[:, 2:3]
        along = dx * east + dy * north
        across = np.abs(dy * east - dx * north)
        near = ((along > self._upstream_limit) & (along < self._downstream_bound)
                & (across < self._side_bound) & (z < self._top_bound))
        row, tower = np.nonzero(near)
        if row.size == 0:
            return vel
        point = row if count == len(pts) else moving[row]
        shelter, vertical = self._zones(along[row, tower], across[row, tower], east[row, 0],
                                        north[row, 0], pts[point, 2], tower)
        kept = np.exp(np.bincount(point, weights=np.log1p(-shelter), minlength=len(pts)))
        approach = speed[point] * kept[point] / (1.0 - shelter)
        vel[:, :2] *= kept[:, None]
        vel[:, 2] += np.bincount(point, weights=approach * vertical, minlength=len(pts))
        return vel

    def _zones(self, along, across, east, north, z, tower):
        """For (point, building) pairs in the building's wind frame: the share of horizontal
        speed its wake takes, and its vertical flow per unit approach speed."""
        up, wake = self.settings.upwash, self.settings.wake
        half_x, half_y, height = self._half_x[tower], self._half_y[tower], self._height[tower]
        east, north = np.abs(east), np.abs(north)
        half_depth = east * half_x + north * half_y
        half_width = north * half_x + east * half_y
        scale = scaling_length(height, 2 * half_width)
        past_windward = along + half_depth
        behind = along - half_depth

        cavity = self._cavity * scale
        # The wake's shear layers leave the windward edges, so the wake starts at the windward
        # face: above the roof and beside the side faces it is the roof and side recirculation
        # within the growing layer, behind the lee face the cavity and the far wake.
        in_wake = (past_windward >= 0.0) & (behind < self._wake_end * scale)
        deficit = (cavity / np.maximum(behind, cavity)) ** wake.decay_exponent
        recovery = in_wake * (deficit - self._recovered) / (1.0 - self._recovered)
        growth = wake.shear_layer_growth_in_R * scale * np.cbrt(np.maximum(past_windward, 0.0) / scale)
        edge = np.maximum(growth, _TINY)
        over_roof = z - height
        beside = across - half_width
        wake_top = _fade(over_roof / edge)
        wake_side = _fade(beside / edge)
        shelter = wake.shelter_depth * recovery * wake_top * wake_side

        into_cavity = np.sin(math.pi * _unit(behind / cavity)) * ((behind >= 0.0) & (behind < cavity))
        lee_profile = np.where(z <= height, _unit(z / height), wake_top)
        downwash = -wake.lee_downwash_share * into_cavity * lee_profile * wake_side

        stagnation = up.stagnation_height_fraction * height
        face = np.where(
            z < stagnation,
            -up.below_stagnation_share * np.sin(math.pi * _unit(z / stagnation)),
            up.share * np.sin(0.5 * math.pi * _unit((z - stagnation) / (height - stagnation))))
        above_roof = up.share * _fade(over_roof / (up.depth_above_roof_in_R * scale))
        ahead = -past_windward
        reach = np.where(ahead >= 0.0, _fade(ahead / (up.upstream_reach_in_R * scale)),
                         _fade(past_windward / (up.over_roof_reach_in_R * scale)))
        side = _fade(beside / (up.edge_fade_in_R * scale))
        upwash = np.where(z > height, above_roof, face) * reach * side
        return shelter, upwash + downwash

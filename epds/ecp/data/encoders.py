"""The encoded features: each one a function of a cleaned Segment's raw columns.

The paper's feature set takes the columns as they are, angles as their sine and cosine (so
that 359 degrees lies beside 1 degree) and the location role one-hot. The configuration
(:mod:`~epds.ecp.data.config`) names features from here, and the pipeline
(:mod:`~epds.ecp.data.features`) encodes them.
"""

from __future__ import annotations

import math

import numpy as np


def _identity(name):
    return ((name,), lambda s: s.column(name))


def _sin(name, scale):
    return ((name,), lambda s: np.sin(s.column(name) * scale))


def _cos(name, scale):
    return ((name,), lambda s: np.cos(s.column(name) * scale))


def _role(role):
    return (("loc_role",), lambda s: (s.column("loc_role") == role).astype(float))


_DEG = math.pi / 180.0
ENCODERS = {
    **{n: _identity(n) for n in ("x", "y", "z", "roll", "pitch", "vbat", "wind_speed_kmh",
                                 "distance_m", "payload_g")},
    "yaw_sin": _sin("yaw", 1.0), "yaw_cos": _cos("yaw", 1.0),
    "wind_dir_sin": _sin("wind_dir_deg", _DEG), "wind_dir_cos": _cos("wind_dir_deg", _DEG),
    "wind_rel_sin": _sin("wind_rel_deg", _DEG), "wind_rel_cos": _cos("wind_rel_deg", _DEG),
    "loc_start": _role("start"), "loc_fly": _role("fly"), "loc_destination": _role("destination"),
}
"""Encoded feature -> (raw columns it needs, function of a Segment)."""

"""Network names as the command line gives them: ``cbd7``, ``cbd36``, ``full:N``,
``random:N[:SEED]``, ``city:N[:SEED]`` and ``file:PATH`` (a skyway file, also named by a path
ending in .geojson, .json or .csv), parsed without building anything."""

from __future__ import annotations

from pathlib import Path

from epds.core.errors import ConfigError
from epds.core.limits import MAX_NODES, MAX_SEED

SKYWAY_FILE_SUFFIXES = (".geojson", ".json", ".csv")
"""A network name ending in one of these is a skyway file (:mod:`epds.network.skyway_files`)."""
NETWORK_KINDS = "cbd7, cbd36, full:N (7-36), random:N[:SEED], city:N[:SEED] or file:PATH (.geojson, .json or .csv)"


def network_file(spec: str) -> Path | None:
    """The skyway file a network name stands for (``file:PATH`` or a path with a file suffix)."""
    text = spec.strip()
    path = text[len("file:"):] if text.startswith("file:") else text
    if not text.startswith("file:") and not path.lower().endswith(SKYWAY_FILE_SUFFIXES):
        return None
    if not path.lower().endswith(SKYWAY_FILE_SUFFIXES):
        raise ConfigError(f"network '{spec}': a skyway file must end in {', '.join(SKYWAY_FILE_SUFFIXES)} "
                          "(GeoJSON or CSV; see epds.network.skyway_files)")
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

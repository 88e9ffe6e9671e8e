"""Where the project's shipped assets, configurations and data live.

The project is installed in editable mode, so the shipped ``assets/``, ``configs/`` and
``data/`` folders sit next to the packages. ``SKYWAY_ROOT`` overrides the location for
relocated installs. Every default file is found through :func:`shipped`, and every path a
configuration file names through :func:`resolve`.
"""

from __future__ import annotations

import os
import re
from pathlib import Path


def project_root() -> Path:
    """Folder holding ``assets/``, ``configs/`` and ``data/``."""
    override = os.environ.get("SKYWAY_ROOT")
    if override:
        return Path(override)
    return Path(__file__).resolve().parents[2]


def shipped(*parts: str) -> Path:
    """A file or folder the project ships, e.g. ``shipped("assets", "sim.toml")``."""
    return project_root().joinpath(*parts)


def resolve(path: str | Path) -> Path:
    """A path from a configuration file, made absolute: relative paths are relative to the
    project root, so a configuration means the same from any working directory."""
    path = Path(path)
    return path if path.is_absolute() else project_root() / path


def file_safe(name: str) -> str:
    """``name`` as a piece of a file name: runs of anything but letters, digits, ``_``, ``.``
    and ``-`` become ``_`` (an approach ``astar/pad-free`` gives ``astar_pad-free``).

    >>> file_safe("astar/pad-free")
    'astar_pad-free'
    """
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("._") or "unnamed"

"""Where the project's shipped assets, configurations and data live.

In a checkout (and an editable install) the ``assets/``, ``configs/`` and ``data/`` folders
sit next to the packages. An installed wheel carries them as package data under
``epds/_shipped``, found with :mod:`importlib.resources`. ``SKYWAY_ROOT`` overrides both.
Every default file is found through :func:`shipped`, and every path a configuration file
names through :func:`resolve`.
"""

from __future__ import annotations

import os
import re
import stat
from functools import cache
from importlib import resources
from pathlib import Path

SHIPPED_FOLDERS = ("assets", "configs", "data")
"""The folders the project ships; a root must hold all of them."""

PACKAGED_ROOT = "_shipped"
"""Where a wheel puts those folders inside the ``epds`` package (see pyproject.toml)."""


def project_root() -> Path:
    """Folder holding ``assets/``, ``configs/`` and ``data/``."""
    override = os.environ.get("SKYWAY_ROOT")
    if override:
        return Path(override)
    return _installed_root()


@cache
def _installed_root() -> Path:
    """The wheel's packaged copy when there is one, else the checkout beside the packages."""
    packaged = Path(str(resources.files("epds").joinpath(PACKAGED_ROOT)))
    if _holds_shipped_folders(packaged):
        return packaged
    return Path(__file__).resolve().parents[2]


def _holds_shipped_folders(folder: Path) -> bool:
    return all((folder / name).is_dir() for name in SHIPPED_FOLDERS)


DEFAULT_MODEL = "data/models/default"
"""The shipped energy model a predicting approach uses unless told otherwise (data/models/README.md)."""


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


_KINDS = {stat.S_IFDIR: "a folder", stat.S_IFCHR: "a device", stat.S_IFBLK: "a device",
          stat.S_IFIFO: "a named pipe (FIFO)", stat.S_IFSOCK: "a socket", stat.S_IFLNK: "a symbolic link"}


def path_kind(mode: int) -> str | None:
    """What a path of ``mode`` (``os.stat``'s ``st_mode``) is when it is no regular file, for a
    message that names it ("a named pipe (FIFO)"); None for a regular file."""
    return None if stat.S_ISREG(mode) else _KINDS.get(stat.S_IFMT(mode), "not a regular file")

"""The one rule for single-file outputs, beside the folder rule (:mod:`epds.core.outputs`).

A command writes a file only where nothing of the user's is lost:

- never over one of the command's own inputs (named to :func:`epds.core.atomic.check_writable`);
- never over a device, a named pipe, a socket or a folder, and never through a symbolic link,
  which would be replaced, not written through: the link is refused with where it points;
- over an existing file only when it is the same command's earlier output, unedited, or when
  the user gave ``--force``. Each write outside the command's own output folder leaves a line
  in the hidden ledger ``.skyway-files.json`` of the file's folder (file name -> the command
  and the SHA-256 of what it wrote), so a rerun recognises its own file and a file changed
  since, or never written here, is the user's. Inside an output folder the command owns the
  folder rule already protects every file, and no ledger is kept.

The command line says who writes and whether ``--force`` was given (:func:`writing_as`, from
:func:`epds.core.commands.run_guarded`), so every command gets the whole rule. A library caller
outside a command (a test, a notebook, a worker process) chooses its own paths: it gets the
refusals of inputs, devices, pipes, folders and links, but keeps and consults no ledger.
A damaged or oversized ledger is read as empty: its files then count as the user's, the safe
direction.

The rule is checked and recorded by the writes of :mod:`epds.core.atomic`. The output folder's
marker (which command owns a folder) and the dead-link check are kept here, since this rule
consults them and the folder rule sits above it.
"""

from __future__ import annotations

import errno
import fcntl
import os
import stat
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from epds.core.config import read_json_object
from epds.core.errors import ConfigError
from epds.core.file_io import json_text, replace_atomically, sha256_file
from epds.core.paths import path_kind

MARKER = ".skyway-output.json"
"""The file that makes a folder an output folder of the command it names (:mod:`epds.core.outputs`)."""
LEDGER = ".skyway-files.json"
"""The ledger of single-file outputs written in a folder."""


@dataclass(frozen=True)
class Writer:
    """Who writes now: the command's name (``skysim replay-log``; None for a library caller) and
    whether ``--force`` was given."""

    command: str | None = None
    force: bool = False


_writer = Writer()


@contextmanager
def writing_as(command: str, force: bool = False) -> Iterator[Writer]:
    """Write as ``command`` (with ``--force`` or not) for the lifetime of the block."""
    global _writer
    before, _writer = _writer, Writer(command, force)
    try:
        yield _writer
    finally:
        _writer = before


def check_target(path: str | Path, inputs: Iterable[str | Path] = ()) -> Path:
    """``path`` if this command may write it now, else ConfigError naming it and what to do."""
    path = Path(path)
    _check_kind(path)
    _check_not_input(path, inputs)
    if _writer.command is not None and path.exists() and not _in_own_folder(path) and not _writer.force:
        _check_ours(path)
    return path


def record(path: str | Path) -> None:
    """Note ``path`` (just written) in its folder's ledger, unless its folder's rule covers it."""
    path = Path(path)
    if _writer.command is None or _in_own_folder(path):
        return
    folder = path.parent
    with _locked(folder):
        ledger = _read_ledger(folder)
        files = {name: entry for name, entry in ledger.items() if (folder / name).is_file()}
        files[path.name] = {"command": _writer.command, "sha256": sha256_file(path)}
        with replace_atomically(folder / LEDGER) as tmp:
            tmp.write_text(json_text({"files": files}, indent=1) + "\n", encoding="utf-8")


def _check_kind(path: Path) -> None:
    """Refuse what is not a plain file, or a place below a link that leads nowhere."""
    try:
        info = path.lstat()
    except (FileNotFoundError, NotADirectoryError):
        info = None
    except OSError as exc:
        if exc.errno != errno.ELOOP:
            raise
        info = None
    if info is not None:
        mode = info.st_mode
        if stat.S_ISLNK(mode):
            pointed = os.readlink(path)
            leads = dead_link(path)
            if leads is not None:
                raise ConfigError(f"{path} is a symbolic link {leads}; remove the link or name another file to write")
            raise ConfigError(f"{path} is a symbolic link to {pointed}; a link is never replaced or written "
                              f"through: name the file itself ({path.resolve()}) or another path")
        if stat.S_ISDIR(mode):
            raise ConfigError(f"{path} is a folder; name a file to write")
        kind = path_kind(mode)
        if kind is not None:
            raise ConfigError(f"{path} is {kind}, not a file; name a regular file to write")
        return
    for folder in path.absolute().parents:
        leads = dead_link(folder)
        if leads is not None:
            raise ConfigError(f"cannot write {path}: {folder} is a symbolic link {leads}; remove the link or choose "
                              "another place")
        if folder.exists():
            return


def _check_not_input(path: Path, inputs: Iterable[str | Path]) -> None:
    """Refuse one of the command's inputs, or an existing file inside an input folder."""
    here = Path(os.path.realpath(path))
    for given in inputs:
        source = Path(os.path.realpath(given))
        same = here == source or (path.exists() and source.exists() and os.path.samefile(path, source))
        inside = path.exists() and source.is_dir() and source in here.parents
        if same or inside:
            what = "is" if same else f"is inside {given}, which is"
            raise ConfigError(f"{path} {what} an input of this command; write the output to another path")


def _in_own_folder(path: Path) -> bool:
    """Whether ``path`` lies in an output folder of the command writing now."""
    return folder_owner(path) == _writer.command


def _check_ours(path: Path) -> None:
    """Refuse an existing file unless the ledger says the writing command wrote it, as it is now."""
    entry = _read_ledger(path.parent).get(path.name)
    if not isinstance(entry, dict) or not path.is_file():
        raise ConfigError(f"{path} exists and this project did not write it; give --force to replace it, or "
                          "choose another path")
    written_by = entry.get("command")
    if entry.get("sha256") != sha256_file(path):
        raise ConfigError(f"{path} was written by {written_by} but has changed since; give --force to replace "
                          "it, or choose another path")
    if written_by != _writer.command:
        raise ConfigError(f"{path} was written by {written_by}, not {_writer.command}; give --force to replace "
                          "it, or choose another path")


def _read_ledger(folder: Path) -> dict:
    """The ledger's entries; empty when there is none, or it is damaged or too big
    (:func:`epds.core.config.read_json_object` bounds its size and nesting)."""
    path = folder / LEDGER
    if not path.is_file():
        return {}
    try:
        files = read_json_object(path, "the ledger of single-file outputs").get("files")
    except ConfigError:
        return {}
    return files if isinstance(files, dict) else {}


@contextmanager
def _locked(folder: Path) -> Iterator[None]:
    """An operating-system lock on ``folder`` while its ledger is read and rewritten, so that two
    commands writing files side by side keep both entries."""
    handle = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX)
        yield
    finally:
        os.close(handle)


def dead_link(path: Path) -> str | None:
    """Where the symbolic link ``path`` leads when it leads to nothing (``"to T, which does not
    exist"``, or round a loop of links); None for a path that is no link, or a link to something."""
    if not path.is_symlink():
        return None
    try:
        os.stat(path)
    except FileNotFoundError:
        return f"to {os.readlink(path)}, which does not exist"
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            return f"to {os.readlink(path)}, which leads back round a loop of links"
        raise
    return None


def folder_owner(path: str | Path) -> str | None:
    """The command of the nearest output folder above ``path`` (its marker's), or None when no
    output folder holds it; an unreadable marker's owner is the empty name."""
    for folder in Path(path).absolute().parents:
        marker = folder / MARKER
        if marker.is_file():
            return (read_marker(marker) or {}).get("command") or ""
    return None


def read_marker(path: Path) -> dict | None:
    """An output folder's marker, or None when it cannot be read (its owner then unknown)."""
    try:
        return read_json_object(path, "an output folder's marker")
    except ConfigError:
        return None

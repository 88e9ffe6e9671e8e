"""The writes every output file goes through, so that a failed or interrupted write never
damages what was there and nothing of the user's is overwritten.

Each write first passes the rule for single-file outputs (:mod:`epds.core.single_file`), then
replaces its target atomically (:func:`epds.core.file_io.replace_atomically`: temporary file,
fsync, rename), then is noted in its folder's ledger.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from epds.core import single_file
from epds.core.errors import ConfigError
from epds.core.file_io import json_text, replace_atomically


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it becomes ``path``, else it is removed.

    The target must pass the rule for single-file outputs (:mod:`epds.core.single_file`: never
    a device, a link or a file of the user's), and the write is noted in its folder's ledger.
    """
    path = single_file.check_target(path)
    with replace_atomically(path) as tmp:
        yield tmp
    single_file.record(path)


def check_writable(path: str | Path, suffixes: tuple[str, ...] = (), what: str = "file",
                   inputs: Iterable[str | Path] = ()) -> Path:
    """``path`` if a file can be written there, with one of ``suffixes`` when they are given,
    and the rule for single-file outputs lets this command write it (none of ``inputs``, the
    files and folders the command reads): checked before the work that makes the file."""
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise ConfigError(f"{what} {path} must end in {' or '.join(suffixes)}")
    single_file.check_target(path, inputs)
    folder = next((p for p in path.absolute().parents if p.exists()), None)
    if folder is None or not folder.is_dir() or not _can_create_in(folder):
        raise ConfigError(f"cannot write {path}: {folder} is not a folder this process may write; "
                          "choose another place")
    return path


def _can_create_in(folder: Path) -> bool:
    """Whether a file can be made in ``folder``: tried, since permissions alone do not tell
    (a read-only file system, /proc, a privileged user)."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def write_with(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Atomically write ``path`` with ``write(temporary_path)`` (torch.save, savefig, ...)."""
    with atomic_path(path) as tmp:
        write(tmp)
    return Path(path)


def write_json(path: str | Path, data, *, indent: int = 2, sort_keys: bool = True) -> Path:
    """Write ``data`` as indented JSON (key-sorted by default, so equal data gives equal
    bytes; see :func:`json_text`)."""
    text = json_text(data, indent=indent, sort_keys=sort_keys) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)

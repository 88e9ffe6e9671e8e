"""Writing files so that a failed or interrupted write never damages what was there.

Data goes to a temporary file in the target's folder, which replaces the target only once
it is complete (``os.replace`` is atomic on one file system).
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

from epds.core.errors import ConfigError

def _new_file_mode() -> int:
    """The mode a new file gets here: read-write for all, less the process's umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


@contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path to write; on success it becomes ``path``, else it is removed.

    The target must pass the rule for single-file outputs (:mod:`epds.core.single_file`: never
    a device, a link or a file of the user's), and the write is noted in its folder's ledger.
    """
    from epds.core import single_file  # the rule's ledger is written with replace_atomically below

    path = single_file.check_target(path)
    with replace_atomically(path) as tmp:
        yield tmp
    single_file.record(path)


@contextmanager
def replace_atomically(path: Path | str) -> Iterator[Path]:
    """The write itself: the block writes the yielded temporary file beside ``path``, which is
    flushed to disk and renamed over ``path``; it is removed on any failure.

    The result keeps the mode of the file it replaces (a new file gets the usual one under the
    umask). A refusal of the operating system midway (a full disk) is one line naming the file.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path} is a folder; name a file to write")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise ConfigError(f"cannot write {path} ({exc.strerror}); choose a place you may write to") from None
    os.close(fd)
    tmp = Path(tmp)
    try:
        yield tmp
        mode = path.stat().st_mode & 0o7777 if path.exists() else _new_file_mode()
        with open(tmp, "rb") as handle:
            os.fsync(handle.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if isinstance(exc, BrokenPipeError):
            raise
        raise _write_failure(path, exc) from None
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_failure(path: Path, exc: OSError) -> ConfigError:
    """The line for a write the operating system refused midway (a full disk, a lost mount)."""
    text = exc.strerror or str(exc)
    unchanged = "what was there is unchanged"
    if exc.errno == errno.ENOSPC or os.strerror(errno.ENOSPC) in text:
        return ConfigError(f"cannot write {path}: no space is left on its disk ({unchanged}); free some space "
                           "or choose another place")
    return ConfigError(f"cannot write {path}: {text} ({unchanged}); check that the place can be written, or "
                       "choose another")


def check_writable(path: str | Path, suffixes: tuple[str, ...] = (), what: str = "file",
                   inputs: Iterable[str | Path] = ()) -> Path:
    """``path`` if a file can be written there, with one of ``suffixes`` when they are given,
    and the rule for single-file outputs lets this command write it (none of ``inputs``, the
    files and folders the command reads): checked before the work that makes the file."""
    from epds.core.single_file import check_target

    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise ConfigError(f"{what} {path} must end in {' or '.join(suffixes)}")
    check_target(path, inputs)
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


def json_safe(value):
    """``value`` as plain JSON data: numpy values as numbers and lists, and a non-finite
    number (NaN, infinity) as null, which JSON can hold; so no output carries ``NaN``."""
    if isinstance(value, dict):
        return {key: json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(item) for item in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        return json_safe(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def json_text(data, *, indent: int | None = 2, sort_keys: bool = True) -> str:
    """``data`` as JSON text (:func:`json_safe` first), the way every output of the project is written."""
    return json.dumps(json_safe(data), indent=indent, sort_keys=sort_keys, allow_nan=False)


def digest_of(values) -> str:
    """SHA-256 of the canonical JSON of ``values``: the fingerprint of a configuration."""
    return hashlib.sha256(json.dumps(json_safe(values), sort_keys=True).encode()).hexdigest()


def sha256_file(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_json(path: str | Path, data, *, indent: int = 2, sort_keys: bool = True) -> Path:
    """Write ``data`` as indented JSON (key-sorted by default, so equal data gives equal
    bytes; see :func:`json_text`)."""
    text = json_text(data, indent=indent, sort_keys=sort_keys) + "\n"
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)

"""The file operations below every rule: the atomic replace, JSON as the project writes it,
checksums.

Data goes to a temporary file in the target's folder, which replaces the target only once
it is complete (``os.replace`` is atomic on one file system). Which files a command may write
is the rule of :mod:`epds.core.single_file`, applied by :mod:`epds.core.atomic`, whose writes
every output goes through; the rule keeps its ledger with :func:`replace_atomically`, so the
replace sits beneath the rule.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from epds.core.errors import ConfigError


def _new_file_mode() -> int:
    """The mode a new file gets here: read-write for all, less the process's umask."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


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

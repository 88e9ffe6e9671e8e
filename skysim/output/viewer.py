"""Where a Rerun recording goes: an ``.rrd`` file, a live Rerun Viewer, or both.

Every command that records takes the same three options (:func:`add_recording_options`) and
turns them into one :class:`RecordingTarget` (:func:`recording_target`) before any flying, so
a bad file name or an address where no viewer listens is refused at once, not after the run.
"""

from __future__ import annotations

import argparse
import socket
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from urllib.parse import urlsplit

from epds.core.atomic import check_writable
from epds.core.errors import ConfigError

RECORDING_SUFFIXES = (".rrd",)
VIEWER_PORT = 9876
"""The port a spawned viewer listens on (Rerun's default)."""
GRPC_SCHEMES = ("rerun", "rerun+http", "rerun+https")
_REACH_TIMEOUT_S = 2.0


@dataclass(frozen=True)
class RecordingTarget:
    """An ``.rrd`` file to write (``save``) and a viewer's gRPC URL to stream to (``url``)."""

    save: Path | None = None
    url: str | None = None

    def __bool__(self) -> bool:
        return self.save is not None or self.url is not None

    def saving_to(self, path: Path | None) -> RecordingTarget:
        return replace(self, save=None if path is None else Path(path))


def as_target(record: RecordingTarget | str | Path | None) -> RecordingTarget:
    """A target from what callers pass: a target, a file path, or nothing."""
    if isinstance(record, RecordingTarget):
        return record
    return RecordingTarget(save=None if record is None else Path(record))


def viewer_url(address: str) -> str:
    """The gRPC URL of ``address``: ``HOST:PORT`` or a ``rerun+http://HOST:PORT/proxy`` URL."""
    text = address.strip()
    if "://" not in text:
        text = f"rerun+http://{text}/proxy"
    parts = urlsplit(text)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in GRPC_SCHEMES or not parts.hostname or port is None or parts.path != "/proxy":
        raise ConfigError(
            f"--connect {address!r} is not a viewer address; give HOST:PORT (e.g. 127.0.0.1:{VIEWER_PORT}) "
            f"or a gRPC URL such as rerun+http://127.0.0.1:{VIEWER_PORT}/proxy"
        )
    return text


def add_recording_options(parser: argparse.ArgumentParser, what: str, default_save: str = "none written",
                          note: str = "") -> None:
    """``--save FILE`` (alias ``--record``), ``--spawn`` and ``--connect ADDR`` on ``parser``."""
    parser.add_argument("--save", "--record", dest="save", type=Path, default=None, metavar="FILE",
                        help=f"write {what} as a Rerun .rrd file{'; ' + note if note else ''}; --record is "
                             f"the same option (default: {default_save})")
    live = parser.add_mutually_exclusive_group()
    live.add_argument("--spawn", action="store_true",
                      help=f"start a Rerun Viewer on port {VIEWER_PORT} and stream the recording to it "
                           "(default: off; needs a display)")
    live.add_argument("--connect", metavar="ADDR", default=None,
                      help="stream the recording to a running Rerun Viewer at ADDR, HOST:PORT or a gRPC URL "
                           f"such as rerun+http://127.0.0.1:{VIEWER_PORT}/proxy (default: none)")


def recording_target(args: argparse.Namespace, default_save: Path | None = None) -> RecordingTarget:
    """The target the options name, checked now: the file writable, the viewer reachable (or
    spawned)."""
    save = args.save if args.save is not None else default_save
    if save is not None:
        check_writable(save, RECORDING_SUFFIXES, "recording")
    url = None
    if args.connect is not None:
        url = viewer_url(args.connect)
        _check_reachable(url, args.connect)
    elif args.spawn:
        url = spawn_viewer()
    return RecordingTarget(save=None if save is None else Path(save), url=url)


def spawn_viewer(port: int = VIEWER_PORT) -> str:
    """Start a Rerun Viewer listening on ``port`` (Rerun waits until it is ready); its URL."""
    import rerun as rr

    beside_python = Path(sys.executable).with_name("rerun")
    try:
        # Rerun ignores a spawn without an enabled stream, hence the throwaway one.
        rr.spawn(port=port, connect=False, recording=rr.RecordingStream("skysim"),
                 executable_path=str(beside_python) if beside_python.exists() else None)
    except Exception as exc:
        raise ConfigError(f"--spawn could not start a Rerun Viewer: {exc}; save a file with --save and "
                          "open it with `rerun FILE` instead") from exc
    return f"rerun+http://127.0.0.1:{port}/proxy"


def _check_reachable(url: str, address: str) -> None:
    parts = urlsplit(url)
    try:
        socket.create_connection((parts.hostname, parts.port), timeout=_REACH_TIMEOUT_S).close()
    except OSError as exc:
        raise ConfigError(f"--connect {address}: no Rerun Viewer answers at {parts.hostname}:{parts.port} "
                          f"({exc.strerror or exc}); start one with `rerun` or use --spawn") from None

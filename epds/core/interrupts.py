"""SIGINT and SIGTERM stop every command the same way: an :class:`Interrupted` the one runner catches.

A terminal stops a command with SIGINT (Ctrl-C); a service manager, a batch scheduler or Ray
stops it with SIGTERM. While :func:`interruptible` holds (the runner,
:func:`epds.core.commands.run_guarded`, holds it round every command), either signal raises
:class:`Interrupted` in the main thread. It is a KeyboardInterrupt, so what cleans up on Ctrl-C
(worker pools stopped, locks released, temporary files removed) cleans up on SIGTERM too, and
the interpreter exits normally: no traceback, no resource-tracker warning. The runner ends the
command with one line and the shells' status for a signal, 128 + its number (130, 143).

On the way out a long command says what it kept and how to go on (:func:`keeping`). A signal
the command was started ignoring (SIGINT in a shell's background job) stays ignored; after the
first signal both are ignored until the command has ended, so its clean-up runs once, whole.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager

STOPPING_SIGNALS = (signal.SIGINT, signal.SIGTERM)
SIGNAL_EXIT_BASE = 128
"""A process ended by signal N exits 128 + N (POSIX shells' convention: 130 for SIGINT, 143 for SIGTERM)."""


class Interrupted(KeyboardInterrupt):
    """A command stopped by ``signum``; ``kept`` says what it kept, innermost first."""

    def __init__(self, signum: int = signal.SIGINT):
        super().__init__(signal.Signals(signum).name)
        self.signum = int(signum)
        self.kept: list[str] = []

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        return SIGNAL_EXIT_BASE + self.signum

    def line(self, name: str) -> str:
        """The one line the command ends with: what was interrupted, by what, and what was kept."""
        return "; ".join([f"{name}: interrupted by {self.signal_name}", *self.kept])


def interruption(exc: KeyboardInterrupt) -> Interrupted:
    """``exc`` as an :class:`Interrupted` (a bare KeyboardInterrupt is SIGINT's)."""
    return exc if isinstance(exc, Interrupted) else Interrupted(signal.SIGINT)


@contextmanager
def interruptible() -> Iterator[None]:
    """SIGINT and SIGTERM raise :class:`Interrupted` while this holds (in the main thread only,
    where Python runs signal handlers); the previous handlers come back afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {signum: signal.getsignal(signum) for signum in STOPPING_SIGNALS}

    def stop(signum, _frame):
        for other in STOPPING_SIGNALS:
            if signal.getsignal(other) is stop:
                signal.signal(other, signal.SIG_IGN)
        raise Interrupted(signum)

    for signum, handler in previous.items():
        if handler is not signal.SIG_IGN:
            signal.signal(signum, stop)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, signal.SIG_DFL if handler is None else handler)


@contextmanager
def keeping(what: Callable[[], str]) -> Iterator[None]:
    """On an interruption, add ``what()`` (what the command kept, and how to go on) to its line."""
    try:
        yield
    except KeyboardInterrupt as exc:
        stopped = interruption(exc)
        stopped.kept.append(what())
        raise stopped from None


@contextmanager
def held_from_workers() -> Iterator[None]:
    """While worker processes are started: SIGINT and SIGTERM blocked in this thread, so that a
    worker, which inherits the mask through fork and exec, cannot be stopped by them while it is
    still importing; it unblocks them once it ignores them (:func:`leave_signals_to_parent`).
    This process loses none: another thread takes a signal meanwhile, or it arrives on unblocking."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOPPING_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def leave_signals_to_parent() -> None:
    """In a worker process: ignore SIGINT and SIGTERM (a terminal's Ctrl-C reaches the whole
    process group) and let the parent, which catches them, stop the worker itself."""
    for signum in STOPPING_SIGNALS:
        signal.signal(signum, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOPPING_SIGNALS)

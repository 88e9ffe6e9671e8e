"""A small text progress bar on stderr: items done, elapsed and estimated remaining time.

It draws only on a terminal, redrawing one line; in logs, pipes and CI it prints nothing, so
that what a run leaves behind holds its results alone. ``enabled=False`` (a command's
``--quiet``) silences it on a terminal too.
"""

from __future__ import annotations

import sys
import time

BAR_WIDTH = 30
REDRAW_S = 0.1
"""Shortest time between two redraws: a bar advanced thousands of times costs nothing."""


def is_terminal(stream) -> bool:
    """Whether ``stream`` is an open terminal (a closed or odd stream is not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


class ProgressBar:
    """``total`` items of ``unit``; ``label`` goes before the bar and a note after the counts."""

    def __init__(self, total: int, unit: str, *, enabled: bool = True, stream=None, label: str = ""):
        self.total = max(int(total), 0)
        self.unit = unit
        self.label = label
        self.note = ""
        self.done = 0
        self.stream = stream or sys.stderr
        self.start = time.perf_counter()
        self.interactive = is_terminal(self.stream)
        self.enabled = enabled and self.interactive
        self._drawn_s = -float("inf")
        self._width = 0
        self._closed = False

    def __enter__(self) -> ProgressBar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def advance(self, n: int = 1, note: str | None = None) -> None:
        self.update(self.done + n, note)

    def update(self, done: int, note: str | None = None, *, total: int | None = None) -> None:
        """Set how many items are done (the note, the total where it was not known at the start),
        redrawing at most every REDRAW_S."""
        if total is not None:
            self.total = max(int(total), 0)
        self.done = min(max(int(done), 0), self.total)
        if note is not None:
            self.note = note
        if not self.enabled or self._closed:
            return
        now = time.perf_counter()
        if self.done < self.total and now - self._drawn_s < REDRAW_S:
            return
        self._drawn_s = now
        self._draw()

    def line(self) -> str:
        elapsed = time.perf_counter() - self.start
        fraction = self.done / self.total if self.total else 1.0
        filled = round(BAR_WIDTH * fraction)
        remaining = elapsed * (1.0 - fraction) / fraction if fraction > 0 else float("nan")
        eta = f"{remaining:.0f} s" if remaining == remaining else "?"
        label = f"{self.label} " if self.label else ""
        note = f"  {self.note}" if self.note else ""
        return (f"{label}[{'#' * filled}{'.' * (BAR_WIDTH - filled)}] {self.done}/{self.total} "
                f"{self.unit}{note}  elapsed {elapsed:.0f} s  remaining {eta}")

    def clear(self) -> None:
        """Wipe the drawn line, so that a line printed next starts clean; the next update redraws."""
        if self.enabled and not self._closed and self._width:
            self.stream.write("\r" + " " * self._width + "\r")
            self.stream.flush()
            self._width = 0
            self._drawn_s = -float("inf")

    def close(self) -> None:
        """Draw the last state and end the line; a closed bar draws no more."""
        if self.enabled and not self._closed:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()
        self._closed = True

    def _draw(self) -> None:
        text = self.line()
        self.stream.write("\r" + text + " " * max(self._width - len(text), 0))
        self.stream.flush()
        self._width = len(text)

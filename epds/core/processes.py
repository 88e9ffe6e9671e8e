"""Worker processes that never outlive the command that started them.

A campaign or an experiments run computes in child processes. If the parent is killed (even
with SIGKILL, which runs no clean-up), its children must stop too: they would go on writing
into a folder a new run may already own. :func:`die_with_parent`, called first thing in each
child (a pool's initializer, a subprocess's ``preexec_fn``), asks the kernel to send the child
SIGKILL when its parent dies (Linux ``PR_SET_PDEATHSIG``), and ends the child at once if the
parent is already gone. Elsewhere it does nothing. A parent that is interrupted stops a child
command it waits for (:func:`finish_child`) before it ends.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int) -> None:
    """In a child of ``parent_pid``: be killed when that parent dies."""
    if not sys.platform.startswith("linux"):
        return
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent_pid:
        os._exit(1)


CHILD_STOP_S = 10.0
"""How long a child command stopped by its parent is given to end (a campaign kills its workers
and exits within a second; the rest is room for a loaded machine) before it is killed."""


def finish_child(child: subprocess.Popen) -> tuple[str | None, str | None]:
    """Wait for ``child`` and return its output (stdout, stderr). Interrupted, stop it first with
    SIGTERM (which a command of this project ends cleanly on, keeping what it finished), then with
    SIGKILL after :data:`CHILD_STOP_S`, and let the interruption go on."""
    try:
        return child.communicate()
    except KeyboardInterrupt:
        child.terminate()
        try:
            child.communicate(timeout=CHILD_STOP_S)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        raise

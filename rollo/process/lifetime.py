"""How a child lives and ends with its command: it dies with its parent, and cleanup that must
finish whole is not cut by an ending signal."""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
from collections.abc import Iterator

#: The signals that end a rollo command (rollo.robot.safety's): held back across a fork.
ENDING = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}

_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int | None = None) -> None:
    """This process gets SIGKILL when its parent dies, however the parent dies (SIGKILL too): a
    worker must not outlive the command, holding its stdout and stderr (a pipe that a CI step
    reads to its end would wait forever). Linux only (elsewhere nothing happens); ``parent_pid``
    (the parent's, as it knew it) ends this process at once if the parent is gone already."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    ppid = os.getppid()
    if ppid == 1 or (parent_pid is not None and ppid != parent_pid):
        os._exit(1)  # the parent went before the death signal was set


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait (blocked) until the block ends, then arrive: for cleanup
    that must finish whole (a partial output removed, a bag folder put in place)."""
    held = signal.pthread_sigmask(signal.SIG_BLOCK, ENDING)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


__all__ = ["ENDING", "die_with_parent", "signals_held"]

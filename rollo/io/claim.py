"""One writer per output: a second rollo that names an output another one is writing is refused.

Two runs given the same ``-o`` would each write beside it and rename over it at their end, so
the last rename wins, and a run with two outputs (a replay's ``.rrd`` and ``.tum``) can end with
one of each. :func:`claim_output` takes the output for this process: an abstract Unix socket
named after the output's real path (Linux), which the kernel releases when the process ends,
however it ends. No file is written for it; elsewhere than Linux nothing is claimed.
"""

from __future__ import annotations

import errno
import hashlib
import os
import socket
from pathlib import Path

from rollo.errors import RecordingError


class OutputBusyError(RecordingError):
    """Another rollo process is writing this output now."""


_held: dict[bytes, socket.socket] = {}


def claim_output(path: Path) -> None:
    """This process writes ``path`` (until it ends); an :class:`OutputBusyError` when another
    rollo does now. Claiming it again here is a no-op."""
    real = os.fsencode(os.path.realpath(path))  # a symlink or another spelling is the same output
    if real in _held:
        return
    name = b"\0rollo-output-" + hashlib.sha256(real).hexdigest().encode()
    claim = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    try:
        claim.bind(name)
    except OSError as exc:
        claim.close()
        if exc.errno == errno.EADDRINUSE:
            raise OutputBusyError(
                f"{str(path)!r} is being written by another rollo now: wait for it to end, or give another name"
            ) from None
        return  # no abstract sockets here: not claimed
    _held[real] = claim


def release_claims() -> None:
    """Let go of every output this process claimed (its command is over)."""
    while _held:
        _, claim = _held.popitem()
        claim.close()


__all__ = ["OutputBusyError", "claim_output", "release_claims"]

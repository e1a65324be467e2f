"""The process machinery, behind one door: work in forked children (:mod:`~rollo.process.child`:
the recording reader, which a corrupt file may abort; a worker that prepares numba's kernels
while the command imports Rerun), a pool of spawned workers (:mod:`~rollo.process.pool`, for
``--jobs``), the C allocator's thresholds (:mod:`~rollo.process.allocator`), a command without
pandas and scipy (:mod:`~rollo.process.imports`), the objects frozen for the interpreter's exit
(:mod:`~rollo.process.exit`), and how children live and end with their command
(:mod:`~rollo.process.lifetime`).

``ROLLO_ONE_PROCESS=1`` (:func:`one_process`) turns every one of them off: everything runs in the
command's own process, as plain Python would run it. Nothing here starts a process on import.
"""

from __future__ import annotations

from rollo.process.allocator import keep_freed_memory
from rollo.process.child import PIPE_BYTES, Child, ChildTraceback, EndedError, NoAnswerError, Worker, pipe, sendable
from rollo.process.exit import freeze_for_exit
from rollo.process.imports import without_unused_packages
from rollo.process.lifetime import die_with_parent, signals_held
from rollo.process.switch import ONE_PROCESS_ENV, one_process

__all__ = [
    "ONE_PROCESS_ENV",
    "PIPE_BYTES",
    "Child",
    "ChildTraceback",
    "EndedError",
    "NoAnswerError",
    "Worker",
    "die_with_parent",
    "freeze_for_exit",
    "keep_freed_memory",
    "one_process",
    "pipe",
    "sendable",
    "signals_held",
    "without_unused_packages",
]

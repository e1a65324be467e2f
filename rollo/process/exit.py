"""How a command's process ends once the command returned."""

from __future__ import annotations

import gc

from rollo.process.switch import one_process


def freeze_for_exit() -> None:
    """Freeze every object made so far: the collections of the interpreter's teardown skip frozen
    objects, and would otherwise walk all that the imports made (rerun, numba, pyarrow): 0.2 s of
    a replay's 1.1 s (benchmarks/filter_speed.py). Not under
    :func:`~rollo.process.switch.one_process`. (Ending the process with ``os._exit`` after the
    atexit handlers saved 2 % more: not kept.)"""
    if not one_process():
        gc.freeze()


__all__ = ["freeze_for_exit"]

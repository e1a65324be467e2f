"""Busy loops beside a measurement: a loaded machine, made on purpose and ended with it."""

from __future__ import annotations

import contextlib
import multiprocessing
import time
from collections.abc import Iterator


def burn(seconds: float) -> None:
    """Spin one core for ``seconds`` (bounded: it ends on its own)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        pass


@contextlib.contextmanager
def busy_loops(count: int, seconds: float) -> Iterator[None]:
    """``count`` processes spinning for at most ``seconds`` while the block runs; ended with it."""
    burners = [multiprocessing.Process(target=burn, args=(seconds,), daemon=True) for _ in range(count)]
    for burner in burners:
        burner.start()
    try:
        yield
    finally:
        for burner in burners:
            burner.terminate()
            burner.join()

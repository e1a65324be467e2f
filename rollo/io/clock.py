"""The one clock abstraction: wall clock for live runs, virtual clock for simulated ones.

Times are seconds since the Unix epoch (float), so a recording's ``time`` timeline reads as a
date in both cases. Nothing else in rollo calls ``time.sleep`` or ``time.time``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """What controllers need from time."""

    @property
    def realtime(self) -> bool:
        """True when the clock follows the wall clock."""
        ...

    def now_s(self) -> float:
        """Current time (s since the epoch)."""
        ...

    def sleep_until(self, t_s: float) -> None:
        """Return once ``now_s() >= t_s`` (at once if it already is)."""
        ...


def wall_time_s() -> float:
    """Wall-clock time now (s since the epoch)."""
    return time.time()


class WallClock:
    """Wall-clock time, advanced with the monotonic clock so that it never steps backwards."""

    realtime = True

    def __init__(self) -> None:
        self._epoch_s = time.time()
        self._mono0_s = time.monotonic()

    def now_s(self) -> float:
        return self._epoch_s + (time.monotonic() - self._mono0_s)

    def sleep_until(self, t_s: float) -> None:
        while True:
            remaining = t_s - self.now_s()
            if remaining <= 0.0:
                return
            time.sleep(remaining)


class VirtualClock:
    """Simulated time: ``sleep_until`` jumps ahead at once, after the advance hooks have run.

    Hooks receive the target time before the clock moves, so a simulator can consume what was
    sent at the current instant and integrate up to the target.
    """

    realtime = False

    def __init__(self, start_s: float) -> None:
        self._now_s = start_s
        self._hooks: list[Callable[[float], None]] = []

    def on_advance(self, hook: Callable[[float], None]) -> None:
        """Call ``hook(target_s)`` every time the clock is about to advance."""
        self._hooks.append(hook)

    def now_s(self) -> float:
        return self._now_s

    def sleep_until(self, t_s: float) -> None:
        if t_s <= self._now_s:
            return
        for hook in self._hooks:
            hook(t_s)
        self._now_s = t_s

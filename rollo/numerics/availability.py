"""When a filter had measurements: the steps of its availability (1 from a measurement on, 0
from its timeout in a gap until the next), the one definition of an outage that the recording
draws and the scores count (pure)."""

from __future__ import annotations

import numpy as np


class Availability:
    """When measurements were there: 1 from a measurement on, 0 from the filter's timeout in a
    gap until the next. Fed in pieces (a live run) or whole, it gives the same steps."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._last_s: float | None = None
        self._down = True

    def steps(self, measured_s: np.ndarray, end_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(stamps, values, gap before each rise (s; NaN for a fall, the first rise and the hold at
        the end), whether each is a change (False: the hold at a piece's end, the value it had))
        for a piece of rows with these measurement stamps, ending at ``end_s``."""
        m = np.asarray(measured_s, dtype=np.float64)
        t_out, value, gap = np.zeros(0), np.zeros(0), np.zeros(0)
        if len(m):
            # before each stamp but the first the state is up (the stamp before raised it): a gap
            # longer than the timeout is a fall at its start + timeout, then a rise at the stamp
            before = np.concatenate([[np.nan if self._last_s is None else self._last_s], m[:-1]])
            gaps = m - before  # NaN before the very first stamp
            fall = gaps > self.timeout_s
            fall[0] = fall[0] and not self._down
            rise = fall.copy()
            rise[0] = self._down or fall[0]
            falls, rises = np.flatnonzero(fall), np.flatnonzero(rise)
            order = np.argsort(np.concatenate([2 * falls, 2 * rises + 1]), kind="stable")
            t_out = np.concatenate([before[falls] + self.timeout_s, m[rises]])[order]
            value = np.concatenate([np.zeros(len(falls)), np.ones(len(rises))])[order]
            gap = np.concatenate([np.full(len(falls), np.nan), gaps[rises]])[order]
            self._last_s, self._down = float(m[-1]), False
        tail_t: list[float] = []
        tail_value: list[float] = []
        tail_change: list[bool] = []
        if self._last_s is not None and not self._down and end_s - self._last_s > self.timeout_s:
            tail_t.append(self._last_s + self.timeout_s)
            tail_value.append(0.0)
            tail_change.append(True)
            self._down = True
        last_s = tail_t[-1] if tail_t else (float(t_out[-1]) if len(t_out) else None)
        if self._last_s is not None and (last_s is None or end_s > last_s):
            # the state held to the piece's end: a step series of one change draws nothing
            tail_t.append(end_s)
            tail_value.append(0.0 if self._down else 1.0)
            tail_change.append(False)
        return (
            np.concatenate([t_out, tail_t]),
            np.concatenate([value, tail_value]),
            np.concatenate([gap, np.full(len(tail_t), np.nan)]),
            np.concatenate([np.ones(len(t_out), dtype=bool), np.array(tail_change, dtype=bool)]),
        )


__all__ = ["Availability"]

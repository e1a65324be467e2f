"""Rejected inputs told once a second, not once each: a flood of bad datagrams must not become a
flood of lines (or of recorded events) that starves the loop that drives the robot."""

from __future__ import annotations

from dataclasses import dataclass

#: How often a count of rejections is told (s).
REPORT_EVERY_S = 1.0


@dataclass(slots=True)
class RejectTally:
    """The first rejection after a quiet second is told at once; the rest as one count a second."""

    every_s: float = REPORT_EVERY_S
    total: int = 0
    _pending: int = 0
    _last_text: str = ""
    _window_start_s: float | None = None

    def add(self, t_s: float, text: str) -> str | None:
        """A rejection at ``t_s``: the line to tell now, or None (it is counted)."""
        self.total += 1
        if self._window_start_s is None or t_s - self._window_start_s >= self.every_s:
            due = self.due(t_s)
            self._window_start_s = t_s
            return text if due is None else f"{due}; {text}"
        self._pending += 1
        self._last_text = text
        return None

    def due(self, t_s: float) -> str | None:
        """The count of rejections not told yet, once its second is over."""
        if not self._pending or self._window_start_s is None or t_s - self._window_start_s < self.every_s:
            return None
        return self._take(t_s)

    def flush(self, t_s: float) -> str | None:
        """Whatever is still counted (at the end of a run)."""
        return self._take(t_s) if self._pending and self._window_start_s is not None else None

    def _take(self, t_s: float) -> str:
        assert self._window_start_s is not None
        count, last = self._pending, self._last_text
        span = t_s - self._window_start_s
        self._pending, self._last_text, self._window_start_s = 0, "", None
        return f"{count} more rejected in {span:.1f} s (last: {last})"

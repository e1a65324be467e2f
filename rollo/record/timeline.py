"""A recording's two timelines: every row is stamped on both.

``time`` is a timestamp (s since the epoch): what checks, eval and calibration read.
``run_time`` is the same instant in seconds from the run's start: what a user reads in the
viewer (a simulated run's virtual clock and a 2016 or MRCLAM run's dates mean nothing to them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import rerun as rr

from rollo.record import paths


@dataclass(frozen=True, slots=True)
class Timelines:
    """Stamps rows on both timelines; ``origin_s`` (s since the epoch) is run time 0."""

    origin_s: float

    def columns(self, t_s: np.ndarray) -> list[rr.TimeColumn]:
        """Index columns for ``send_columns`` (stamps in s since the epoch)."""
        t = np.asarray(t_s, dtype=np.float64)
        return [
            rr.TimeColumn(paths.TIMELINE, timestamp=t),
            rr.TimeColumn(paths.RUN_TIMELINE, duration=t - self.origin_s),
        ]

    def set(self, rec: rr.RecordingStream, t_s: float) -> None:
        """The time of the rows logged next (s since the epoch)."""
        rec.set_time(paths.TIMELINE, timestamp=t_s)
        rec.set_time(paths.RUN_TIMELINE, duration=t_s - self.origin_s)


__all__ = ["Timelines"]

"""A recording's timeline: every row is stamped on ``run_time``, seconds from the run's start.

That is what a user reads in the viewer (a simulated run's virtual clock and a 2016 or MRCLAM
run's dates mean nothing to them). The stamp itself (s since the epoch: what checks, eval and
calibration read) is run time plus the run's origin, stated once as the recording's
``run_origin_s`` property (:data:`rollo.record.paths.RUN_ORIGIN_SETTING`). A second timeline of
the stamps cost every row another 6 bytes: a quarter of an hour-long replay's file.

Durations are given in whole nanoseconds, rounded: a stamp read back as origin + run time is the
stamp that was logged (the difference of two stamps of one run is exact in floating point).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from rollo.record import paths

if TYPE_CHECKING:
    import rerun as rr


def run_nanoseconds(t_s: np.ndarray, origin_s: float) -> np.ndarray:
    """Stamps (s since the epoch) as run time in whole nanoseconds (timedelta64[ns])."""
    offset = np.asarray(t_s, dtype=np.float64) - origin_s
    return np.rint(offset * 1e9).astype(np.int64).astype("timedelta64[ns]")


def stamps_of_run_ns(run_ns: np.ndarray, origin_s: float) -> np.ndarray:
    """Run times (int64 ns) back as stamps (s since the epoch): the inverse of :func:`run_nanoseconds`."""
    seconds: np.ndarray = origin_s + np.asarray(run_ns, dtype=np.int64) * 1e-9
    return seconds


@dataclass(frozen=True, slots=True)
class Timelines:
    """Stamps rows on the run timeline; ``origin_s`` (s since the epoch) is run time 0."""

    origin_s: float

    def columns(self, t_s: np.ndarray) -> list[rr.TimeColumn]:
        """Index columns for ``send_columns`` (stamps in s since the epoch)."""
        import rerun as rr

        return [rr.TimeColumn(paths.RUN_TIMELINE, duration=run_nanoseconds(t_s, self.origin_s))]

    def recorded_s(self, t_s: np.ndarray) -> np.ndarray:
        """Stamps (s since the epoch) as the recording gives them back: the stamps themselves,
        but for rows less than half a nanosecond apart, which become one."""
        return stamps_of_run_ns(run_nanoseconds(t_s, self.origin_s).astype(np.int64), self.origin_s)

    def state_origin(self, rec: rr.RecordingStream) -> None:
        """The origin as the recording's setting: what every row's stamp is read back from."""
        import rerun as rr

        any_values: Any = rr.AnyValues  # its keyword arguments are the values' names
        rec.send_property(paths.SETTINGS_PROPERTY, any_values(**{paths.RUN_ORIGIN_SETTING: self.origin_s}))

    def set(self, rec: rr.RecordingStream, t_s: float) -> None:
        """The time of the rows logged next (s since the epoch)."""
        rec.set_time(paths.RUN_TIMELINE, duration=run_nanoseconds(np.array([t_s]), self.origin_s)[0])


__all__ = ["Timelines", "run_nanoseconds", "stamps_of_run_ns"]

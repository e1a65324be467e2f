"""What an input holds that is not data, found before any work is sized by it (pure).

One NaN pose turned a whole offline replay into NaN (the filter's covariance takes it in and
never lets it go); one stamp a year late made the preprocessor lay a tick grid over the year
(gigabytes); a bag whose pose clock and control clock do not meet was filtered on odometry alone
without a word. So every offline input is cleaned first, each drop counted and told:

- rows with a value that is not a finite number (a stamp, a pose, a wheel speed), or with a
  covariance that is not one (not finite, a negative or absurd variance), are dropped
  (:func:`finite_rows`);
- stamps far from the rest of their stream (more than :data:`OUTLIER_SPREADS` times its
  interquartile range, and more than :data:`OUTLIER_LEAST_S`, from its median) are dropped
  (:func:`stamp_outliers`): a robust rule, which a block of up to a quarter of bad stamps does
  not move;
- streams that must run together and do not meet in time are refused (:func:`overlap_s`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: A stamp this many interquartile ranges of its stream from the stream's median is an outlier.
OUTLIER_SPREADS = 10.0
#: ... and at least this far (s): a short stream's spread is small.
OUTLIER_LEAST_S = 600.0
#: A pose variance above this (m², rad²) says nothing (a kilometre's std); a covariance entry
#: that large or larger is not a measurement's.
MAX_POSE_VARIANCE = 1e6
#: Fewer samples than this: no stamp is called an outlier (there is no spread to judge by).
_LEAST_FOR_SPREAD = 8


def finite_rows(*columns: np.ndarray) -> np.ndarray:
    """Rows (along the first axis) whose values are all finite, in every column given."""
    keep = np.ones(len(columns[0]), dtype=bool)
    for column in columns:
        values = np.asarray(column, dtype=np.float64).reshape(len(column), -1)
        keep &= np.all(np.isfinite(values), axis=1)
    return keep


def usable_covariances(covariance: np.ndarray) -> np.ndarray:
    """Rows of (n, 3, 3) covariances that are covariances: finite, variances not negative and at
    most :data:`MAX_POSE_VARIANCE`, every entry within it."""
    c = np.asarray(covariance, dtype=np.float64)
    flat = c.reshape(len(c), -1)
    variances = np.diagonal(c, axis1=1, axis2=2)
    with np.errstate(invalid="ignore"):
        usable: np.ndarray = (
            np.all(np.isfinite(flat), axis=1)
            & np.all(variances >= 0.0, axis=1)
            & np.all(np.abs(flat) <= MAX_POSE_VARIANCE, axis=1)
        )
    return usable


def stamp_outliers(t_s: np.ndarray) -> np.ndarray:
    """True at the stamps far from the rest of their stream (see the module); finite stamps in."""
    t = np.asarray(t_s, dtype=np.float64)
    if len(t) < _LEAST_FOR_SPREAD:
        return np.zeros(len(t), dtype=bool)
    low, median, high = np.percentile(t, [25.0, 50.0, 75.0])
    reach = max(OUTLIER_SPREADS * float(high - low), OUTLIER_LEAST_S)
    outliers: np.ndarray = np.abs(t - median) > reach
    return outliers


def overlap_s(a_s: np.ndarray, b_s: np.ndarray) -> float:
    """How long two streams' spans overlap (s; negative: the gap between them)."""
    return float(min(np.max(a_s), np.max(b_s)) - max(np.min(a_s), np.min(b_s)))


@dataclass(frozen=True, slots=True)
class Dropped:
    """What cleaning dropped from one stream: rows that were not numbers, stamps far off."""

    stream: str  # "measurements", "wheel speeds", "Vicon truth poses"
    not_numbers: int = 0
    far_stamps: int = 0
    farthest_s: float = 0.0  # how far the farthest dropped stamp is from the stream's middle (s)

    def describe(self, of: int) -> str | None:
        """One line, or None when nothing was dropped (``of``: the stream's rows before)."""
        parts = []
        if self.not_numbers:
            parts.append(f"{self.not_numbers} not finite numbers (NaN, inf, or a covariance that is not one)")
        if self.far_stamps:
            parts.append(f"{self.far_stamps} stamped far from the rest (up to {_duration(self.farthest_s)} off)")
        return f"dropped {' and '.join(parts)} of {of} {self.stream}" if parts else None


def _duration(seconds: float) -> str:
    for unit, size in (("days", 86_400.0), ("h", 3600.0), ("min", 60.0)):
        if seconds >= 2 * size:
            return f"{seconds / size:.0f} {unit}"
    return f"{seconds:.0f} s"


def clean_stream(stream: str, t_s: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, Dropped]:
    """The rows of a stream to keep (a mask) and what was dropped, by both rules."""
    numbers = finite_rows(t_s, *columns)
    t = np.asarray(t_s, dtype=np.float64)
    far = np.zeros(len(numbers), dtype=bool)
    far[numbers] = stamp_outliers(t[numbers])
    farthest = float(np.max(np.abs(t[far] - np.median(t[numbers])))) if far.any() else 0.0
    return numbers & ~far, Dropped(stream, int((~numbers).sum()), int(far.sum()), farthest)


__all__ = [
    "MAX_POSE_VARIANCE",
    "Dropped",
    "clean_stream",
    "finite_rows",
    "overlap_s",
    "stamp_outliers",
    "usable_covariances",
]

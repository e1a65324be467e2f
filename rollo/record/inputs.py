"""A recording's filter inputs as arrays: the wheel speeds (odometry) and the mocap poses.

What ``rollo replay`` (of a rollo recording), ``rollo eval`` (dead reckoning, outage drift) and
``rollo calibrate`` re-run the filter on.
"""

from __future__ import annotations

import numpy as np

from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import Recording


def recorded_odometry(recording: Recording) -> Odometry | None:
    """The wheel speeds, held from their stamps (None: the recording has none)."""
    if not recording.rows(paths.WHEEL_SPEEDS):
        return None
    speeds = recording.scalar_rows(paths.WHEEL_SPEEDS, 2)
    return Odometry(recording.times_s(paths.WHEEL_SPEEDS), speeds[:, 0], speeds[:, 1])


def recorded_mocap(recording: Recording) -> Trajectory | None:
    """The mocap samples, before the preprocessor (None: none)."""
    if not recording.rows(paths.MOCAP_POSE):
        return None
    positions = recording.vectors(paths.MOCAP_POSE, "positions")
    heading = recording.headings(paths.MOCAP_POSE)
    return Trajectory(recording.times_s(paths.MOCAP_POSE), np.column_stack([positions[:, :2], heading]))


__all__ = ["recorded_mocap", "recorded_odometry"]

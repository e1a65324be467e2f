"""Poses on the map, columnar: the simulator's truth, mocap samples, dead reckoning, and their
trails. Arrays in (stamps in s since the epoch, x and y in m, θ in rad), ``send_columns`` out.

A pose's every row is data (the truth's position a point, its heading a plot); its heading arrow
is a glyph, drawn at most every :data:`GLYPH_STEP_S`: at the map's scale nothing moves further
in that time, and an arrow a row was most of an hour-long replay's file (its vector is 14 bytes
a row where a point's position is 4).

A trail is logged as it grows: one short segment per :data:`TRAIL_STEP_S`, stamped when the
robot reached its end, and the map shows each trail's segments from the start to the cursor
(a visible time range in the blueprint). Scrubbing back shows the path so far and nothing after
it, and the file grows with the run's length, not with its square.
"""

from __future__ import annotations

import numpy as np
import rerun as rr

from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.columns import arrow_rows, point_rows, scalar_rows, strip_rows
from rollo.record.style import Styles, layer_z
from rollo.record.timeline import Timelines

#: Length of the heading arrow on the map when the run's extent is not known (m).
ARROW_LENGTH_M = 0.15
#: Trails are drawn from points this far apart in time (s).
TRAIL_STEP_S = 0.2
#: Heading arrows (the truth's, the estimate's, the smoother's) are drawn at most this often (s of data).
GLYPH_STEP_S = 0.1


def thinned(t_s: np.ndarray, step_s: float) -> np.ndarray:
    """Indices of the first sample in each ``step_s`` slot (counted from the first sample)."""
    if not len(t_s):
        return np.zeros(0, dtype=np.intp)
    slot = np.floor((t_s - t_s[0]) / step_s)
    return np.flatnonzero(np.append(True, slot[1:] != slot[:-1]))


def glyph_length_m(extent_m: float | None) -> float:
    """The heading arrow's length on a map that frames ``extent_m``: a few percent of the view,
    so the robot is seen at the default zoom of a 0.5 m or a 10 m run alike."""
    if extent_m is None:
        return ARROW_LENGTH_M
    return float(np.clip(0.06 * extent_m, 0.04, 0.6))


def _xyz(x_m: np.ndarray, y_m: np.ndarray, z_m: float = 0.0) -> np.ndarray:
    return np.column_stack([x_m, y_m, np.full(len(x_m), z_m)])


class Trail:
    """A path as segments: the first sample in each :data:`TRAIL_STEP_S` slot (counted from the
    path's first sample) is a point, and each point after the first ends a segment from the one
    before it. Fed in pieces (a live run) or whole (a replay), it gives the same segments."""

    def __init__(self, step_s: float = TRAIL_STEP_S) -> None:
        self.step_s = step_s
        self._origin_s: float | None = None
        self._last_slot: float | None = None
        self._last_xy: np.ndarray | None = None

    def segments(self, t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The segments these samples end: (stamps (m,), strips (m, 2, 3))."""
        t = np.asarray(t_s, dtype=np.float64)
        if not len(t):
            return t, np.zeros((0, 2, 3))
        if self._origin_s is None:
            self._origin_s = float(t[0])
        slot = np.floor((t - self._origin_s) / self.step_s)
        before = np.append(np.nan if self._last_slot is None else self._last_slot, slot[:-1])
        kept = np.flatnonzero(slot != before)
        self._last_slot = float(slot[-1])
        if not len(kept):
            return t[:0], np.zeros((0, 2, 3))
        points = np.column_stack([np.asarray(x_m, dtype=np.float64)[kept], np.asarray(y_m, dtype=np.float64)[kept]])
        starts = points[:-1] if self._last_xy is None else np.vstack([self._last_xy, points[:-1]])
        ends = points[1:] if self._last_xy is None else points
        stamps = t[kept[1:]] if self._last_xy is None else t[kept]
        self._last_xy = points[-1]
        strips = np.zeros((len(ends), 2, 3))
        strips[:, 0, :2] = starts
        strips[:, 1, :2] = ends
        return stamps, strips


def log_trail(
    rec: rr.RecordingStream,
    times: Timelines,
    entity: str,
    trail: Trail,
    t_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
) -> None:
    """Extend a trail by the segments these samples end, one row each."""
    stamps, strips = trail.segments(t_s, x_m, y_m)
    strips[:, :, 2] = layer_z(entity)
    if len(stamps):
        rec.send_columns(
            entity,
            indexes=times.columns(stamps),
            columns=strip_rows(strips),
        )


def log_arrows(
    rec: rr.RecordingStream, times: Timelines, entity: str, t_s: np.ndarray, pose: np.ndarray, length_m: float
) -> None:
    """Pose glyphs: an arrow from (x, y) along θ per row ((n, 3) poses)."""
    rec.send_columns(
        entity,
        indexes=times.columns(t_s),
        columns=arrow_rows(
            _xyz(pose[:, 0], pose[:, 1], layer_z(entity)),
            _xyz(length_m * np.cos(pose[:, 2]), length_m * np.sin(pose[:, 2])),
        ),
    )


def log_pose_rows(rec: rr.RecordingStream, styles: Styles, times: Timelines, entity: str, poses: Trajectory) -> None:
    """A pose stream's every sample, one row each: its position (a point) and its heading (a
    scalar, unwrapped: the heading plot's line) in the same row, so a row's overhead is paid once."""
    heading = styles.continued(entity, poses.pose[:, 2])
    positions = point_rows(_xyz(poses.pose[:, 0], poses.pose[:, 1], layer_z(entity)))
    rec.send_columns(entity, indexes=times.columns(poses.t_s), columns=[*positions, *scalar_rows(heading)])


def log_truth(
    rec: rr.RecordingStream,
    styles: Styles,
    times: Timelines,
    trail: Trail,
    truth: Trajectory,
    glyph_m: float = ARROW_LENGTH_M,
) -> None:
    """The true pose (every row: a point and the heading series; its arrow thinned) and its trail."""
    t_s, pose = truth.t_s, truth.pose
    styles.apply(rec, paths.TRUTH_POSE, paths.TRUTH_ARROW, paths.TRUTH_TRAJECTORY)
    log_pose_rows(rec, styles, times, paths.TRUTH_POSE, truth)
    glyphs = thinned(t_s, GLYPH_STEP_S)
    log_arrows(rec, times, paths.TRUTH_ARROW, t_s[glyphs], pose[glyphs], glyph_m)
    log_trail(rec, times, paths.TRUTH_TRAJECTORY, trail, t_s, pose[:, 0], pose[:, 1])


def log_mocap(rec: rr.RecordingStream, styles: Styles, times: Timelines, trail: Trail, mocap: Trajectory) -> None:
    """Mocap samples (points and heading series) and their trail."""
    t_s, pose = mocap.t_s, mocap.pose
    styles.apply(rec, paths.MOCAP_POSE, paths.MOCAP_TRAIL)
    log_pose_rows(rec, styles, times, paths.MOCAP_POSE, mocap)
    log_trail(rec, times, paths.MOCAP_TRAIL, trail, t_s, pose[:, 0], pose[:, 1])


def log_dead_reckoning(
    rec: rr.RecordingStream, styles: Styles, times: Timelines, trail: Trail, reckoned: Trajectory
) -> None:
    """Dead-reckoning poses as points and their trail."""
    t_s, pose = reckoned.t_s, reckoned.pose
    styles.apply(rec, paths.DEAD_RECKONING_POSE, paths.DEAD_RECKONING_TRAIL)
    rec.send_columns(
        paths.DEAD_RECKONING_POSE,
        indexes=times.columns(t_s),
        columns=point_rows(_xyz(pose[:, 0], pose[:, 1], layer_z(paths.DEAD_RECKONING_POSE))),
    )
    log_trail(rec, times, paths.DEAD_RECKONING_TRAIL, trail, t_s, pose[:, 0], pose[:, 1])


__all__ = [
    "ARROW_LENGTH_M",
    "GLYPH_STEP_S",
    "TRAIL_STEP_S",
    "Trail",
    "glyph_length_m",
    "log_arrows",
    "log_dead_reckoning",
    "log_mocap",
    "log_pose_rows",
    "log_trail",
    "log_truth",
    "thinned",
]

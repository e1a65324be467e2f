"""Poses on the map, columnar: the simulator's truth, mocap samples, dead reckoning, and their
trails. Arrays in (stamps in s since the epoch, x and y in m, θ in rad), ``send_columns`` out."""

from __future__ import annotations

import math

import numpy as np
import rerun as rr

from rollo.record import paths
from rollo.record.style import DEAD_RECKONING, ESTIMATE, TRUTH, Styles

#: Length of the heading arrow on the map (m).
ARROW_LENGTH_M = 0.15
#: Trajectories are drawn from points this far apart in time (s).
TRAIL_STEP_S = 0.1
#: A trajectory is re-logged whole at most every this long, or 2 % of the time elapsed when
#: that is longer, so its cost stays linear-ish in the run length (s).
TRAIL_SNAPSHOT_S = 1.0
TRAIL_SNAPSHOT_FRACTION = 0.02


def _times(t_s: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(paths.TIMELINE, timestamp=np.asarray(t_s, dtype=np.float64))


def _xyz(x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    return np.column_stack([x_m, y_m, np.zeros_like(x_m)])


class Trail:
    """A path decimated to :data:`TRAIL_STEP_S`, re-logged whole at growing intervals."""

    def __init__(self) -> None:
        self._points: list[tuple[float, float, float]] = []
        self._start_s: float | None = None
        self._last_point_s = -math.inf
        self._last_snapshot_s = -math.inf

    def points(self) -> np.ndarray:
        return np.array(self._points)

    def extend(self, t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """Add samples; return the (time, strip) snapshots that fall due."""
        snapshots = []
        last = len(t_s) - 1
        for i, (t, x, y) in enumerate(zip(t_s.tolist(), x_m.tolist(), y_m.tolist(), strict=True)):
            if self._start_s is None:
                self._start_s = t
            if t - self._last_point_s >= TRAIL_STEP_S - 1e-9 or i == last:
                self._points.append((x, y, 0.0))
                self._last_point_s = t
            interval = max(TRAIL_SNAPSHOT_S, TRAIL_SNAPSHOT_FRACTION * (t - self._start_s))
            if t - self._last_snapshot_s >= interval - 1e-9 or i == last:
                snapshots.append((t, np.array(self._points)))
                self._last_snapshot_s = t
        return snapshots


def log_trail(
    rec: rr.RecordingStream, entity: str, trail: Trail, t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray
) -> None:
    """Extend a trail and log the snapshots that fall due."""
    for snapshot_t, points in trail.extend(t_s, x_m, y_m):
        rec.set_time(paths.TIMELINE, timestamp=snapshot_t)
        rec.log(entity, rr.LineStrips3D([points]))


def log_truth(
    rec: rr.RecordingStream,
    styles: Styles,
    trail: Trail,
    t_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    theta_rad: np.ndarray,
) -> None:
    """The true pose (arrow and heading series) and its trail."""
    styles.apply(rec, paths.TRUTH_POSE, paths.HEADING_TRUTH, paths.TRUTH_TRAJECTORY)
    rec.send_columns(
        paths.TRUTH_POSE,
        indexes=[_times(t_s)],
        columns=rr.Arrows3D.columns(
            origins=_xyz(x_m, y_m),
            vectors=_xyz(ARROW_LENGTH_M * np.cos(theta_rad), ARROW_LENGTH_M * np.sin(theta_rad)),
        ),
    )
    rec.send_columns(paths.HEADING_TRUTH, indexes=[_times(t_s)], columns=rr.Scalars.columns(scalars=theta_rad))
    log_trail(rec, paths.TRUTH_TRAJECTORY, trail, t_s, x_m, y_m)


def log_mocap(
    rec: rr.RecordingStream,
    styles: Styles,
    trail: Trail,
    t_s: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    theta_rad: np.ndarray,
) -> None:
    """Mocap samples (points and heading series) and their trail."""
    styles.apply(rec, paths.MOCAP_POSE, paths.HEADING_MOCAP, paths.MOCAP_TRAIL)
    rec.send_columns(paths.MOCAP_POSE, indexes=[_times(t_s)], columns=rr.Points3D.columns(positions=_xyz(x_m, y_m)))
    rec.send_columns(paths.HEADING_MOCAP, indexes=[_times(t_s)], columns=rr.Scalars.columns(scalars=theta_rad))
    log_trail(rec, paths.MOCAP_TRAIL, trail, t_s, x_m, y_m)


def log_dead_reckoning(rec: rr.RecordingStream, styles: Styles, t_s: np.ndarray, pose: np.ndarray) -> None:
    """Dead-reckoning poses as points ((n, 3) x, y, θ)."""
    styles.apply(rec, paths.DEAD_RECKONING_POSE)
    rec.send_columns(
        paths.DEAD_RECKONING_POSE,
        indexes=[_times(t_s)],
        columns=rr.Points3D.columns(positions=_xyz(pose[:, 0], pose[:, 1])),
    )


def log_whole_trails(
    rec: rr.RecordingStream, estimate_xy: np.ndarray | None, dead_reckoning_xy: np.ndarray | None, truth: np.ndarray
) -> None:
    """The whole-run trails, static, drawn once the run is over ((n, 2) or (n, 3) points)."""
    if estimate_xy is not None:
        xyz = np.column_stack([estimate_xy, np.zeros(len(estimate_xy))])
        rec.log(paths.ESTIMATE_TRAIL, rr.LineStrips3D([xyz], colors=[ESTIMATE.color]), static=True)
    if dead_reckoning_xy is not None:
        xyz = np.column_stack([dead_reckoning_xy, np.zeros(len(dead_reckoning_xy))])
        rec.log(paths.DEAD_RECKONING_TRAIL, rr.LineStrips3D([xyz], colors=[DEAD_RECKONING.color]), static=True)
    if len(truth) > 1:
        rec.log(paths.TRUTH_WHOLE_RUN, rr.LineStrips3D([truth], colors=[(*TRUTH.color, 160)]), static=True)


__all__ = [
    "ARROW_LENGTH_M",
    "Trail",
    "log_dead_reckoning",
    "log_mocap",
    "log_trail",
    "log_truth",
    "log_whole_trails",
]

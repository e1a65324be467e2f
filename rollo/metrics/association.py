"""Trajectories associated in time and aligned (pure, arrays).

Association is by interpolation: the reference is interpolated (headings unwrapped) at the
estimate's stamps that fall inside it, never across a reference gap longer than ``max_gap_s``;
no nearest-neighbour search, so it is linear in the lengths (two sorted arrays).
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np

from rollo.errors import RolloError
from rollo.numerics.angles import wrap_angle
from rollo.numerics.trajectory import Trajectory


class Alignment(StrEnum):
    """How an estimate is moved onto its reference before its errors are taken."""

    NONE = "none"
    ORIGIN = "origin"  #: its first pose onto the reference's first pose
    SE2 = "se2"  #: the rotation and translation with the least squared position error


ALIGNMENTS = tuple(Alignment)


class MetricsError(RolloError):
    """The trajectories cannot be compared (no overlap, too few poses, bad options)."""


def interpolate(reference: Trajectory, t_s: np.ndarray) -> np.ndarray:
    """Reference poses at ``t_s`` (inside its span), heading interpolated on the unwrapped angle."""
    unwrapped = np.unwrap(reference.theta)
    interpolated: np.ndarray = np.column_stack(
        [
            np.interp(t_s, reference.t_s, reference.xy[:, 0]),
            np.interp(t_s, reference.t_s, reference.xy[:, 1]),
            wrap_angle(np.interp(t_s, reference.t_s, unwrapped)),
        ]
    )
    return interpolated


def associate(
    estimate: Trajectory, reference: Trajectory, max_gap_s: float = 0.5, offset_s: float = 0.0
) -> tuple[np.ndarray, Trajectory, Trajectory]:
    """(indices into ``estimate``, the estimate there, the reference interpolated there).
    ``offset_s`` is added to the estimate's stamps first."""
    if len(reference) < 2:
        raise MetricsError("the reference has fewer than 2 poses")
    t = estimate.t_s + offset_s
    inside = (t >= reference.t_s[0]) & (t <= reference.t_s[-1])
    after = np.clip(np.searchsorted(reference.t_s, t, side="left"), 1, len(reference) - 1)
    gap = reference.t_s[after] - reference.t_s[after - 1]
    exact = reference.t_s[np.clip(np.searchsorted(reference.t_s, t), 0, len(reference) - 1)] == t
    inside &= (gap <= max_gap_s) | exact
    index = np.flatnonzero(inside)
    if not len(index):
        raise MetricsError("the estimate and the reference do not overlap in time")
    est = estimate.select(inside)
    ref_poses = interpolate(reference, t[inside])
    return index, est, Trajectory(est.t_s.copy(), ref_poses)


def moved(trajectory: Trajectory, angle: float, translation: np.ndarray) -> Trajectory:
    """``trajectory`` rotated by ``angle`` (rad) about the origin, then shifted by ``translation``
    (m): what :func:`align` does with the transform it found."""
    c, s = math.cos(angle), math.sin(angle)
    rotation = np.array([[c, -s], [s, c]])
    pose = np.column_stack([trajectory.xy @ rotation.T + translation, wrap_angle(trajectory.theta + angle)])
    return Trajectory(trajectory.t_s, pose, trajectory.covariance)


def align(estimate: Trajectory, reference: Trajectory, mode: Alignment | str) -> tuple[Trajectory, float, np.ndarray]:
    """The estimate moved onto the reference (same length, associated): ``none``; ``origin``
    (its first pose onto the reference's first pose); ``se2`` (the rotation and translation with
    the least squared position error, Umeyama in the plane, no scale). Returns the moved
    trajectory, the rotation (rad) and the translation (m)."""
    if mode not in ALIGNMENTS:
        raise MetricsError(f"alignment must be one of {', '.join(ALIGNMENTS)}, not {mode!r}")
    if mode == "none":
        return estimate, 0.0, np.zeros(2)
    if mode == "origin":
        angle = float(reference.theta[0] - estimate.theta[0])
        c, s = math.cos(angle), math.sin(angle)
        translation = reference.xy[0] - np.array([[c, -s], [s, c]]) @ estimate.xy[0]
        return moved(estimate, angle, translation), angle, translation
    if len(estimate) < 2:
        raise MetricsError("se2 alignment needs at least 2 poses")
    mean_e, mean_r = estimate.xy.mean(axis=0), reference.xy.mean(axis=0)
    e, r = estimate.xy - mean_e, reference.xy - mean_r
    angle = math.atan2(float(np.sum(e[:, 0] * r[:, 1] - e[:, 1] * r[:, 0])), float(np.sum(e * r)))
    c, s = math.cos(angle), math.sin(angle)
    translation = mean_r - np.array([[c, -s], [s, c]]) @ mean_e
    return moved(estimate, angle, translation), angle, translation


__all__ = ["ALIGNMENTS", "Alignment", "MetricsError", "align", "associate", "interpolate", "moved"]

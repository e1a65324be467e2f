"""The one pose series of rollo: planar poses (x, y, θ) at their stamps, each with its
covariance when the series says how good its poses are.

Every part passes it: the formats' measurements and truths, the filter's estimate and the
smoother's, the simulator's truth and mocap, the metrics' inputs, what is recorded and exported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rollo.numerics.timeseries import last_per_stamp


@dataclass(frozen=True, slots=True)
class Trajectory:
    """Poses with their stamps (s): ``pose`` is (n, 3), columns x (m), y (m), θ (rad);
    ``covariance`` (n, 3, 3) when each pose says how good it is (a filter's estimate, a ROS pose
    with covariance)."""

    t_s: np.ndarray
    pose: np.ndarray
    covariance: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.t_s)

    @staticmethod
    def empty() -> Trajectory:
        return Trajectory(np.zeros(0), np.zeros((0, 3)))

    @staticmethod
    def of(t_s: np.ndarray, pose: np.ndarray, covariance: np.ndarray | None = None) -> Trajectory:
        """Sorted by time, of poses with the same stamp the last one (what metrics compare)."""
        t = np.asarray(t_s, dtype=np.float64)
        keep = last_per_stamp(t)
        cov = None if covariance is None else np.asarray(covariance)[keep]
        return Trajectory(t[keep], np.asarray(pose, dtype=np.float64)[keep], cov)

    @staticmethod
    def concatenate(parts: Sequence[Trajectory]) -> Trajectory:
        """One after another; with covariance when every part has one."""
        if not parts:
            return Trajectory.empty()
        covariances = [p.covariance for p in parts]
        covariance = None
        if all(c is not None for c in covariances):
            covariance = np.concatenate([c for c in covariances if c is not None])
        return Trajectory(np.concatenate([p.t_s for p in parts]), np.concatenate([p.pose for p in parts]), covariance)

    @property
    def xy(self) -> np.ndarray:
        """(n, 2) positions (m)."""
        xy: np.ndarray = self.pose[:, :2]
        return xy

    @property
    def theta(self) -> np.ndarray:
        """(n,) headings (rad)."""
        theta: np.ndarray = self.pose[:, 2]
        return theta

    @property
    def covariances(self) -> np.ndarray:
        """(n, 3, 3) the covariances, for a series that has them (a ValueError otherwise)."""
        if self.covariance is None:
            raise ValueError("the poses have no covariance")
        return self.covariance

    def select(self, mask: np.ndarray | slice) -> Trajectory:
        """The poses at ``mask`` (booleans, indices or a slice), covariances with them."""
        return Trajectory(self.t_s[mask], self.pose[mask], None if self.covariance is None else self.covariance[mask])

    def shifted(self, offset_s: float) -> Trajectory:
        """The same poses, ``offset_s`` later."""
        return Trajectory(self.t_s + offset_s, self.pose, self.covariance)

    def path_length_m(self) -> float:
        return float(np.hypot(*np.diff(self.xy, axis=0).T).sum()) if len(self) > 1 else 0.0


__all__ = ["Trajectory"]

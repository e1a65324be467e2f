"""Planar-pose covariances (x, y, θ) packed as their upper triangles: the layout of the compiled
filter's output and of the covariance column in a recording."""

from __future__ import annotations

import numpy as np


def covariance_upper(covariance: np.ndarray) -> np.ndarray:
    """(n, 6) upper triangles xx, xy, xt, yy, yt, tt of (n, 3, 3) covariances."""
    return np.ascontiguousarray(covariance[:, [0, 0, 0, 1, 1, 2], [0, 1, 2, 1, 2, 2]])


def covariance_from_upper(upper: np.ndarray) -> np.ndarray:
    """(n, 3, 3) symmetric covariances from (n, 6) upper triangles (as :func:`covariance_upper`)."""
    full: np.ndarray = upper[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3)
    return full

"""Angles: one wrapping rule for the whole package."""

from __future__ import annotations

import numpy as np


def wrap_angle(theta_rad: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (−π, π] (arrays, or a float as a 0-d array)."""
    wrapped = np.remainder(np.asarray(theta_rad, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)

"""Angles: one wrapping rule for the whole package, to (−π, π]: :func:`wrap_angle` on arrays,
:func:`wrap_angle_scalar` on one float (for compiled loops, where numpy calls cost)."""

from __future__ import annotations

import math

import numpy as np


def wrap_angle(theta_rad: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to (−π, π] (arrays, or a float as a 0-d array)."""
    wrapped = np.remainder(np.asarray(theta_rad, dtype=np.float64) + np.pi, 2.0 * np.pi) - np.pi
    return np.where(wrapped == -np.pi, np.pi, wrapped)


_TAU = 2.0 * math.pi


def wrap_angle_scalar(theta_rad: float) -> float:
    """One angle wrapped to (−π, π], as :func:`wrap_angle` (numba compiles it inside kernels)."""
    wrapped = theta_rad - _TAU * math.floor((theta_rad + math.pi) / _TAU)
    return math.pi if wrapped == -math.pi else wrapped

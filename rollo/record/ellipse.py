"""Covariance ellipses: k-sigma polygons of 2×2 position blocks (pure, vectorised)."""

from __future__ import annotations

import numpy as np

DEFAULT_K_SIGMA = 2.0
DEFAULT_POINTS = 36


def ellipse_polygons(
    centres: np.ndarray, covariances: np.ndarray, k_sigma: float = DEFAULT_K_SIGMA, points: int = DEFAULT_POINTS
) -> np.ndarray:
    """Closed k-sigma polygons (n, points + 1, 2) around ``centres`` (n, 2) for the 2×2 blocks
    ``covariances`` (n, 2, 2), from their eigen-decomposition (closed form for 2×2):
    x = c + k·(√λ₁·cos t·v₁ + √λ₂·sin t·v₂), v₁ = (cos φ, sin φ), φ = ½·atan2(2b, a − c)."""
    a = covariances[:, 0, 0]
    b = 0.5 * (covariances[:, 0, 1] + covariances[:, 1, 0])
    c = covariances[:, 1, 1]
    mean = 0.5 * (a + c)
    spread = np.hypot(0.5 * (a - c), b)
    r1 = k_sigma * np.sqrt(np.clip(mean + spread, 0.0, None))[:, None]
    r2 = k_sigma * np.sqrt(np.clip(mean - spread, 0.0, None))[:, None]
    phi = 0.5 * np.arctan2(2.0 * b, a - c)
    cos_p, sin_p = np.cos(phi)[:, None], np.sin(phi)[:, None]
    angle = np.linspace(0.0, 2.0 * np.pi, points + 1)
    cos_t, sin_t = np.cos(angle)[None, :], np.sin(angle)[None, :]
    u, v = r1 * cos_t, r2 * sin_t
    polygons = np.empty((len(a), points + 1, 2))
    polygons[:, :, 0] = centres[:, 0:1] + u * cos_p - v * sin_p
    polygons[:, :, 1] = centres[:, 1:2] + u * sin_p + v * cos_p
    return polygons


def clipped(centres: np.ndarray, polygons: np.ndarray, largest_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Polygons shrunk about their centres so that none reaches farther than ``largest_m``, and
    the factor each was drawn at (1: whole; below 1: its true size is that many times larger)."""
    reach = np.max(np.hypot(*(polygons - centres[:, None, :]).transpose(2, 0, 1)), axis=1)
    scale = np.minimum(1.0, largest_m / np.maximum(reach, 1e-300))
    shrunk = centres[:, None, :] + (polygons - centres[:, None, :]) * scale[:, None, None]
    return shrunk, scale

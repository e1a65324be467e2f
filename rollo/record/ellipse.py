"""Covariance ellipses: k-sigma polygons of 2×2 position blocks (pure, vectorised)."""

from __future__ import annotations

import numpy as np

DEFAULT_K_SIGMA = 2.0
DEFAULT_POINTS = 36


def ellipse_polygons(
    centres: np.ndarray, covariances: np.ndarray, k_sigma: float = DEFAULT_K_SIGMA, points: int = DEFAULT_POINTS
) -> np.ndarray:
    """Closed k-sigma polygons (n, points + 1, 2) around ``centres`` (n, 2) for the 2×2 blocks
    ``covariances`` (n, 2, 2), from their eigen-decomposition: x = c + k·V·√Λ·(cos t, sin t)."""
    values, vectors = np.linalg.eigh(0.5 * (covariances + np.swapaxes(covariances, -1, -2)))
    radii = k_sigma * np.sqrt(np.clip(values, 0.0, None))  # (n, 2)
    angle = np.linspace(0.0, 2.0 * np.pi, points + 1)
    circle = np.stack([np.cos(angle), np.sin(angle)], axis=0)  # (2, m)
    scaled = radii[:, :, None] * circle[None, :, :]  # (n, 2, m)
    polygons: np.ndarray = centres[:, None, :] + np.einsum("nij,njm->nmi", vectors, scaled)
    return polygons

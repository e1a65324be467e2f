"""Filter consistency: NEES of the estimate against the truth, NIS of the innovations, and their
χ² bands (per sample, and for the average of N samples), pure."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rollo.angles import wrap_angle

BAND_PROBABILITY = 0.95


def _lower_gamma_regularized(a: float, x: float) -> float:
    """P(a, x), the regularized lower incomplete gamma function (series, or continued fraction)."""
    if x <= 0.0:
        return 0.0
    log_prefix = a * math.log(x) - x - math.lgamma(a)
    if x < a + 1.0:
        term = total = 1.0 / a
        n = a
        for _ in range(10_000):
            n += 1.0
            term *= x / n
            total += term
            if abs(term) < abs(total) * 1e-15:
                break
        return total * math.exp(log_prefix)
    # Lentz's continued fraction for Q(a, x)
    b = x + 1.0 - a
    c = 1.0 / 1e-300
    d = 1.0 / b
    h = d
    for i in range(1, 10_000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = 1e-300 if abs(d) < 1e-300 else d
        c = b + an / c
        c = 1e-300 if abs(c) < 1e-300 else c
        d = 1.0 / d
        step = d * c
        h *= step
        if abs(step - 1.0) < 1e-15:
            break
    return 1.0 - math.exp(log_prefix) * h


def chi2_cdf(x: float, dof: float) -> float:
    return _lower_gamma_regularized(dof / 2.0, x / 2.0)


def chi2_quantile(probability: float, dof: float) -> float:
    """x with CDF(x) = probability, by bisection (to 1e-12 relative)."""
    low, high = 0.0, max(1.0, dof)
    while chi2_cdf(high, dof) < probability:
        high *= 2.0
    for _ in range(300):
        mid = 0.5 * (low + high)
        if chi2_cdf(mid, dof) < probability:
            low = mid
        else:
            high = mid
        if high - low <= 1e-12 * high:
            break
    return 0.5 * (low + high)


def band(dof: int, samples: int = 1, probability: float = BAND_PROBABILITY) -> tuple[float, float]:
    """The two-sided χ² band of one sample (``samples=1``) or of the mean of ``samples`` samples."""
    tail = (1.0 - probability) / 2.0
    total = dof * samples
    return chi2_quantile(tail, total) / samples, chi2_quantile(1.0 - tail, total) / samples


def nees(estimate: np.ndarray, covariance: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """eᵀP⁻¹e per row for (n, 3) poses and (n, 3, 3) covariances, heading error wrapped."""
    error = np.asarray(estimate, dtype=np.float64) - np.asarray(truth, dtype=np.float64)
    error[:, 2] = wrap_angle(error[:, 2])
    solved = np.linalg.solve(covariance, error[:, :, None])[:, :, 0]
    values: np.ndarray = np.einsum("ni,ni->n", error, solved)
    return values


@dataclass(frozen=True, slots=True)
class Consistency:
    """A NEES or NIS series summarised against its bands."""

    mean: float
    inside_fraction: float  # samples inside the per-sample band
    sample_band: tuple[float, float]
    mean_band: tuple[float, float]  # band of the mean of this many samples
    n: int

    @staticmethod
    def of(values: np.ndarray, dof: int = 3) -> Consistency:
        v = np.asarray(values, dtype=np.float64)
        v = v[np.isfinite(v)]
        if not len(v):
            nan = float("nan")
            return Consistency(nan, nan, (nan, nan), (nan, nan), 0)
        low, high = band(dof)
        return Consistency(
            float(v.mean()), float(np.mean((v >= low) & (v <= high))), (low, high), band(dof, len(v)), len(v)
        )

    @property
    def mean_inside(self) -> bool:
        return self.mean_band[0] <= self.mean <= self.mean_band[1]


__all__ = ["BAND_PROBABILITY", "Consistency", "band", "chi2_cdf", "chi2_quantile", "nees"]

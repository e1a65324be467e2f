"""Filter consistency: NEES of the estimate against the truth, NIS of the innovations, and their
χ² bands (per sample, and for the average of N samples), pure."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollo.numerics.angles import wrap_angle
from rollo.numerics.chi2 import chi2_cdf, chi2_quantile

BAND_PROBABILITY = 0.95
#: A series is far out of its band (the filter mistuned) when less than this share of its
#: samples is inside the per-sample band, or its mean is this factor off the expected (the dof).
MISTUNED_INSIDE_FRACTION = 0.5
MISTUNED_MEAN_FACTOR = 10.0


def band(dof: int, samples: int = 1, probability: float = BAND_PROBABILITY) -> tuple[float, float]:
    """The two-sided χ² band of one sample (``samples=1``) or of the mean of ``samples`` samples."""
    tail = (1.0 - probability) / 2.0
    total = dof * samples
    return chi2_quantile(tail, total) / samples, chi2_quantile(1.0 - tail, total) / samples


def nees(estimate: np.ndarray, covariance: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """eᵀP⁻¹e per row for (n, 3) poses and (n, 3, 3) symmetric covariances, heading error
    wrapped. By cofactors, columnar: a batched LAPACK solve took 20× as long on a tuning grid."""
    error = np.asarray(estimate, dtype=np.float64) - np.asarray(truth, dtype=np.float64)
    error[:, 2] = wrap_angle(error[:, 2])
    p = np.asarray(covariance, dtype=np.float64)
    a, b, c = p[:, 0, 0], p[:, 0, 1], p[:, 0, 2]
    d, e, f = p[:, 1, 1], p[:, 1, 2], p[:, 2, 2]
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    x, y, t = error[:, 0], error[:, 1], error[:, 2]
    quadratic = c00 * x * x + c11 * y * y + c22 * t * t + 2.0 * (c01 * x * y + c02 * x * t + c12 * y * t)
    values: np.ndarray = quadratic / det
    return values


@dataclass(frozen=True, slots=True)
class Consistency:
    """A NEES or NIS series summarised against its bands."""

    mean: float
    inside_fraction: float  # samples inside the per-sample band
    sample_band: tuple[float, float]
    mean_band: tuple[float, float]  # band of the mean of this many samples
    n: int
    dof: int = 3

    @staticmethod
    def of(values: np.ndarray, dof: int = 3) -> Consistency:
        v = np.asarray(values, dtype=np.float64)
        v = v[np.isfinite(v)]
        if not len(v):
            nan = float("nan")
            return Consistency(nan, nan, (nan, nan), (nan, nan), 0, dof)
        low, high = band(dof)
        inside = float(np.mean((v >= low) & (v <= high)))
        return Consistency(float(v.mean()), inside, (low, high), band(dof, len(v)), len(v), dof)

    @property
    def mean_inside(self) -> bool:
        return self.mean_band[0] <= self.mean <= self.mean_band[1]

    @property
    def mistuned(self) -> bool:
        """Far out of its band: less than half the samples inside it, or the mean 10× off."""
        if not self.n:
            return False
        off = not (self.dof / MISTUNED_MEAN_FACTOR <= self.mean <= self.dof * MISTUNED_MEAN_FACTOR)
        return self.inside_fraction < MISTUNED_INSIDE_FRACTION or off

    def summary(self, label: str) -> str:
        """``NIS mean 0.00, 0.0 % inside its 95 % band``."""
        return f"{label} mean {self.mean:.2f}, {self.inside_fraction * 100:.1f} % inside its 95 % band"


def tuning_advice(run: str, series: dict[str, Consistency | None], *, truth_is_fused: bool = False) -> str | None:
    """One line naming the fix when a NEES or NIS series is far out of its band (None when none
    is): calibrate on the run (``run``: the recording to name), then replay with the fit. Against
    a truth that is the stream the filter fused (``truth_is_fused``), the NEES measures its lag,
    not its consistency: only the NIS is judged."""
    judged = {label: c for label, c in series.items() if not (truth_is_fused and label == "NEES")}
    off = [c.summary(label) for label, c in judged.items() if c is not None and c.mistuned]
    if not off:
        return None
    return (
        f"the filter is mistuned ({'; '.join(off)}): fit its noise with"
        f" `rollo calibrate {run} -o params.toml`, then run with `--params params.toml`"
    )


__all__ = [
    "BAND_PROBABILITY",
    "MISTUNED_INSIDE_FRACTION",
    "MISTUNED_MEAN_FACTOR",
    "Consistency",
    "band",
    "chi2_cdf",
    "chi2_quantile",
    "nees",
    "tuning_advice",
]

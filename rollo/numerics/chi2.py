"""The χ² distribution: CDF and quantiles for any degrees of freedom, without SciPy (pure)."""

from __future__ import annotations

import functools
import math

#: The 2.5 % and 97.5 % quantiles of χ²(3): the 95 % band of a 3-DOF NIS or NEES.
CHI2_3DOF_2P5 = 0.2157952826238981
CHI2_3DOF_97P5 = 9.348403604496148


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


@functools.lru_cache(maxsize=4096)
def chi2_quantile(probability: float, dof: float) -> float:
    """x with CDF(x) = probability, by bisection (to 1e-12 relative); remembered, as a tuning run
    asks for the same bands hundreds of times (13 s of 37 in ``rollo calibrate`` before)."""
    if not 0.0 < probability < 1.0:
        raise ValueError(f"a χ² quantile needs a probability in (0, 1), got {probability:g}")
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


__all__ = ["chi2_cdf", "chi2_quantile"]

"""The χ² innovation gate: a probability in, a NIS threshold out (DOF-aware, no SciPy needed)."""

from __future__ import annotations

import math

DEFAULT_GATE_PROBABILITY = 0.999


def chi2_cdf(x: float, dof: int) -> float:
    """χ² CDF for 1, 2 or 3 degrees of freedom (closed forms through erf)."""
    if x <= 0.0:
        return 0.0
    if dof == 1:
        return math.erf(math.sqrt(x / 2.0))
    if dof == 2:
        return 1.0 - math.exp(-x / 2.0)
    if dof == 3:
        return math.erf(math.sqrt(x / 2.0)) - math.sqrt(2.0 * x / math.pi) * math.exp(-x / 2.0)
    raise ValueError(f"chi2_cdf supports 1 to 3 degrees of freedom, not {dof}")


def chi2_quantile(probability: float, dof: int) -> float:
    """The x with CDF(x) = probability (bisection to 1e-12)."""
    if not 0.0 < probability < 1.0:
        raise ValueError(f"gate probability must be in (0, 1), got {probability:g}")
    low, high = 0.0, 1.0
    while chi2_cdf(high, dof) < probability:
        high *= 2.0
    for _ in range(200):
        mid = 0.5 * (low + high)
        if chi2_cdf(mid, dof) < probability:
            low = mid
        else:
            high = mid
        if high - low < 1e-12:
            break
    return 0.5 * (low + high)

"""The χ² innovation gate: a probability in, a NIS threshold out (DOF-aware, no SciPy needed)."""

from __future__ import annotations

from rollo.numerics.chi2 import chi2_cdf, chi2_quantile

DEFAULT_GATE_PROBABILITY = 0.999


__all__ = ["DEFAULT_GATE_PROBABILITY", "chi2_cdf", "chi2_quantile"]

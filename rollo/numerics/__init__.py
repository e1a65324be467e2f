"""Numerics every layer shares, pure: angle wrapping (``angles``), the χ² distribution
(``chi2``), packed planar covariances (``covariance``), the one pose series (``trajectory``)
and wheel speeds with their stamps (``timeseries``)."""

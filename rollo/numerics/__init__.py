"""Numerics every layer shares, pure: angle wrapping (``angles``), the χ² distribution
(``chi2``), packed planar covariances (``covariance``) and the time-stamped streams
(``timeseries``)."""

"""The seed model of the original EKF, as pure functions on numpy arrays.

State (x m, y m, θ rad). Control from wheel speeds over dt: S_L = dt·ω_L·r, S_R = dt·ω_R·r,
ΔS = (S_L + S_R)/2, Δθ = (S_L − S_R)/L (a faster left wheel turns clockwise). Prediction
x += ΔS·cos(θ − Δθ/2), y += ΔS·sin(θ − Δθ/2), θ −= Δθ, with Jacobian I plus
F[0,2] = −ΔS·sin(θ − Δθ/2), F[1,2] = ΔS·cos(θ − Δθ/2). Measurement z = (x, y, θ), H = I,
Q = q²·I, R = r²·I.

``wrap=True`` (rollo's default) wraps angles in the state and the innovation; ``wrap=False`` is
the original, which never wrapped (a ±π crossing made θ jump). ``joseph=True`` uses the Joseph
form of the covariance update, which stays symmetric and positive definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollo.numerics.angles import wrap_angle

#: The largest noise std an input may give (m, rad, per axis): a kilometre, or a thousand
#: radians, is no robot's; past it the filter's covariances lose every digit (1e300 gives NaN).
MAX_NOISE_STD = 1e3


def usable_std(value: float) -> bool:
    """A noise std a user may give: positive, finite, at most :data:`MAX_NOISE_STD`."""
    return 0.0 < value <= MAX_NOISE_STD


#: The noise std of a filter nothing was fitted for, on every axis (the original's q = r = 0.1).
DEFAULT_NOISE_STD = 0.1


@dataclass(frozen=True, slots=True)
class Noise:
    """Process and measurement noise std per axis (x, y, θ): Q = diag(q²), R = diag(r²)."""

    q: tuple[float, float, float] = (DEFAULT_NOISE_STD,) * 3
    r: tuple[float, float, float] = (DEFAULT_NOISE_STD,) * 3

    @classmethod
    def uniform(cls, q: float, r: float) -> Noise:
        return cls((q, q, q), (r, r, r))

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 - the filter's own name
        return np.diag(np.square(self.q))

    @property
    def R(self) -> np.ndarray:  # noqa: N802
        return np.diag(np.square(self.r))


def predict(
    x: np.ndarray, P: np.ndarray, ds_m: float, dtheta_rad: float, Q: np.ndarray, *, wrap: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """One prediction step (the original's FSTATE and Jacobian)."""
    heading = x[2] - dtheta_rad / 2.0
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    x_new = np.array([x[0] + ds_m * cos_h, x[1] + ds_m * sin_h, x[2] - dtheta_rad])
    if wrap:
        x_new[2] = float(wrap_angle(x_new[2]))
    F = np.eye(3)
    F[0, 2] = -ds_m * sin_h
    F[1, 2] = ds_m * cos_h
    return x_new, F @ P @ F.T + Q


@dataclass(frozen=True, slots=True)
class Update:
    x: np.ndarray
    P: np.ndarray
    innovation: np.ndarray
    nis: float


def update(
    x: np.ndarray, P: np.ndarray, z: np.ndarray, R: np.ndarray, *, wrap: bool = True, joseph: bool = True
) -> Update:
    """Measurement update with H = I."""
    innovation = z - x
    if wrap:
        innovation[2] = float(wrap_angle(innovation[2]))
    S = P + R
    S_inv = np.linalg.inv(S)
    K = P @ S_inv
    x_new = x + K @ innovation
    if wrap:
        x_new[2] = float(wrap_angle(x_new[2]))
    identity_minus_k = np.eye(3) - K
    if joseph:
        P_new = identity_minus_k @ P @ identity_minus_k.T + K @ R @ K.T
        P_new = 0.5 * (P_new + P_new.T)  # symmetric to the last bit
    else:
        P_new = identity_minus_k @ P
    return Update(x_new, P_new, innovation, float(innovation @ S_inv @ innovation))


def steady_state_variance(q: float, r: float) -> float:
    """Posterior variance p of the scalar random walk with H = 1: p = (p + q²)·r²/(p + q² + r²).

    The seed filter's axes are all but decoupled (F ≈ I), so P∞ ≈ p·I. Used for ``--init logged``:
    the logged runs start mid-stream, long after P0 = I was forgotten.
    """
    q2, r2 = q * q, r * r
    return float((-q2 + np.sqrt(q2 * q2 + 4.0 * q2 * r2)) / 2.0)

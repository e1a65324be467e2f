"""Whole-segment propagation of the seed model in closed form (pure, vectorised).

Between two measurements the filter only predicts. Each step's Jacobian is F_i = I + u_i·e₃ᵀ
with u_i = (−ΔS_i·sin h_i, ΔS_i·cos h_i, 0) and h_i = θ_{i−1} − Δθ_i/2. Since e₃ᵀ·u_j = 0, these
matrices commute and multiply by adding their columns: F_n···F_{i+1} = I + U_i·e₃ᵀ with the
suffix sum U_i = Σ_{j>i} u_j. So over a segment of n steps

    P_n = Φ P_0 Φᵀ + Σ_i w_i (Q + U_i (e₃ᵀQ) + (Q e₃) U_iᵀ + Q₃₃ U_i U_iᵀ),   Φ = I + U_0 e₃ᵀ,

with w_i = 1 per step (``q_mode="step"``, the original) or w_i = dt_i (``"time"``, Q per second).
Everything is a cumulative sum: the Python loop runs once per measurement, not once per step.
The result equals the step-by-step recursion to rounding.
"""

from __future__ import annotations

import numpy as np

from rollo.filter.types import QMode
from rollo.robot.kinematics import control


def propagate(
    x0: np.ndarray,
    P0: np.ndarray,
    dt_s: np.ndarray,
    left_rad_s: np.ndarray,
    right_rad_s: np.ndarray,
    Q: np.ndarray,
    *,
    q_mode: QMode = QMode.STEP,
    q_drive: float = 0.0,
    q_turn: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """State and covariance after the steps (dt_i, ω_L,i, ω_R,i), θ not wrapped. ``q_drive`` and
    ``q_turn`` add diag(q_drive²|ΔS_i|, q_drive²|ΔS_i|, q_turn²|Δθ_i|) to each step's Q."""
    if len(dt_s) == 0:
        return x0.copy(), P0.copy()
    ds, dtheta = control(dt_s, left_rad_s, right_rad_s)
    theta = x0[2] - np.cumsum(dtheta)
    heading = theta + dtheta / 2.0  # θ_{i−1} − Δθ_i/2
    cos_h, sin_h = np.cos(heading), np.sin(heading)
    x = np.array([x0[0] + np.sum(ds * cos_h), x0[1] + np.sum(ds * sin_h), theta[-1]])
    u = np.column_stack([-ds * sin_h, ds * cos_h])  # (n, 2): the xy part of u_i
    # suffix sums U_i = Σ_{j>i} u_j for i = 0..n−1 (U_{n} = 0 is the last step's own term)
    total = u.sum(axis=0)
    suffix = total - np.cumsum(u, axis=0)  # U_i for i = 1..n (after step i)
    weights = np.ones(len(dt_s)) if q_mode == QMode.STEP else np.asarray(dt_s, dtype=np.float64)
    phi = np.eye(3)
    phi[0:2, 2] = total
    P = phi @ P0 @ phi.T
    w_sum = weights.sum()
    wu = weights @ suffix  # Σ w_i U_i (2,)
    wuu = np.einsum("i,ij,ik->jk", weights, suffix, suffix)  # Σ w_i U_i U_iᵀ (2, 2)
    q_col = Q[:, 2]  # Q e₃
    q_row = Q[2, :]  # e₃ᵀ Q
    wu3 = np.array([wu[0], wu[1], 0.0])
    P = P + w_sum * Q + np.outer(wu3, q_row) + np.outer(q_col, wu3)
    P[0:2, 0:2] += Q[2, 2] * wuu
    if q_drive or q_turn:
        turned = q_turn * q_turn * np.abs(dtheta)
        eu = turned @ suffix
        P[0, 0] += q_drive * q_drive * np.abs(ds).sum()
        P[1, 1] += q_drive * q_drive * np.abs(ds).sum()
        P[0:2, 2] += eu
        P[2, 0:2] += eu
        P[2, 2] += turned.sum()
        P[0:2, 0:2] += np.einsum("i,ij,ik->jk", turned, suffix, suffix)
    return x, P


def propagate_steps(
    x0: np.ndarray,
    P0: np.ndarray,
    dt_s: np.ndarray,
    left_rad_s: np.ndarray,
    right_rad_s: np.ndarray,
    Q: np.ndarray,
    *,
    q_mode: QMode = QMode.STEP,
    q_drive: float = 0.0,
    q_turn: float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The same, step by step (the reference the closed form is tested against)."""
    from rollo.filter.model import predict

    x, P = x0.copy(), P0.copy()
    for dt, left, right in zip(dt_s, left_rad_s, right_rad_s, strict=True):
        ds, dtheta = control(dt, left, right)
        step_q = (Q if q_mode == QMode.STEP else Q * dt) + np.diag(
            [q_drive**2 * abs(float(ds)), q_drive**2 * abs(float(ds)), q_turn**2 * abs(float(dtheta))]
        )
        x, P = predict(x, P, float(ds), float(dtheta), step_q, wrap=False)
    return x, P

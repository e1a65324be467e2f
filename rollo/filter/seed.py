"""The original's timing policy (``--timing seed``), replayed on arrays.

The original's filter loop ran at the wheel-speed rate. At loop time t_k + phase (t_k: the
newest wheel-speed stamp; phase: a fixed delay the logs do not record) it used the newest
measurement stamped at or before that moment. An update ran only when both streams had a newer
sample than at the previous update, at the older of the two newest stamps; the other stream was
interpolated linearly between the sample used at the previous update and its newest sample.
The prediction held the wheel speeds for the time since the previous update.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollo.filter.model import Noise, predict, update
from rollo.filter.types import FilterResult, StatusCode
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import control


@dataclass(frozen=True, slots=True)
class SeedInit:
    t_s: float
    x: np.ndarray
    P: np.ndarray


def run_seed(
    odometry: Odometry,
    measurements: Trajectory,
    noise: Noise,
    init: SeedInit,
    loop_phase_s: float,
    *,
    wrap: bool = False,
    joseph: bool = False,
) -> FilterResult:
    """Re-run the original filter from ``init`` (defaults are the original: no wrapping, the
    plain (I − K)P update)."""
    Q, R = noise.Q, noise.R
    x, P = init.x.astype(np.float64).copy(), init.P.astype(np.float64).copy()
    mt, mz = measurements.t_s, measurements.pose
    ot = odometry.t_s
    wheels = np.column_stack([odometry.left_rad_s, odometry.right_rad_s])
    t_prev = init.t_s
    i_prev = int(np.searchsorted(mt, t_prev + loop_phase_s, side="right")) - 1
    k_prev = int(np.searchsorted(ot, t_prev, side="right")) - 1
    rows: list[tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]] = []
    start = int(np.searchsorted(ot, init.t_s, side="right"))
    for k in range(start, len(ot)):
        i_new = int(np.searchsorted(mt, ot[k] + loop_phase_s, side="right")) - 1
        if i_new < 0 or i_new <= i_prev:
            continue  # no newer measurement: no update
        s_new = mt[i_new]
        if s_new >= ot[k]:
            t_update = float(ot[k])
            if i_prev >= 0 and mt[i_new] > mt[i_prev]:
                a = (t_update - mt[i_prev]) / (mt[i_new] - mt[i_prev])
                z = mz[i_prev] + a * (mz[i_new] - mz[i_prev])
            else:
                z = mz[i_new].copy()
            w = wheels[k]
        else:
            t_update = float(s_new)
            z = mz[i_new].copy()
            if k_prev >= 0 and ot[k] > ot[k_prev]:
                a = (t_update - ot[k_prev]) / (ot[k] - ot[k_prev])
                w = wheels[k_prev] + a * (wheels[k] - wheels[k_prev])
            else:
                w = wheels[k]
        ds, dtheta = control(t_update - t_prev, w[0], w[1])
        x, P = predict(x, P, float(ds), float(dtheta), Q, wrap=wrap)
        result = update(x, P, z, R, wrap=wrap, joseph=joseph)
        x, P = result.x, result.P
        rows.append((t_update, x, P, z, result.innovation, result.nis))
        t_prev, i_prev, k_prev = t_update, i_new, k
    n = len(rows)
    estimate = Trajectory(
        np.array([r[0] for r in rows]),
        np.array([r[1] for r in rows]).reshape(n, 3),
        np.array([r[2] for r in rows]).reshape(n, 3, 3),
    )
    return FilterResult(
        estimate,
        z=np.array([r[3] for r in rows]).reshape(n, 3),
        innovation=np.array([r[4] for r in rows]).reshape(n, 3),
        nis=np.array([r[5] for r in rows]),
        accepted=np.ones(n, dtype=bool),
        status=np.full(n, StatusCode.UPDATE, dtype=np.int8),
    )


def dead_reckoning(odometry: Odometry, x0: np.ndarray, t0_s: float) -> Trajectory:
    """The filter's dead-reckoning pose: the same control, no correction, from (t0, x0).

    Vectorised: θ is a cumulative sum, and each step's displacement uses its mid-step heading.
    Poses at the odometry stamps after t0, θ not wrapped (as the original).
    """
    keep = odometry.t_s > t0_s
    t = odometry.t_s[keep]
    dt = np.diff(np.concatenate([[t0_s], t]))
    return Trajectory(t, _integrate(x0, dt, odometry.left_rad_s[keep], odometry.right_rad_s[keep]))


def _integrate(x0: np.ndarray, dt_s: np.ndarray, left_rad_s: np.ndarray, right_rad_s: np.ndarray) -> np.ndarray:
    """Poses after each step of the seed model's prediction (θ a cumulative sum, each step along
    its mid-step heading), θ not wrapped."""
    ds, dtheta = control(dt_s, left_rad_s, right_rad_s)
    poses = np.empty((len(ds), 3))
    # the columns made in place, in the order of θ = θ0 − ΣΔθ, heading = θ + Δθ/2 (θ before the
    # step minus Δθ/2), x = x0 + Σ ΔS·cos(heading), y likewise: 3 arrays of work, not 12
    theta, heading, step = poses[:, 2], np.cumsum(dtheta), np.empty(len(ds))
    np.subtract(x0[2], heading, out=theta)
    np.divide(dtheta, 2.0, out=heading)
    np.add(theta, heading, out=heading)
    for axis, along in ((0, np.cos), (1, np.sin)):
        along(heading, out=step)
        step *= ds
        np.cumsum(step, out=step)
        np.add(x0[axis], step, out=poses[:, axis])
    return poses


def held_until(odometry: Odometry, t_s: float) -> Odometry:
    """``odometry`` with a sample at ``t_s`` that ends the last one's hold there (for
    :func:`dead_reckoning_held`, which never uses a last sample's speeds)."""
    return Odometry(
        np.append(odometry.t_s, t_s), np.append(odometry.left_rad_s, 0.0), np.append(odometry.right_rad_s, 0.0)
    )


def dead_reckoning_held(odometry: Odometry, x0: np.ndarray, t0_s: float) -> Trajectory:
    """Dead reckoning with wheel speeds held from their stamp to the next (live odometry), from
    (t0, x0), at the odometry stamps after t0 and at the last stamp."""
    t = odometry.t_s
    if not len(t) or t[-1] <= t0_s:
        return Trajectory.empty()
    k0 = max(int(np.searchsorted(t, t0_s, side="right")) - 1, 0)
    stamps = np.concatenate([[t0_s], t[k0 + 1 :]])
    speeds_left = odometry.left_rad_s[k0:]
    speeds_right = odometry.right_rad_s[k0:]
    dt = np.diff(stamps)
    return Trajectory(stamps[1:], _integrate(x0, dt, speeds_left[: len(dt)], speeds_right[: len(dt)]))

"""A fixed-interval Rauch–Tung–Striebel smoother over the ordered filter's run (pure).

The forward pass (:func:`rollo.filter.batch.run_batch_predicted`) keeps each row's filtered
state x, P, its prediction x⁻, P⁻ and the transition Φ = I + T e₃ᵀ from the row before. The
backward pass, from the last row to the first:

    C_k   = P_k Φ_{k+1}ᵀ (P⁻_{k+1})⁻¹
    xˢ_k  = x_k + C_k (xˢ_{k+1} − x⁻_{k+1})          (θ differences wrapped)
    Pˢ_k  = P_k + C_k (Pˢ_{k+1} − P⁻_{k+1}) C_kᵀ

Outages (prediction rows) and gate rejections are part of the chain: the smoother carries the
measurements after an outage back into it. A re-start (the estimate reset to a measurement)
breaks the chain: the rows before it are smoothed from their own end. In scalars, compiled by
numba like the forward kernel: no per-row Python objects.

:func:`smooth_run` is what ``rollo replay --smooth`` runs. Offline, a re-start says more than it
could live: the measurements rejected in a row before it agree with each other and not with the
estimate, so the estimate drifted (an outage longer than Q allowed for), they were not outliers.
So the smoother's own forward pass takes exactly those measurements past the gate, and the chain
holds across the outage: its correction is spread back over the outage by the covariance's
growth, instead of the outage keeping the filter's drift. Lone rejections stay rejected. On
MRCLAM robot 2 (1 Hz mocap, 10 s outages) two outages ended in re-starts: smoothing them so
takes its in-outage RMSE from 25 to 12 mm (``benchmarks/mrclam.py``).
"""

from __future__ import annotations

import functools
from types import SimpleNamespace

import numpy as np

from rollo.filter.batch import Prediction, inverse_sym3, run_batch, run_batch_predicted, warm_up_run
from rollo.filter.jit import compile_in_place
from rollo.filter.types import FilterConfig, FilterEvent, FilterResult, StatusCode
from rollo.numerics.angles import wrap_angle_scalar
from rollo.numerics.covariance import covariance_from_upper, covariance_upper
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory


def _backward(
    xf: np.ndarray,
    pf: np.ndarray,
    xp: np.ndarray,
    pp: np.ndarray,
    tr: np.ndarray,
    restart: np.ndarray,
    wrap: bool,
    xs: np.ndarray,
    ps: np.ndarray,
) -> None:
    """The RTS recursion on upper-triangle covariances (xx, xy, xt, yy, yt, tt)."""
    n = len(xf)
    xs[n - 1, :] = xf[n - 1, :]
    ps[n - 1, :] = pf[n - 1, :]
    for k in range(n - 2, -1, -1):
        if restart[k + 1]:
            xs[k, :] = xf[k, :]
            ps[k, :] = pf[k, :]
            continue
        a, b, c, d, e, f = pf[k, 0], pf[k, 1], pf[k, 2], pf[k, 3], pf[k, 4], pf[k, 5]
        tx, ty = tr[k + 1, 0], tr[k + 1, 1]
        # G = P Φᵀ with Φ = [[1, 0, tx], [0, 1, ty], [0, 0, 1]] (P's third column carried by T)
        g00, g01, g02 = a + tx * c, b + ty * c, c
        g10, g11, g12 = b + tx * e, d + ty * e, e
        g20, g21, g22 = c + tx * f, e + ty * f, f
        sxx, sxy, sxt = pp[k + 1, 0], pp[k + 1, 1], pp[k + 1, 2]
        syy, syt, stt = pp[k + 1, 3], pp[k + 1, 4], pp[k + 1, 5]
        i00, i01, i02, i11, i12, i22 = inverse_sym3(sxx, sxy, sxt, syy, syt, stt)
        # C = G (P⁻)⁻¹
        k00 = g00 * i00 + g01 * i01 + g02 * i02
        k01 = g00 * i01 + g01 * i11 + g02 * i12
        k02 = g00 * i02 + g01 * i12 + g02 * i22
        k10 = g10 * i00 + g11 * i01 + g12 * i02
        k11 = g10 * i01 + g11 * i11 + g12 * i12
        k12 = g10 * i02 + g11 * i12 + g12 * i22
        k20 = g20 * i00 + g21 * i01 + g22 * i02
        k21 = g20 * i01 + g21 * i11 + g22 * i12
        k22 = g20 * i02 + g21 * i12 + g22 * i22
        dx = xs[k + 1, 0] - xp[k + 1, 0]
        dy = xs[k + 1, 1] - xp[k + 1, 1]
        dt = xs[k + 1, 2] - xp[k + 1, 2]
        if wrap:
            dt = wrap_angle_scalar(dt)
        xs[k, 0] = xf[k, 0] + k00 * dx + k01 * dy + k02 * dt
        xs[k, 1] = xf[k, 1] + k10 * dx + k11 * dy + k12 * dt
        theta = xf[k, 2] + k20 * dx + k21 * dy + k22 * dt
        xs[k, 2] = wrap_angle_scalar(theta) if wrap else theta
        # D = Pˢ_{k+1} − P⁻_{k+1}; Pˢ_k = P + C D Cᵀ
        d00 = ps[k + 1, 0] - sxx
        d01 = ps[k + 1, 1] - sxy
        d02 = ps[k + 1, 2] - sxt
        d11 = ps[k + 1, 3] - syy
        d12 = ps[k + 1, 4] - syt
        d22 = ps[k + 1, 5] - stt
        m00 = k00 * d00 + k01 * d01 + k02 * d02
        m01 = k00 * d01 + k01 * d11 + k02 * d12
        m02 = k00 * d02 + k01 * d12 + k02 * d22
        m10 = k10 * d00 + k11 * d01 + k12 * d02
        m11 = k10 * d01 + k11 * d11 + k12 * d12
        m12 = k10 * d02 + k11 * d12 + k12 * d22
        m20 = k20 * d00 + k21 * d01 + k22 * d02
        m21 = k20 * d01 + k21 * d11 + k22 * d12
        m22 = k20 * d02 + k21 * d12 + k22 * d22
        ps[k, 0] = a + m00 * k00 + m01 * k01 + m02 * k02
        ps[k, 1] = b + m00 * k10 + m01 * k11 + m02 * k12
        ps[k, 2] = c + m00 * k20 + m01 * k21 + m02 * k22
        ps[k, 3] = d + m10 * k10 + m11 * k11 + m12 * k12
        ps[k, 4] = e + m10 * k20 + m11 * k21 + m12 * k22
        ps[k, 5] = f + m20 * k20 + m21 * k21 + m22 * k22


@functools.cache
def _kernels() -> SimpleNamespace:
    """The backward pass, compiled as the forward kernel is (see :mod:`rollo.filter.jit`)."""
    return compile_in_place(globals(), ("wrap_angle_scalar", "inverse_sym3", "_backward"))


def warm_up() -> None:
    """Compile the backward pass, or load it from numba's cache, now: a smoothed run of three
    made-up rows, whose argument types are those of every run."""
    result, _, prediction = warm_up_run()
    rts_smooth(result, prediction)


def rts_smooth(result: FilterResult, prediction: Prediction, wrap: bool = True) -> Trajectory:
    """The smoothed states and covariances of a forward run (see the module's text)."""
    n = len(result)
    if not n:
        return Trajectory(result.t_s, result.x.copy(), result.P.copy())
    xs = np.empty((n, 3))
    ps = np.empty((n, 6))
    _kernels()._backward(
        np.ascontiguousarray(result.x, dtype=np.float64),
        np.ascontiguousarray(covariance_upper(result.P), dtype=np.float64),
        np.ascontiguousarray(prediction.x, dtype=np.float64),
        np.ascontiguousarray(covariance_upper(prediction.P), dtype=np.float64),
        np.ascontiguousarray(prediction.transition, dtype=np.float64),
        np.asarray(result.status == StatusCode.RESET),
        wrap,
        xs,
        ps,
    )
    return Trajectory(result.t_s, xs, covariance_from_upper(ps))


def restart_runs(result: FilterResult) -> np.ndarray | None:
    """Rows whose measurements led to a re-start (the rejected ones in a row before each re-start,
    and the re-start's own); None if the run never re-started."""
    status = np.asarray(result.status)
    resets = np.flatnonzero(status == StatusCode.RESET)
    if not len(resets):
        return None
    measured = np.flatnonzero(np.isfinite(result.z[:, 0]))
    rows = np.zeros(len(status), dtype=np.bool_)
    for reset in resets:
        rows[reset] = True
        k = int(np.searchsorted(measured, reset)) - 1
        while k >= 0 and status[measured[k]] == StatusCode.REJECTED:
            rows[measured[k]] = True
            k -= 1
    return rows


def smooth_run(
    odometry: Odometry,
    measurements: Trajectory,
    config: FilterConfig,
    forward: tuple[FilterResult, Prediction],
    init: tuple[float, np.ndarray, np.ndarray] | None = None,
) -> tuple[Trajectory, FilterResult]:
    """The smoothed run of a forward pass (``forward``, from :func:`run_batch_predicted` of the
    same inputs), its re-starts' measurements taken past the gate in a second pass (see the
    module's text); and the forward pass the smoother ran on."""
    result, prediction = forward
    relinked = restart_runs(result)
    if relinked is not None:
        result, _, prediction = run_batch_predicted(odometry, measurements, config, init, force_accept=relinked)
    return rts_smooth(result, prediction, wrap=config.wrap), result


#: What :func:`offline_run` gives: the filter's rows, its events, the smoothed run (or None).
OfflineRun = tuple[FilterResult, list[FilterEvent], Trajectory | None]


def offline_run(
    odometry: Odometry,
    measurements: Trajectory,
    config: FilterConfig,
    init: tuple[float, np.ndarray, np.ndarray] | None,
    smooth: bool,
) -> OfflineRun:
    """The ordered filter over a whole run and, with ``smooth``, its smoothed run: what a replay
    asks of its filter (in a :class:`rollo.process.Worker`, or here)."""
    if not smooth:
        result, events = run_batch(odometry, measurements, config, init)
        return result, events, None
    result, events, prediction = run_batch_predicted(odometry, measurements, config, init)
    smoothed, _ = smooth_run(odometry, measurements, config, (result, prediction), init)
    return result, events, smoothed


__all__ = ["OfflineRun", "offline_run", "restart_runs", "rts_smooth", "smooth_run", "warm_up"]

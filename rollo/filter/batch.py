"""The ordered policy on whole arrays, fast: one short scalar loop per measurement.

Offline, every segment between two filter events (measurements, outage prediction rows) is known
in advance. Within a segment the headings are the segment's start heading θ_s plus a local part
that does not depend on the filter, so every sum the closed-form propagation needs
(:mod:`rollo.filter.segment`) is computed for all segments at once, vectorised, in the frame of
the segment start. The sequential loop then only rotates those sums by θ_s, propagates the
covariance and runs the update, in plain floats. Same numbers as the step-by-step filter to
rounding (tested).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from rollo.filter.jit import compile_in_place
from rollo.filter.ordered import clean_measurements, clean_odometry
from rollo.filter.types import (
    FilterConfig,
    FilterEvent,
    FilterResult,
    QMode,
    Status,
    StatusCode,
    accepted_of,
    back_event,
    duplicates_event,
    empty_result,
    rejected_event,
    reset_event,
    timeout_event,
)
from rollo.numerics.angles import wrap_angle_scalar
from rollo.numerics.covariance import covariance_from_upper, covariance_upper
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import AXLE_LENGTH_M, WHEEL_RADIUS_M

#: A prediction row this close to a measurement (or to the row before it) is that row: a grid time
#: and a measurement's stamp equal but for floating point (0.24 µs apart at 2009's stamps) made
#: two rows of one instant, and evo a zero time step (s).
SAME_ROW_S = 1e-6


def _apart(predictions: np.ndarray, t_meas: np.ndarray) -> np.ndarray:
    """The sorted ``predictions`` at least :data:`SAME_ROW_S` from every measurement and from
    the prediction kept before them."""
    if not len(predictions):
        return predictions
    after = np.clip(np.searchsorted(t_meas, predictions), 0, len(t_meas) - 1)
    before = np.clip(after - 1, 0, len(t_meas) - 1)
    nearest = np.minimum(np.abs(t_meas[after] - predictions), np.abs(predictions - t_meas[before]))
    kept: np.ndarray = predictions[nearest >= SAME_ROW_S]
    if len(kept):
        kept = kept[np.append(True, np.diff(kept) >= SAME_ROW_S)]
    return kept


def _event_times(t_meas: np.ndarray, end_s: float, config: FilterConfig) -> tuple[np.ndarray, np.ndarray]:
    """Event times (measurements and outage prediction rows) and which ones are measurements."""
    step = 1.0 / config.output_rate_hz
    bounds = t_meas if end_s <= t_meas[-1] else np.append(t_meas, end_s)
    extra = []
    for k in np.flatnonzero(np.diff(bounds) > config.timeout_s):
        first = bounds[k] + config.timeout_s
        count = math.ceil((bounds[k + 1] - first) / step - 1e-12)
        extra.append(first + step * np.arange(count))
    if config.grid_s is not None:
        first = math.ceil(t_meas[0] / config.grid_s) * config.grid_s
        extra.append(first + config.grid_s * np.arange(max(0, math.ceil((bounds[-1] - first) / config.grid_s))))
    predictions = np.concatenate(extra) if extra else np.zeros(0)
    predictions = _apart(np.unique(predictions[(predictions > t_meas[0]) & (predictions <= bounds[-1])]), t_meas)
    times = np.concatenate([t_meas, predictions])
    is_meas = np.concatenate([np.ones(len(t_meas), dtype=bool), np.zeros(len(predictions), dtype=bool)])
    order = np.argsort(times, kind="stable")
    return times[order], is_meas[order]


#: The per-segment sums of :func:`_segment_sums`, in the order of its rows.
SUM_NAMES = (
    "A", "B", "Dtheta", "Driven",
    "W", "Wcx", "Wcy", "Wcxx", "Wcxy", "Wcyy",
    "E", "Ecx", "Ecy", "Ecxx", "Ecxy", "Ecyy",
)  # fmt: skip


def _segment_sums(odometry: Odometry, events: np.ndarray, q_mode: QMode) -> dict[str, np.ndarray]:
    """Per segment k (from event k to event k+1): the sums of the closed form, local frame."""
    sums = np.zeros((len(SUM_NAMES), max(0, len(events) - 1)))
    kernels()._segment_kernel(
        np.ascontiguousarray(odometry.t_s, dtype=np.float64),
        np.ascontiguousarray(odometry.left_rad_s, dtype=np.float64),
        np.ascontiguousarray(odometry.right_rad_s, dtype=np.float64),
        np.ascontiguousarray(events, dtype=np.float64),
        q_mode != QMode.STEP,
        WHEEL_RADIUS_M,
        AXLE_LENGTH_M,
        sums,
    )
    return dict(zip(SUM_NAMES, sums, strict=True))


def _segment_kernel(
    ot: np.ndarray,
    left: np.ndarray,
    right: np.ndarray,
    events: np.ndarray,
    per_second: bool,
    wheel_radius_m: float,
    axle_length_m: float,
    out: np.ndarray,
) -> None:
    """The sums of :data:`SUM_NAMES` of each segment added into ``out`` (16, segments, zeros), in
    one pass.

    A segment is cut into pieces at the odometry stamps inside it; a piece holds the wheel speeds
    of the last stamp at or before its start (none before the first: standing). Per piece, ΔS and
    Δθ as :func:`rollo.filter.model.control` computes them; its heading is the segment's start
    heading (0 here, the local frame) less the turn so far and half its own; U = (−b, a) summed
    so far is (cx, cy). The Q weight of a piece is 1 (per step) or its duration (per second)."""
    n_ot = len(ot)
    j = -1  # the last odometry stamp at or before the piece's start
    for k in range(len(events) - 1):
        t0, t1 = events[k], events[k + 1]
        if not t1 > t0:
            continue  # two measurements with one stamp: nothing between them
        while j + 1 < n_ot and ot[j + 1] <= t0:
            j += 1
        start = t0
        turned = cx = cy = 0.0
        while True:
            inner = j + 1 < n_ot and ot[j + 1] < t1
            stop = ot[j + 1] if inner else t1
            dt = stop - start
            wheel_l = left[j] if j >= 0 else 0.0
            wheel_r = right[j] if j >= 0 else 0.0
            s_left = dt * wheel_l * wheel_radius_m
            s_right = dt * wheel_r * wheel_radius_m
            ds = (s_left + s_right) / 2.0
            dtheta = (s_left - s_right) / axle_length_m
            heading = -turned - dtheta / 2.0
            a, b = ds * math.cos(heading), ds * math.sin(heading)
            cx -= b
            cy += a
            turned += dtheta
            out[0, k] += a
            out[1, k] += b
            out[2, k] += dtheta
            out[3, k] += abs(ds)
            _add_moments(out, 4, k, dt if per_second else 1.0, cx, cy)  # the Q weights
            _add_moments(out, 10, k, abs(dtheta), cx, cy)  # the turn's
            if not inner:
                break
            start = stop
            j += 1


def _add_moments(out: np.ndarray, row: int, k: int, weight: float, cx: float, cy: float) -> None:
    """Σ weight · (1, cx, cy, cx², cx·cy, cy²) of segment ``k``, into ``out[row : row + 6, k]``."""
    out[row, k] += weight
    out[row + 1, k] += weight * cx
    out[row + 2, k] += weight * cy
    out[row + 3, k] += weight * cx * cx
    out[row + 4, k] += weight * cx * cy
    out[row + 5, k] += weight * cy * cy


def _moments(
    w: float, wcx: float, wcy: float, wcxx: float, wcxy: float, wcyy: float, tlx: float, tly: float, c: float, sn: float
) -> tuple[float, float, float, float, float]:
    """Σ w U and Σ w U Uᵀ of a segment (U_i = T − c_i) from its local-frame sums, rotated by the
    segment's start heading (cos c, sin sn): (ux, uy, uxx, uxy, uyy)."""
    ux_l, uy_l = w * tlx - wcx, w * tly - wcy
    mxx = w * tlx * tlx - 2.0 * tlx * wcx + wcxx
    mxy = w * tlx * tly - tlx * wcy - tly * wcx + wcxy
    myy = w * tly * tly - 2.0 * tly * wcy + wcyy
    return (
        c * ux_l - sn * uy_l,
        sn * ux_l + c * uy_l,
        c * c * mxx - 2.0 * c * sn * mxy + sn * sn * myy,
        c * sn * (mxx - myy) + (c * c - sn * sn) * mxy,
        sn * sn * mxx + 2.0 * c * sn * mxy + c * c * myy,
    )


def inverse_sym3(
    sxx: float, sxy: float, sxt: float, syy: float, syt: float, stt: float
) -> tuple[float, float, float, float, float, float]:
    """The inverse of a symmetric 3×3 matrix by cofactors, as its upper triangle (xx, xy, xt,
    yy, yt, tt): in scalars, for the compiled kernels."""
    c00 = syy * stt - syt * syt
    c01 = sxt * syt - sxy * stt
    c02 = sxy * syt - sxt * syy
    c11 = sxx * stt - sxt * sxt
    c12 = sxy * sxt - sxx * syt
    c22 = sxx * syy - sxy * sxy
    det = sxx * c00 + sxy * c01 + sxt * c02
    return c00 / det, c01 / det, c02 / det, c11 / det, c12 / det, c22 / det


def _kernel(
    a_sum: np.ndarray,
    b_sum: np.ndarray,
    dtheta_sum: np.ndarray,
    w_sum: np.ndarray,
    wcx: np.ndarray,
    wcy: np.ndarray,
    wcxx: np.ndarray,
    wcxy: np.ndarray,
    wcyy: np.ndarray,
    driven: np.ndarray,
    e_sum: np.ndarray,
    ecx: np.ndarray,
    ecy: np.ndarray,
    ecxx: np.ndarray,
    ecxy: np.ndarray,
    ecyy: np.ndarray,
    q_drive2: float,
    q_turn2: float,
    is_meas: np.ndarray,
    z: np.ndarray,
    q: np.ndarray,
    r_rows: np.ndarray,
    p0: np.ndarray,
    gate: float,
    wrap: bool,
    joseph: bool,
    reset_after: int,
    force: np.ndarray,
    out_x: np.ndarray,
    out_p: np.ndarray,
    out_z: np.ndarray,
    out_nu: np.ndarray,
    out_nis: np.ndarray,
    status: np.ndarray,
    out_xp: np.ndarray,
    out_pp: np.ndarray,
    out_f: np.ndarray,
) -> None:
    """The sequential part, in scalars: rotate each segment's sums by its start heading,
    propagate, gate, update. Row 0 is the start (z[0], p0). ``r_rows`` (measurements, 6) is each
    measurement's R, upper triangle (xx, xy, xt, yy, yt, tt). Compiled by numba when available."""
    qxx, qyy, qtt = q[0] * q[0], q[1] * q[1], q[2] * q[2]
    x, y, th = z[0, 0], z[0, 1], z[0, 2]
    if wrap:
        th = wrap_angle_scalar(th)
    pxx, pxy, pxt, pyy, pyt, ptt = p0[0, 0], p0[0, 1], p0[0, 2], p0[1, 1], p0[1, 2], p0[2, 2]
    out_x[0, 0], out_x[0, 1], out_x[0, 2] = x, y, th
    out_p[0, 0], out_p[0, 1], out_p[0, 2], out_p[0, 3], out_p[0, 4], out_p[0, 5] = pxx, pxy, pxt, pyy, pyt, ptt
    out_z[0, 0], out_z[0, 1], out_z[0, 2] = z[0, 0], z[0, 1], z[0, 2]
    out_nu[0, 0], out_nu[0, 1], out_nu[0, 2] = 0.0, 0.0, 0.0
    out_nis[0] = 0.0
    status[0] = Status.UPDATE
    # the prediction of each row (what the smoother needs): x⁻, P⁻ and Φ = I + T e₃ᵀ as T; kept
    # when the arrays have the rows
    predictions = len(out_xp) > 0
    if predictions:
        out_xp[0, 0], out_xp[0, 1], out_xp[0, 2] = x, y, th
        out_pp[0, 0], out_pp[0, 1], out_pp[0, 2] = pxx, pxy, pxt
        out_pp[0, 3], out_pp[0, 4], out_pp[0, 5] = pyy, pyt, ptt
        out_f[0, 0], out_f[0, 1] = 0.0, 0.0
    m = 1
    rejected_in_a_row = 0
    for k in range(1, len(is_meas)):
        s = k - 1
        c, sn = math.cos(th), math.sin(th)
        a, b = a_sum[s], b_sum[s]
        x += c * a - sn * b
        y += sn * a + c * b
        th -= dtheta_sum[s]
        if wrap:
            th = wrap_angle_scalar(th)
        # T = R(θs)·(−B, A); Σ wU = R·(W·T_loc − Σ w c); Σ w U Uᵀ = R·M·Rᵀ
        tlx, tly = -b, a
        tx, ty = c * tlx - sn * tly, sn * tlx + c * tly
        w = w_sum[s]
        wux, wuy, uxx, uxy, uyy = _moments(w, wcx[s], wcy[s], wcxx[s], wcxy[s], wcyy[s], tlx, tly, c, sn)
        # Φ P Φᵀ with Φ = I + T e₃ᵀ, plus the Σ w Q terms (diagonal Q)
        nxx = pxx + 2.0 * tx * pxt + tx * tx * ptt
        nxy = pxy + tx * pyt + ty * pxt + tx * ty * ptt
        nyy = pyy + 2.0 * ty * pyt + ty * ty * ptt
        nxt = pxt + tx * ptt
        nyt = pyt + ty * ptt
        pxx = nxx + w * qxx + qtt * uxx
        pxy = nxy + qtt * uxy
        pyy = nyy + w * qyy + qtt * uyy
        pxt = nxt + qtt * wux
        pyt = nyt + qtt * wuy
        ptt = ptt + w * qtt
        if q_drive2 > 0.0 or q_turn2 > 0.0:
            # motion-proportional noise: x, y variance per metre driven, θ variance per radian
            # turned, the latter carried into x, y like Q₃₃ (same sums, other weights)
            e = e_sum[s]
            eux, euy, vxx, vxy, vyy = _moments(e, ecx[s], ecy[s], ecxx[s], ecxy[s], ecyy[s], tlx, tly, c, sn)
            pxx += q_drive2 * driven[s] + q_turn2 * vxx
            pxy += q_turn2 * vxy
            pyy += q_drive2 * driven[s] + q_turn2 * vyy
            pxt += q_turn2 * eux
            pyt += q_turn2 * euy
            ptt += q_turn2 * e
        if predictions:
            out_xp[k, 0], out_xp[k, 1], out_xp[k, 2] = x, y, th
            out_pp[k, 0], out_pp[k, 1], out_pp[k, 2] = pxx, pxy, pxt
            out_pp[k, 3], out_pp[k, 4], out_pp[k, 5] = pyy, pyt, ptt
            out_f[k, 0], out_f[k, 1] = tx, ty
        if is_meas[k]:
            zx, zy, zt = z[m, 0], z[m, 1], z[m, 2]
            rxx, rxy, rxt, ryy, ryt, rtt = (
                r_rows[m, 0],
                r_rows[m, 1],
                r_rows[m, 2],
                r_rows[m, 3],
                r_rows[m, 4],
                r_rows[m, 5],
            )
            m += 1
            nu_x, nu_y, nu_t = zx - x, zy - y, zt - th
            if wrap:
                nu_t = wrap_angle_scalar(nu_t)
            # S = P + R and its inverse
            i00, i01, i02, i11, i12, i22 = inverse_sym3(
                pxx + rxx, pxy + rxy, pxt + rxt, pyy + ryy, pyt + ryt, ptt + rtt
            )
            si_x = i00 * nu_x + i01 * nu_y + i02 * nu_t
            si_y = i01 * nu_x + i11 * nu_y + i12 * nu_t
            si_t = i02 * nu_x + i12 * nu_y + i22 * nu_t
            nis = nu_x * si_x + nu_y * si_y + nu_t * si_t
            out_z[k, 0], out_z[k, 1], out_z[k, 2] = zx, zy, zt
            out_nu[k, 0], out_nu[k, 1], out_nu[k, 2] = nu_x, nu_y, nu_t
            out_nis[k] = nis
            if nis > gate and not force[k]:
                rejected_in_a_row += 1
                if reset_after > 0 and rejected_in_a_row >= reset_after:
                    status[k] = Status.RESET  # lost: re-start at the measurement, P = R
                    rejected_in_a_row = 0
                    x, y, th = zx, zy, zt
                    if wrap:
                        th = wrap_angle_scalar(th)
                    pxx, pxy, pxt, pyy, pyt, ptt = rxx, rxy, rxt, ryy, ryt, rtt
                else:
                    status[k] = Status.REJECTED
            else:
                rejected_in_a_row = 0
                status[k] = Status.UPDATE
                # K = P S⁻¹
                k00 = pxx * i00 + pxy * i01 + pxt * i02
                k01 = pxx * i01 + pxy * i11 + pxt * i12
                k02 = pxx * i02 + pxy * i12 + pxt * i22
                k10 = pxy * i00 + pyy * i01 + pyt * i02
                k11 = pxy * i01 + pyy * i11 + pyt * i12
                k12 = pxy * i02 + pyy * i12 + pyt * i22
                k20 = pxt * i00 + pyt * i01 + ptt * i02
                k21 = pxt * i01 + pyt * i11 + ptt * i12
                k22 = pxt * i02 + pyt * i12 + ptt * i22
                x += k00 * nu_x + k01 * nu_y + k02 * nu_t
                y += k10 * nu_x + k11 * nu_y + k12 * nu_t
                th += k20 * nu_x + k21 * nu_y + k22 * nu_t
                if wrap:
                    th = wrap_angle_scalar(th)
                if joseph:
                    # (I − K) P (I − K)ᵀ + K R Kᵀ, with M = I − K
                    m00, m01, m02 = 1.0 - k00, -k01, -k02
                    m10, m11, m12 = -k10, 1.0 - k11, -k12
                    m20, m21, m22 = -k20, -k21, 1.0 - k22
                    a00 = m00 * pxx + m01 * pxy + m02 * pxt
                    a01 = m00 * pxy + m01 * pyy + m02 * pyt
                    a02 = m00 * pxt + m01 * pyt + m02 * ptt
                    a10 = m10 * pxx + m11 * pxy + m12 * pxt
                    a11 = m10 * pxy + m11 * pyy + m12 * pyt
                    a12 = m10 * pxt + m11 * pyt + m12 * ptt
                    a20 = m20 * pxx + m21 * pxy + m22 * pxt
                    a21 = m20 * pxy + m21 * pyy + m22 * pyt
                    a22 = m20 * pxt + m21 * pyt + m22 * ptt
                    # K R (R symmetric, full: a measurement's own covariance), then (K R) Kᵀ
                    b00 = k00 * rxx + k01 * rxy + k02 * rxt
                    b01 = k00 * rxy + k01 * ryy + k02 * ryt
                    b02 = k00 * rxt + k01 * ryt + k02 * rtt
                    b10 = k10 * rxx + k11 * rxy + k12 * rxt
                    b11 = k10 * rxy + k11 * ryy + k12 * ryt
                    b12 = k10 * rxt + k11 * ryt + k12 * rtt
                    b20 = k20 * rxx + k21 * rxy + k22 * rxt
                    b21 = k20 * rxy + k21 * ryy + k22 * ryt
                    b22 = k20 * rxt + k21 * ryt + k22 * rtt
                    pxx = a00 * m00 + a01 * m01 + a02 * m02 + b00 * k00 + b01 * k01 + b02 * k02
                    pxy = a00 * m10 + a01 * m11 + a02 * m12 + b00 * k10 + b01 * k11 + b02 * k12
                    pxt = a00 * m20 + a01 * m21 + a02 * m22 + b00 * k20 + b01 * k21 + b02 * k22
                    pyy = a10 * m10 + a11 * m11 + a12 * m12 + b10 * k10 + b11 * k11 + b12 * k12
                    pyt = a10 * m20 + a11 * m21 + a12 * m22 + b10 * k20 + b11 * k21 + b12 * k22
                    ptt = a20 * m20 + a21 * m21 + a22 * m22 + b20 * k20 + b21 * k21 + b22 * k22
                else:
                    nxx = pxx - (k00 * pxx + k01 * pxy + k02 * pxt)
                    nxy = pxy - (k00 * pxy + k01 * pyy + k02 * pyt)
                    nxt = pxt - (k00 * pxt + k01 * pyt + k02 * ptt)
                    nyy = pyy - (k10 * pxy + k11 * pyy + k12 * pyt)
                    nyt = pyt - (k10 * pxt + k11 * pyt + k12 * ptt)
                    ntt = ptt - (k20 * pxt + k21 * pyt + k22 * ptt)
                    pxx, pxy, pxt, pyy, pyt, ptt = nxx, nxy, nxt, nyy, nyt, ntt
        else:
            status[k] = Status.PREDICTION
        out_x[k, 0], out_x[k, 1], out_x[k, 2] = x, y, th
        out_p[k, 0], out_p[k, 1], out_p[k, 2], out_p[k, 3], out_p[k, 4], out_p[k, 5] = pxx, pxy, pxt, pyy, pyt, ptt


#: The functions numba compiles, helpers before the kernels that call them.
_COMPILED = ("wrap_angle_scalar", "_moments", "inverse_sym3", "_add_moments", "_segment_kernel", "_kernel")


@functools.cache
def kernels() -> SimpleNamespace:
    """This module's kernels, compiled on the first call (see :mod:`rollo.filter.jit`)."""
    return compile_in_place(globals(), _COMPILED)


def warm_up() -> None:
    """Compile the kernels, or load them from numba's cache, now: by a run over three rows of
    made-up input, whose argument types are those of every run. A replay does it while another
    process reads its input."""
    odometry, measurements, config = _warm_up_input()
    run_batch(odometry, measurements, config)


def _warm_up_input() -> tuple[Odometry, Trajectory, FilterConfig]:
    """Three rows of made-up input, whose argument types are those of every run."""
    odometry = Odometry(np.array([0.0, 0.05, 0.1]), np.full(3, 10.0), np.full(3, 12.0))
    return odometry, Trajectory(np.array([0.0, 0.1]), np.zeros((2, 3))), FilterConfig()


def warm_up_run() -> tuple[FilterResult, list[FilterEvent], Prediction]:
    """The warm-up's input run with each row's prediction (what the smoother's warm-up smooths)."""
    return run_batch_predicted(*_warm_up_input())


@dataclass(frozen=True, slots=True)
class Prediction:
    """What each row of a run was predicted to be before its update: x⁻ (n, 3), P⁻ (n, 3, 3),
    and the transition Φ = I + T e₃ᵀ from the row before as T (n, 2): what a smoother needs."""

    x: np.ndarray
    P: np.ndarray
    transition: np.ndarray


def run_batch(
    odometry: Odometry,
    measurements: Trajectory,
    config: FilterConfig,
    init: tuple[float, np.ndarray, np.ndarray] | None = None,
) -> tuple[FilterResult, list[FilterEvent]]:
    """The ordered filter (see :func:`rollo.filter.ordered.run_ordered`, whose step-by-step
    reference this equals, ``init`` included)."""
    result, events, _ = _run_batch(odometry, measurements, config, init, None, predictions=False)
    return result, events


def run_batch_predicted(
    odometry: Odometry,
    measurements: Trajectory,
    config: FilterConfig,
    init: tuple[float, np.ndarray, np.ndarray] | None = None,
    force_accept: np.ndarray | None = None,
) -> tuple[FilterResult, list[FilterEvent], Prediction]:
    """:func:`run_batch`, and each row's prediction. ``force_accept`` (bool per row of the result
    the same inputs gave before) takes those rows' measurements past the gate: the smoother's
    second pass (:func:`rollo.filter.smoother.smooth_run`)."""
    result, events, prediction = _run_batch(odometry, measurements, config, init, force_accept, predictions=True)
    assert prediction is not None
    return result, events, prediction


def _run_batch(
    odometry: Odometry,
    measurements: Trajectory,
    config: FilterConfig,
    init: tuple[float, np.ndarray, np.ndarray] | None,
    force_accept: np.ndarray | None,
    *,
    predictions: bool,
) -> tuple[FilterResult, list[FilterEvent], Prediction | None]:
    odometry = clean_odometry(odometry)
    measurements, duplicates = clean_measurements(measurements)
    if init is None:
        return _run(odometry, measurements, config, None, duplicates, force_accept, predictions)
    # the start is the first row (as if measured), dropped from the output
    t0 = float(init[0])
    after = measurements.t_s > t0
    cov = measurements.covariance
    seeded_cov = None if cov is None else np.concatenate([np.asarray(init[2])[None], cov[after]])
    seeded = Trajectory(
        np.append(t0, measurements.t_s[after]), np.vstack([init[1], measurements.pose[after]]), seeded_cov
    )
    force = None if force_accept is None else np.concatenate([[False], force_accept])
    p0 = np.asarray(init[2], dtype=np.float64)
    result, events, predicted = _run(odometry, seeded, config, p0, duplicates, force, predictions)
    return (
        result.select(slice(1, None)),
        events,
        None if predicted is None else Prediction(predicted.x[1:], predicted.P[1:], predicted.transition[1:]),
    )


@dataclass(frozen=True, slots=True)
class PreparedRun:
    """What every filter run over the same inputs shares: the event times, the odometry's segment
    sums (for one ``q_mode``), the measurements and their own R. Made once by :func:`prepare`, run
    many times by :func:`run_prepared` (a noise grid: 882 runs in ``rollo calibrate``)."""

    times: np.ndarray
    is_meas: np.ndarray
    sums: dict[str, np.ndarray]
    z: np.ndarray
    own_r: np.ndarray | None  # (n, 6) upper triangles of each measurement's covariance, if it has one
    q_mode: QMode
    timing: tuple[float, float | None, float]  # (timeout_s, grid_s, output_rate_hz) the times are for


def _timing(config: FilterConfig) -> tuple[float, float | None, float]:
    return (config.timeout_s, config.grid_s, config.output_rate_hz)


def prepare_batch(odometry: Odometry, measurements: Trajectory, config: FilterConfig) -> PreparedRun | None:
    """:func:`prepare` after cleaning the inputs as :func:`run_batch` does."""
    return prepare(clean_odometry(odometry), clean_measurements(measurements)[0], config)


def prepare(odometry: Odometry, measurements: Trajectory, config: FilterConfig) -> PreparedRun | None:
    """The shared part of runs of ``config``'s timing and q_mode over these (clean) inputs; None
    without measurements."""
    if not len(measurements.t_s):
        return None
    end_s = float(odometry.t_s[-1]) if len(odometry.t_s) else float(measurements.t_s[-1])
    times, is_meas = _event_times(measurements.t_s, end_s, config)
    own_r = None
    if measurements.covariance is not None:
        own_r = np.ascontiguousarray(covariance_upper(measurements.covariance), dtype=np.float64)
    return PreparedRun(
        times,
        is_meas,
        _segment_sums(odometry, times, config.q_mode),
        np.ascontiguousarray(measurements.pose, dtype=np.float64),
        own_r,
        config.q_mode,
        _timing(config),
    )


def run_prepared(
    prepared: PreparedRun,
    config: FilterConfig,
    p0: np.ndarray | None = None,
    force_accept: np.ndarray | None = None,
) -> FilterResult:
    """One run of ``config`` on prepared inputs (its timing and q_mode must be the prepared ones;
    the noise, gate and the rest may differ)."""
    return _run_prepared(prepared, config, p0, force_accept, predictions=False)[0]


def run_prepared_predicted(
    prepared: PreparedRun,
    config: FilterConfig,
    p0: np.ndarray | None = None,
    force_accept: np.ndarray | None = None,
) -> tuple[FilterResult, Prediction]:
    """:func:`run_prepared`, and each row's prediction (what a smoother needs)."""
    result, prediction = _run_prepared(prepared, config, p0, force_accept, predictions=True)
    assert prediction is not None
    return result, prediction


def _run_prepared(
    prepared: PreparedRun,
    config: FilterConfig,
    p0: np.ndarray | None,
    force_accept: np.ndarray | None,
    *,
    predictions: bool,
) -> tuple[FilterResult, Prediction | None]:
    if config.q_mode != prepared.q_mode or _timing(config) != prepared.timing:
        raise ValueError("run_prepared: the config's q_mode or timing differs from the prepared one")
    sums, n = prepared.sums, len(prepared.times)
    out_x = np.empty((n, 3))
    out_p = np.empty((n, 6))
    out_z = np.full((n, 3), np.nan)
    out_nu = np.full((n, 3), np.nan)
    out_nis = np.full(n, np.nan)
    status = np.empty(n, dtype=np.int8)
    kept = n if predictions else 0  # rows of the predictions kept
    out_xp = np.empty((kept, 3))
    out_pp = np.empty((kept, 6))
    out_f = np.zeros((kept, 2))
    start_p = np.diag(np.asarray(config.initial_variance, dtype=np.float64)) if p0 is None else p0
    force = np.zeros(n, dtype=np.bool_)
    if force_accept is not None:
        if len(force_accept) != n:
            raise ValueError(f"force_accept has {len(force_accept)} rows, the run {n}")
        force[:] = force_accept
    if prepared.own_r is not None:
        r_rows = prepared.own_r
    else:
        r2 = np.asarray(config.noise.r, dtype=np.float64) ** 2
        r_rows = np.tile(np.array([r2[0], 0.0, 0.0, r2[1], 0.0, r2[2]]), (len(prepared.z), 1))
    kernels()._kernel(
        sums["A"],
        sums["B"],
        sums["Dtheta"],
        sums["W"],
        sums["Wcx"],
        sums["Wcy"],
        sums["Wcxx"],
        sums["Wcxy"],
        sums["Wcyy"],
        sums["Driven"],
        sums["E"],
        sums["Ecx"],
        sums["Ecy"],
        sums["Ecxx"],
        sums["Ecxy"],
        sums["Ecyy"],
        float(config.q_drive**2),
        float(config.q_turn**2),
        prepared.is_meas,
        prepared.z,
        np.asarray(config.noise.q, dtype=np.float64),
        r_rows,
        np.ascontiguousarray(start_p, dtype=np.float64),
        float(config.gate),
        config.wrap,
        config.joseph,
        config.reset_after,
        force,
        out_x,
        out_p,
        out_z,
        out_nu,
        out_nis,
        status,
        out_xp,
        out_pp,
        out_f,
    )
    covariance = covariance_from_upper(out_p)
    times = prepared.times
    estimate = Trajectory(times, out_x, covariance)
    result = FilterResult(estimate, out_z, out_nu, out_nis, accepted_of(status), status)
    return result, Prediction(out_xp, covariance_from_upper(out_pp), out_f) if predictions else None


def _run(
    odometry: Odometry,
    measurements: Trajectory,
    config: FilterConfig,
    p0: np.ndarray | None,
    duplicates: int,
    force_accept: np.ndarray | None,
    predictions: bool,
) -> tuple[FilterResult, list[FilterEvent], Prediction | None]:
    events_out: list[FilterEvent] = []
    if duplicates:
        events_out.append(duplicates_event(float(measurements.t_s[0]), duplicates))
    prepared = prepare(odometry, measurements, config)
    if prepared is None:
        empty = Prediction(np.zeros((0, 3)), np.zeros((0, 3, 3)), np.zeros((0, 2)))
        return empty_result(), events_out, empty if predictions else None
    result, prediction = _run_prepared(prepared, config, p0, force_accept, predictions=predictions)
    events_out.extend(_events(prepared.times, result.status, result.nis, config))
    return result, events_out, prediction


def _events(times: np.ndarray, status: np.ndarray, nis: np.ndarray, config: FilterConfig) -> list[FilterEvent]:
    """What the filter says, from its rows: outages, returns, rejections (in time order).

    An outage is a prediction row at least the timeout after the last measured row (the others
    are grid rows between measurements); its first row says so, the next measured row says the
    measurements are back. Found on whole arrays; only the rows that say something are visited."""
    times = np.asarray(times, dtype=np.float64)
    predicted = status == StatusCode.PREDICTION
    rows = np.arange(len(times))
    last_measured = np.maximum.accumulate(np.where(predicted, 0, rows))  # row 0 is the start
    outage = predicted & (times - times[last_measured] >= config.timeout_s - 1e-9)
    said: list[tuple[int, int, FilterEvent]] = []  # (row, order within the row, event)
    groups, first = np.unique(last_measured[outage], return_index=True)
    measured_rows = np.flatnonzero(~predicted)
    after = np.searchsorted(measured_rows, groups, side="right")  # the measured row that ends each
    for group, row, back in zip(groups.tolist(), np.flatnonzero(outage)[first].tolist(), after.tolist(), strict=True):
        began_s = float(times[group])
        said.append((row, 0, timeout_event(began_s + config.timeout_s, config.timeout_s)))
        if back < len(measured_rows):
            end = int(measured_rows[back])
            said.append((end, 0, back_event(float(times[end]), float(times[end]) - began_s)))
    for row in np.flatnonzero(status == StatusCode.REJECTED).tolist():
        said.append((row, 1, rejected_event(float(times[row]), float(nis[row]), config.gate)))
    for row in np.flatnonzero(status == StatusCode.RESET).tolist():
        said.append((row, 1, reset_event(float(times[row]), config.reset_after)))
    return [event for _, _, event in sorted(said, key=lambda item: (item[0], item[1]))]

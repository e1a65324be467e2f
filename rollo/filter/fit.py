"""Fitting the odometry model and tuning the filter's noise against ground truth (pure, arrays).

Odometry: over consecutive 1 s windows the true forward displacement and heading change are
regressed on the integrals of the commanded forward speed and turn rate, shifted by a lag:
``ds = speed_scale · ∫v + speed_per_turn · ∫sign(v)·|w|`` (robots slow down in curves),
``dθ = turn_scale · ∫w + turn_per_m · ∫v`` (closed-form least squares
for each lag of a grid, the lag with the smallest normalised residual kept, refined by a
parabola). For Rollo the turn-rate scale and the curve per metre are its two UMBmark errors, the
effective axle length and the wheel radius ratio (:meth:`OdometryParams.rollo_wheels`). The heading
offset of the mocap rigid body is the circular mean of (direction of travel − mocap heading)
while driving forward and nearly straight.

Noise: R per axis from the measurements' errors against the truth; Q per axis (per second) and
the motion-proportional terms (θ variance per radian turned, x/y variance per metre driven) from a
grid search that makes the filter consistent on the run: as many NEES samples as possible inside
the χ²(3) 95 % band, then the mean nearest 3 (NIS without a truth).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from rollo.filter.batch import PreparedRun, prepare_batch, run_batch, run_batch_predicted, run_prepared
from rollo.filter.model import Noise
from rollo.filter.smoother import smooth_run
from rollo.filter.types import FilterConfig, FilterResult, QMode, StatusCode
from rollo.metrics.association import MetricsError, interpolate
from rollo.metrics.consistency import Consistency, nees
from rollo.numerics.angles import wrap_angle
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import OdometryParams, unicycle_of_wheel_speeds

WINDOW_S = 1.0
LAGS_S = np.round(np.arange(-0.1, 0.6001, 0.01), 10)
Q_GRID = np.geomspace(1e-3, 0.1, 7)  # per √s, x = y and θ
Q_TURN_GRID = (0.0, 0.03, 0.06, 0.1, 0.15, 0.22)  # rad per √rad turned
Q_DRIVE_GRID = (0.0, 0.02, 0.05)  # m per √m driven
#: Commanded motion under which a scale is not fitted (kept at 1): nothing to see it in.
MIN_MOTION_M = 0.05
MIN_TURN_RAD = math.radians(10.0)
#: Two regressors this close to multiples of each other (|cos|) are not fitted apart.
MAX_COSINE = 0.98


@dataclass(frozen=True, slots=True)
class OdometryFit:
    params: OdometryParams
    windows: int
    rms_before: tuple[float, float]  # (m, rad) per window with the nominal model
    rms_after: tuple[float, float]


def _integral(t_s: np.ndarray, values: np.ndarray, at_s: np.ndarray) -> np.ndarray:
    """∫ values dt from t_s[0] to each ``at_s``, the values held from their stamps (0 before)."""
    cumulative = np.concatenate([[0.0], np.cumsum(values[:-1] * np.diff(t_s))])
    k = np.clip(np.searchsorted(t_s, at_s, side="right") - 1, 0, len(t_s) - 1)
    inside = at_s >= t_s[0]
    return np.where(inside, cumulative[k] + values[k] * (at_s - t_s[k]), 0.0)


def _windows(truth: Trajectory, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Window bounds in [t0, t1] and the true forward path (arc) and heading change in each."""
    bounds = np.arange(max(t0, truth.t_s[0]), min(t1, truth.t_s[-1]), WINDOW_S)
    if len(bounds) < 3:
        raise MetricsError("too little overlap of odometry and truth to fit (fewer than 2 windows)")
    poses = interpolate(truth, bounds)
    heading = np.unwrap(poses[:, 2])
    mid = (heading[1:] + heading[:-1]) / 2.0
    dx, dy = np.diff(poses[:, 0]), np.diff(poses[:, 1])
    turned = np.diff(heading)
    # the chord along the mean heading, made the arc of a constant-curvature window
    half = turned / 2.0
    arc = np.where(np.abs(half) > 1e-9, half / np.sin(np.where(np.abs(half) > 1e-9, half, 1.0)), 1.0)
    return bounds, (dx * np.cos(mid) + dy * np.sin(mid)) * arc, turned


@dataclass(frozen=True, slots=True)
class _Piece:
    """One run's part of an odometry fit: its commands and the truth's windows."""

    t_s: np.ndarray
    v: np.ndarray
    w: np.ndarray
    turning: np.ndarray
    bounds: np.ndarray
    ds: np.ndarray
    dth: np.ndarray

    def regressors(self, lag: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """∫v, ∫w and ∫sign(v)|w| over each window, the commands shifted by ``lag``."""
        at = self.bounds - lag
        return (
            np.diff(_integral(self.t_s, self.v, at)),
            np.diff(_integral(self.t_s, self.w, at)),
            np.diff(_integral(self.t_s, self.turning, at)),
        )


def _piece(odometry: Odometry, truth: Trajectory, window: tuple[float, float] | None) -> _Piece:
    v, w = unicycle_of_wheel_speeds(odometry.left_rad_s, odometry.right_rad_s)
    t0, t1 = window if window is not None else (float(odometry.t_s[0]), float(odometry.t_s[-1]))
    bounds, ds, dth = _windows(truth, max(t0, float(odometry.t_s[0])), min(t1, float(odometry.t_s[-1])))
    return _Piece(odometry.t_s, v, w, np.sign(v) * np.abs(w), bounds, ds, dth)


def fit_odometry(odometry: Odometry, truth: Trajectory, window: tuple[float, float] | None = None) -> OdometryFit:
    """Speed scale, speed lost in curves, turn-rate scale, curve and lag of the commands against
    the truth (inside ``window``)."""
    return fit_odometry_pooled([(odometry, truth, window)])[0]


def fit_odometry_pooled(
    runs: Sequence[tuple[Odometry, Trajectory, tuple[float, float] | None]],
) -> tuple[OdometryFit, list[OdometryFit]]:
    """:func:`fit_odometry` over several runs of one robot together: their windows pooled in one
    least-squares problem (one lag for all); and each run's residuals under the pooled fit."""
    pieces = [_piece(*run) for run in runs]
    ds = np.concatenate([p.ds for p in pieces])
    dth = np.concatenate([p.dth for p in pieces])
    var_s, var_t = max(float(np.var(ds)), 1e-12), max(float(np.var(dth)), 1e-12)

    def pooled(lag: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        parts = [p.regressors(lag) for p in pieces]
        return tuple(np.concatenate([part[k] for part in parts]) for k in range(3))  # type: ignore[return-value]

    sv0, sw0, su0 = pooled(0.0)
    commanded_m, moved_m = float(np.abs(sv0).sum()), float(np.abs(ds).sum())
    commanded_rad, turned_rad = float(np.abs(sw0).sum()), float(np.abs(dth).sum())
    if commanded_m >= MIN_MOTION_M and moved_m < 0.1 * commanded_m:
        raise MetricsError(
            f"the reference moved {moved_m * 1e3:.0f} mm where the commands ask for {commanded_m * 1e3:.0f} mm:"
            " the robot did not move (or the mocap is not on it), nothing to fit"
        )
    if commanded_rad >= MIN_TURN_RAD and turned_rad < 0.1 * commanded_rad:
        raise MetricsError(
            f"the reference turned {math.degrees(turned_rad):.0f}° where the commands ask for"
            f" {math.degrees(commanded_rad):.0f}°: the robot did not turn (or the mocap is not on it), nothing to fit"
        )
    # What the runs show, decided once: a term is fitted only when the commands excite it and it
    # is not a multiple of another term (a constant curve cannot tell turn scale from curve).
    fit_speed = commanded_m >= MIN_MOTION_M
    fit_speed_turn = fit_speed and float(np.abs(su0).sum()) >= MIN_TURN_RAD and _separable(sv0, su0)
    fit_turn = commanded_rad >= MIN_TURN_RAD
    fit_curve = fit_speed and (not fit_turn or _separable(sw0, sv0))

    def solve(lag: float) -> tuple[float, float, float, float, float, np.ndarray, np.ndarray]:
        sv, sw, su = pooled(lag)
        # ds = a·∫v + c·∫sign(v)|w|: the speed scale and the speed lost in curves
        a, c = _least_squares(ds, (sv, fit_speed, 1.0), (su, fit_speed_turn, 0.0))
        # dθ = b·∫w + d·∫v: the turn-rate scale and the curve per metre (unequal wheels)
        b, d = _least_squares(dth, (sw, fit_turn, 1.0), (sv, fit_curve, 0.0))
        rs, rt = ds - a * sv - c * su, dth - b * sw - d * sv
        return a, b, c, d, float(rs @ rs / var_s + rt @ rt / var_t), rs, rt

    costs = np.array([solve(float(lag))[4] for lag in LAGS_S])
    k = int(np.argmin(costs))
    lag = float(LAGS_S[k])
    if 0 < k < len(LAGS_S) - 1:  # parabola through the three best
        c0, c1, c2 = costs[k - 1], costs[k], costs[k + 1]
        denominator = c0 - 2 * c1 + c2
        if denominator > 0:
            lag += 0.5 * (c0 - c2) / denominator * float(LAGS_S[1] - LAGS_S[0])
    a, b, c, d, _, rs, rt = solve(lag)
    params = OdometryParams(a, b, lag, 0.0, d, c)

    def rms(values: np.ndarray) -> float:
        return float(np.sqrt(np.mean(values**2)))

    whole = OdometryFit(params, len(ds), (rms(ds - sv0), rms(dth - sw0)), (rms(rs), rms(rt)))
    each: list[OdometryFit] = []
    start = 0
    for p in pieces:
        rows = slice(start, start + len(p.ds))
        start += len(p.ds)
        before = (rms(p.ds - sv0[rows]), rms(p.dth - sw0[rows]))
        each.append(OdometryFit(params, len(p.ds), before, (rms(rs[rows]), rms(rt[rows]))))
    return whole, each


def _separable(first: np.ndarray, second: np.ndarray) -> bool:
    """Whether two regressors are far enough from multiples of each other to be fitted apart."""
    norms = float(np.sqrt((first @ first) * (second @ second)))
    return norms > 0 and abs(float(first @ second)) / norms < MAX_COSINE


def _least_squares(y: np.ndarray, *terms: tuple[np.ndarray, bool, float]) -> tuple[float, ...]:
    """y ≈ Σ kᵢ·xᵢ over the terms (x, fitted, default): the fitted coefficients by least squares
    on what the others leave, the rest at their defaults."""
    rest = y - sum((default * x for x, fitted, default in terms if not fitted), np.zeros_like(y))
    fitted = [x for x, on, _ in terms if on]
    solved = iter(np.linalg.lstsq(np.column_stack(fitted), rest, rcond=None)[0] if fitted else ())
    return tuple(float(next(solved)) if on else default for _, on, default in terms)


def fit_heading_offset(odometry: Odometry, mocap: Trajectory, min_speed_m_s: float = 0.05) -> float:
    """Circular mean of (direction of travel − mocap heading) over 1 s windows driven forward
    and nearly straight (|w| < 0.1 rad/s); 0 when there are none."""
    v, w = unicycle_of_wheel_speeds(odometry.left_rad_s, odometry.right_rad_s)
    bounds = np.arange(max(mocap.t_s[0], odometry.t_s[0]), min(mocap.t_s[-1], odometry.t_s[-1]), WINDOW_S)
    if len(bounds) < 2:
        return 0.0
    poses = interpolate(mocap, bounds)
    speed = np.diff(_integral(odometry.t_s, v, bounds)) / WINDOW_S
    turn = np.diff(_integral(odometry.t_s, w, bounds)) / WINDOW_S
    dx, dy = np.diff(poses[:, 0]), np.diff(poses[:, 1])
    straight = (speed > min_speed_m_s) & (np.abs(turn) < 0.1) & (np.hypot(dx, dy) > 0.5 * min_speed_m_s * WINDOW_S)
    if not straight.any():
        return 0.0
    heading = np.unwrap(poses[:, 2])
    mid = (heading[1:] + heading[:-1]) / 2.0
    offsets = wrap_angle(np.arctan2(dy, dx) - mid)[straight]
    return float(math.atan2(np.sin(offsets).mean(), np.cos(offsets).mean()))


def heading_offset_against_truth(measurements: Trajectory, truth: Trajectory) -> float:
    """The offset that brings the mocap headings onto the true ones: circular mean of (true − mocap)."""
    inside = (measurements.t_s >= truth.t_s[0]) & (measurements.t_s <= truth.t_s[-1])
    if not inside.any():
        return 0.0
    difference = wrap_angle(interpolate(truth, measurements.t_s[inside])[:, 2] - measurements.pose[inside, 2])
    return float(math.atan2(np.sin(difference).mean(), np.cos(difference).mean()))


def measurement_noise(measurements: Trajectory, truth: Trajectory) -> tuple[float, float, float]:
    """Std per axis of the measurements' errors against the truth (heading wrapped)."""
    inside = (measurements.t_s >= truth.t_s[0]) & (measurements.t_s <= truth.t_s[-1])
    true = interpolate(truth, measurements.t_s[inside])
    error = measurements.pose[inside] - true
    error[:, 2] = wrap_angle(error[:, 2])
    spread = np.sqrt(np.mean(error**2, axis=0))
    return (max(float(spread[0]), 1e-4), max(float(spread[1]), 1e-4), max(float(spread[2]), 1e-4))


def measurement_noise_from_jitter(measurements: Trajectory) -> tuple[float, float, float]:
    """Std per axis of the mocap's own noise, without a truth: x_{k+1} − 2x_k + x_{k−1} over evenly
    spaced samples has variance 6σ² for white noise (the motion adds a·dt², well under a
    millimetre at mocap rates), estimated robustly (1.4826 · median absolute value)."""
    t, pose = measurements.t_s, measurements.pose
    if len(t) < 3:
        raise MetricsError("fewer than 3 measurements: no jitter to estimate the measurement noise from")
    before, after = np.diff(t)[:-1], np.diff(t)[1:]
    step = float(np.median(np.diff(t)))
    even = (np.abs(after - before) < 0.1 * step) & (before < 1.5 * step)
    if even.sum() < 3:
        raise MetricsError("too few evenly spaced measurements to estimate the measurement noise from")
    second = pose[2:] - 2.0 * pose[1:-1] + pose[:-2]
    second[:, 2] = wrap_angle(wrap_angle(pose[2:, 2] - pose[1:-1, 2]) - wrap_angle(pose[1:-1, 2] - pose[:-2, 2]))
    spread = 1.4826 * np.median(np.abs(second[even]), axis=0) / math.sqrt(6.0)
    return (max(float(spread[0]), 1e-4), max(float(spread[1]), 1e-4), max(float(spread[2]), 1e-4))


@dataclass(frozen=True, slots=True)
class NoiseFit:
    noise: Noise
    before: Consistency
    after: Consistency
    objective: str  # "NEES" or "NIS"
    runs: int
    q_turn: float = 0.0
    q_drive: float = 0.0


def consistency_of(result: FilterResult, truth: Trajectory | None, window: tuple[float, float] | None) -> Consistency:
    """NEES of the rows against the truth (inside ``window``), or NIS of the updates without one."""
    return Consistency.of(consistency_values(result, truth, window))


def consistency_values(
    result: FilterResult, truth: Trajectory | None, window: tuple[float, float] | None
) -> np.ndarray:
    """The samples :func:`consistency_of` summarises."""
    return _values_scorer(result.t_s, result.status == StatusCode.PREDICTION, truth, window)(result)


def _nis_values(result: FilterResult, window: tuple[float, float] | None) -> np.ndarray:
    rows = result.status == StatusCode.UPDATE
    if window is not None:
        rows &= (result.t_s >= window[0]) & (result.t_s <= window[1])
    values: np.ndarray = result.nis[rows]
    return values


def _values_scorer(
    times: np.ndarray, predicted: np.ndarray, truth: Trajectory | None, window: tuple[float, float] | None
) -> Callable[[FilterResult], np.ndarray]:
    """The samples :func:`consistency_of` summarises, for many runs with the same rows
    (``times``; ``predicted``: the rows without a measurement), the truth interpolated once: NEES
    against ``truth``, or NIS without one."""
    if truth is None:
        return lambda result: _nis_values(result, window)
    rows = np.ones(len(times), dtype=bool)
    if window is not None:
        rows &= (times >= window[0]) & (times <= window[1])
    rows &= (times >= truth.t_s[0]) & (times <= truth.t_s[-1])
    if np.any(rows & predicted):
        rows &= predicted  # between measurements, as the estimate is used
    true = interpolate(truth, times[rows])
    return lambda result: nees(result.x[rows], result.P[rows], true)


def _score(c: Consistency) -> float:
    """Most samples inside the 95 % band first (the NEES of real odometry is heavy-tailed, so the
    best band coverage comes with a mean a little under 3), then the mean nearest 3."""
    if not c.n or not math.isfinite(c.mean) or c.mean <= 0:
        return math.inf
    return (1.0 - c.inside_fraction) + 0.02 * abs(math.log(c.mean / 3.0))


@dataclass(frozen=True, slots=True)
class NoiseRun:
    """One run of a noise tuning: its odometry as executed, its measurements, its own base
    configuration (its sensor timeout), a truth (or None: NIS) and the window it is scored in."""

    odometry: Odometry
    measurements: Trajectory
    base: FilterConfig
    truth: Trajectory | None
    window: tuple[float, float] | None = None


def tune_noise(
    odometry: Odometry,
    measurements: Trajectory,
    base: FilterConfig,
    r: tuple[float, float, float],
    truth: Trajectory | None,
    window: tuple[float, float] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> NoiseFit:
    """Q per axis (x = y, θ; per second) on a grid, R given: the most consistent filter.
    ``progress(done, total)`` is told after each filter run."""
    return tune_noise_pooled([NoiseRun(odometry, measurements, base, truth, window)], r, progress)


#: One point of the noise grid: (q_turn, q_drive, q_xy, q_θ).
GridPoint = tuple[float, float, float, float]


def noise_grid() -> list[GridPoint]:
    """Every point of the noise grid, in the order it is searched (ties go to the first)."""
    return [
        (float(q_turn), float(q_drive), float(q_xy), float(q_t))
        for q_turn in Q_TURN_GRID
        for q_drive in Q_DRIVE_GRID
        for q_xy in Q_GRID
        for q_t in Q_GRID
    ]


@dataclass(frozen=True, slots=True)
class GridJob:
    """Part of a noise grid to score on some runs (what one worker gets)."""

    runs: tuple[NoiseRun, ...]
    r: tuple[float, float, float]
    points: tuple[GridPoint, ...]


#: A scored grid point: (objective, point, consistency); lower objective is better.
Scored = tuple[float, GridPoint, Consistency]


def score_grid(job: GridJob, progress: Callable[[int, int], None] | None = None) -> list[Scored]:
    """Each point of ``job`` run on every run of it, its NEES (NIS unless every run has a truth)
    samples pooled and scored. The runs are prepared once: the same event times and odometry sums
    for every point, the truth at the scored rows interpolated once."""
    with_truth = all(run.truth is not None for run in job.runs)
    prepared: list[tuple[NoiseRun, PreparedRun, Callable[[FilterResult], np.ndarray]]] = []
    for run in job.runs:
        ready = prepare_batch(run.odometry, run.measurements, replace(run.base, q_mode=QMode.TIME))
        if ready is None:
            raise MetricsError("no measurements to tune the noise on")
        truth = run.truth if with_truth else None
        prepared.append((run, ready, _values_scorer(ready.times, ~ready.is_meas, truth, run.window)))
    scored: list[Scored] = []
    for done, point in enumerate(job.points, start=1):
        q_turn, q_drive, q_xy, q_t = point
        values = []
        for run, ready, scorer in prepared:
            config = replace(
                run.base, noise=Noise((q_xy, q_xy, q_t), job.r), q_mode=QMode.TIME, q_turn=q_turn, q_drive=q_drive
            )
            values.append(scorer(run_prepared(ready, config)))
        c = Consistency.of(np.concatenate(values))
        scored.append((_score(c), point, c))
        if progress is not None:
            progress(done, len(job.points))
    return scored


#: How a caller runs grid jobs elsewhere: ``map(score_grid, jobs)`` → their results, in order.
GridMap = Callable[[Callable[[GridJob], list[Scored]], list[GridJob]], list[list[Scored]]]


def tune_noise_pooled(
    runs: Sequence[NoiseRun],
    r: tuple[float, float, float],
    progress: Callable[[int, int], None] | None = None,
    grid_map: GridMap | None = None,
    chunks: int = 1,
) -> NoiseFit:
    """:func:`tune_noise` over several runs of one robot: every configuration of the grid runs on
    each, and the NEES (NIS, unless every run has a truth) samples of all are pooled. With
    ``grid_map`` the grid is cut into ``chunks`` jobs run by it (local processes, a cluster: see
    :func:`rollo.run.many.run_many`); the choice is the same, as the points keep their order."""
    before = consistency_before(runs)
    jobs = grid_jobs(runs, r, 1 if grid_map is None else chunks)
    if progress is not None:
        progress(0, len(noise_grid()))  # the grid starts (a worker's first answer comes with its whole share)
    if len(jobs) == 1 or grid_map is None:
        scored = [item for job in jobs for item in score_grid(job, progress)]
    else:
        scored = [item for part in grid_map(score_grid, jobs) for item in part]
    return chosen_noise(runs, r, before, scored)


def consistency_before(runs: Sequence[NoiseRun]) -> Consistency:
    """The runs' consistency under their own filter (the given Q, the fitted R): the "before"."""
    with_truth = all(run.truth is not None for run in runs)
    values = []
    for run in runs:
        result, _ = run_batch(run.odometry, run.measurements, run.base)
        values.append(consistency_values(result, run.truth if with_truth else None, run.window))
    return Consistency.of(np.concatenate(values))


def grid_jobs(runs: Sequence[NoiseRun], r: tuple[float, float, float], chunks: int) -> list[GridJob]:
    """The noise grid cut into ``chunks`` jobs (at most; in the grid's order)."""
    points = noise_grid()
    size = math.ceil(len(points) / max(1, chunks))
    return [GridJob(tuple(runs), r, tuple(points[k : k + size])) for k in range(0, len(points), size)]


def before_and_scored(job: GridJob) -> tuple[Consistency, list[Scored]]:
    """:func:`consistency_before` and :func:`score_grid` of one job, at once: what a process
    whose kernels are loaded does for a command that never loads them."""
    return consistency_before(job.runs), score_grid(job)


def chosen_noise(
    runs: Sequence[NoiseRun], r: tuple[float, float, float], before: Consistency, scored: Sequence[Scored]
) -> NoiseFit:
    """The noise of the grid's scores (in the grid's order): of the near-best (band coverage
    within a point of the best), the most cautious, since the run the parameters are used on
    next will not be easier than the one they were fitted on."""
    top = min(item[0] for item in scored)
    near = [item for item in scored if item[0] <= top + 0.01]
    best = max(near, key=lambda item: _caution_of(item[1]))
    q_turn, q_drive, q_xy, q_t = best[1]
    objective = "NEES" if all(run.truth is not None for run in runs) else "NIS"
    return NoiseFit(Noise((q_xy, q_xy, q_t), r), before, best[2], objective, len(scored), q_turn, q_drive)


def _caution_of(point: GridPoint) -> float:
    """How much process noise a grid point assumes (to prefer the cautious of equals)."""
    q_turn, q_drive, q_xy, q_t = point
    return q_xy * q_t + q_turn**2 + q_drive**2


#: Scales of the filter's fitted Q (x, y) and q_turn that :func:`tune_for_smoothing` tries.
SMOOTH_Q_SCALES = (0.7, 1.0, 1.4, 2.0, 2.8)
SMOOTH_Q_TURN_SCALES = (0.5, 1.0, 2.0)
#: The smoothed NEES must stay this much inside its 95 % band for a Q to be taken.
SMOOTH_MIN_INSIDE = 0.9


@dataclass(frozen=True, slots=True)
class SmoothingFit:
    """Q refined for the smoother: its position RMSE against the truth in the mocap's gaps (m)
    and its NEES, with the filter's Q and with the chosen one."""

    noise: Noise
    q_turn: float
    rmse_before_m: float
    rmse_after_m: float
    before: Consistency
    after: Consistency
    gap_rows: int  # rows the RMSE is over (0: no gaps, all rows)
    runs: int


def gap_rows(result: FilterResult, timeout_s: float) -> np.ndarray:
    """Rows more than ``timeout_s`` after the last measurement: inside the mocap's gaps."""
    measured = np.isfinite(result.z[:, 0])
    last = np.maximum.accumulate(np.where(measured, np.arange(len(result)), 0))
    gap: np.ndarray = result.t_s - result.t_s[last] > timeout_s
    return gap


def tune_for_smoothing(
    odometry: Odometry,
    measurements: Trajectory,
    fitted: FilterConfig,
    truth: Trajectory,
    window: tuple[float, float],
    progress: Callable[[int, int], None] | None = None,
) -> SmoothingFit:
    """The filter's fitted Q (``fitted``) scaled for the smoother: of :data:`SMOOTH_Q_SCALES` ×
    :data:`SMOOTH_Q_TURN_SCALES`, the one whose smoothed trajectory is nearest the truth inside
    the mocap's gaps in ``window`` (all rows if it has none) with its NEES inside the band for at
    least :data:`SMOOTH_MIN_INSIDE` of the rows. A filter's Q is chosen for the filter's
    consistency; the smoother, which sees both ends of a gap, can take more (or less) of it."""

    def evaluate(config: FilterConfig) -> tuple[float, Consistency, int]:
        forward, _, prediction = run_batch_predicted(odometry, measurements, config)
        smoothed, _ = smooth_run(odometry, measurements, config, (forward, prediction))
        rows = (forward.t_s >= max(window[0], truth.t_s[0])) & (forward.t_s <= min(window[1], truth.t_s[-1]))
        gaps = rows & gap_rows(forward, config.timeout_s)
        scored = gaps if gaps.any() else rows
        true = interpolate(truth, forward.t_s[scored])
        error = smoothed.pose[scored, :2] - true[:, :2]
        rmse = float(np.sqrt(np.mean(np.sum(error * error, axis=1)))) if scored.any() else math.inf
        values = nees(smoothed.pose[rows], smoothed.covariances[rows], interpolate(truth, forward.t_s[rows]))
        return rmse, Consistency.of(values), int(gaps.sum())

    q = fitted.noise.q
    total = len(SMOOTH_Q_SCALES) * len(SMOOTH_Q_TURN_SCALES)
    rmse_before, before, gaps = evaluate(fitted)
    best = (rmse_before, fitted, before)
    runs = 0
    for scale in SMOOTH_Q_SCALES:
        for turn_scale in SMOOTH_Q_TURN_SCALES:
            config = replace(
                fitted,
                noise=Noise((q[0] * scale, q[1] * scale, q[2]), fitted.noise.r),
                q_turn=fitted.q_turn * turn_scale,
            )
            rmse, c, _ = evaluate(config)
            runs += 1
            if progress is not None:
                progress(runs, total)
            if c.inside_fraction >= SMOOTH_MIN_INSIDE and rmse < best[0]:
                best = (rmse, config, c)
    rmse_after, chosen, after = best
    return SmoothingFit(chosen.noise, chosen.q_turn, rmse_before, rmse_after, before, after, gaps, runs)


__all__ = [
    "GridJob",
    "NoiseFit",
    "OdometryFit",
    "SmoothingFit",
    "before_and_scored",
    "chosen_noise",
    "consistency_before",
    "consistency_of",
    "consistency_values",
    "fit_heading_offset",
    "fit_odometry",
    "gap_rows",
    "grid_jobs",
    "heading_offset_against_truth",
    "measurement_noise",
    "measurement_noise_from_jitter",
    "score_grid",
    "tune_for_smoothing",
    "tune_noise",
    "tune_noise_pooled",
]

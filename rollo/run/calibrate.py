"""``rollo calibrate``: fit the odometry model and tune the filter on a run with ground truth.

Tool layer over :mod:`rollo.filter.fit`: the run's odometry (recorded wheel speeds), its
measurements (mocap) and a truth (the recording's, a truth file, or the mocap itself) in; a
:class:`~rollo.filter.params.Params` and the evidence (residuals, consistency before and after)
out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rollo.errors import RolloError
from rollo.filter.batch import warm_up
from rollo.filter.fit import (
    GridJob,
    NoiseFit,
    NoiseRun,
    OdometryFit,
    Scored,
    SmoothingFit,
    fit_heading_offset,
    fit_odometry_pooled,
    heading_offset_against_truth,
    measurement_noise,
    measurement_noise_from_jitter,
    noise_grid,
    tune_for_smoothing,
    tune_noise_pooled,
)
from rollo.filter.model import Noise
from rollo.filter.ordered import sensor_timeout_s, stream_rate_hz
from rollo.filter.params import Params, filter_config
from rollo.filter.types import FilterConfig, QMode
from rollo.metrics.association import MetricsError
from rollo.mocap.preprocess import DEFAULT_RATE_HZ, preprocess
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.process.pool import WorkerPool
from rollo.record import paths
from rollo.record.inputs import recorded_mocap, recorded_odometry
from rollo.record.reader import read_recording
from rollo.robot.kinematics import AXLE_LENGTH_M
from rollo.run.many import Cluster, run_many


class CalibrationError(RolloError):
    """The run cannot be calibrated (no odometry, no truth, too short)."""


#: A parameter file's suffix (what ``--params`` takes).
PARAMS_SUFFIX = ".toml"


def check_calibration(runs: int, output: Path, truth: Path | None, smooth: bool) -> None:
    """What a calibration of ``runs`` recordings (pooled when more than one) refuses before any
    work: a parameter file not named .toml, one truth or a smoother's tuning for several runs."""
    if output.suffix != PARAMS_SUFFIX:
        raise CalibrationError(f"-o {output}: a parameter file ends in {PARAMS_SUFFIX}")
    if truth is not None and runs > 1:
        raise CalibrationError("--truth is one run's: with several recordings each is fitted against its own truth")
    if smooth and runs > 1:
        raise CalibrationError("--smooth tunes one run's smoother: give it one recording")


@dataclass(frozen=True, slots=True)
class Workers:
    """Where the noise grid runs: ``processes`` local processes (``pool``: those, already
    started, see :func:`started_workers`), or the Dask cluster at ``scheduler``; the grid is cut
    into :data:`CHUNKS_PER_WORKER` jobs per worker."""

    processes: int = 1
    scheduler: Cluster | None = None
    pool: WorkerPool | None = None


@contextmanager
def started_workers(processes: int, scheduler: Cluster | None) -> Iterator[Workers]:
    """Workers for calibrations: with N local processes, this one and N − 1 that start now and
    load the filter's kernels while the runs are read and their odometry fitted, so that they are
    ready for the grid (a process takes about 1 s to start, about what half a grid takes)."""
    if processes <= 1 or scheduler is not None:
        yield Workers(processes, scheduler)
        return
    with WorkerPool(processes - 1, warm_up, with_this_process=True) as pool:
        yield Workers(processes, None, pool)


#: The calibration's filter runs on this grid (s) between measurements too, to score them.
CALIBRATION_GRID_S = 0.1


def calibration_filter() -> FilterConfig:
    """The filter a calibration starts from (its noise is what it tunes)."""
    return filter_config(grid_s=CALIBRATION_GRID_S)


#: ``--jobs``' default is the cores, at most this many: a worker costs about 1 s of a core to start
#: and 150–190 MB (numba, the runs), and a whole grid is 2–10 s of work: more would cost more than they save.
MOST_DEFAULT_PROCESSES = 4

#: Jobs per worker: enough to even out their lengths, few enough that each job's preparation
#: (the runs' event times and sums, made again in every job) stays small.
CHUNKS_PER_WORKER = 1


def _tune(
    runs: list[NoiseRun],
    r: tuple[float, float, float],
    progress: Callable[[int, int], None] | None,
    workers: Workers | None,
) -> NoiseFit:
    if workers is None or (workers.processes <= 1 and workers.scheduler is None):
        return tune_noise_pooled(runs, r, progress)

    def grid_map(work: Callable[[GridJob], list[Scored]], jobs: list[GridJob]) -> list[list[Scored]]:
        return run_many(work, jobs, workers.processes, _in_points(progress, jobs), workers.scheduler, workers.pool)

    chunks = CHUNKS_PER_WORKER * (workers.processes if workers.scheduler is None else 2)
    return tune_noise_pooled(runs, r, progress, grid_map, chunks)


def _in_points(progress: Callable[[int, int], None] | None, jobs: list[GridJob]) -> Callable[[int, int], None] | None:
    """``progress`` in grid points, told as jobs (of ``jobs``' size) are done."""
    if progress is None:
        return None
    total, size = len(noise_grid()), len(jobs[0].points)
    return lambda done, _: progress(min(done * size, total), total)


@dataclass(frozen=True, slots=True)
class Calibration:
    params: Params
    odometry: OdometryFit
    noise: NoiseFit
    truth_label: str
    window: tuple[float, float]
    smoothing: SmoothingFit | None = None  # Q refined for the smoother (calibrate --smooth)

    def report(self) -> str:
        o, n = self.odometry, self.noise
        p = self.params.odometry
        assert self.params.noise is not None
        q, r = n.noise.q, n.noise.r  # the filter's; --smooth's own Q is on its line
        r_source = "against the truth" if n.objective == "NEES" else "from the mocap's jitter"
        lines = [
            f"fitted on {self.window[1] - self.window[0]:.0f} s against {self.truth_label}"
            f" ({o.windows} windows of 1 s):",
            f"  speed scale {p.speed_scale:.4f} ({p.speed_per_turn * 1e3:+.1f} mm/s per rad/s turned),"
            f" turn-rate scale {p.turn_scale:.4f}, curve"
            f" {math.degrees(p.turn_per_m):.2f}°/m, lag {p.lag_s * 1e3 + 0.0:.0f} ms, mocap heading offset"
            f" {math.degrees(p.heading_offset_rad):.2f}°",
            f"  as Rollo's UMBmark errors: wheel radius ratio E_d {p.rollo_wheels()[0]:.4f},"
            f" effective axle length {p.rollo_wheels()[1] * 1e3:.2f} mm (on Rollo's wheel model, a"
            f" {AXLE_LENGTH_M * 1e3:.1f} mm axle: another robot's commands read as that model's)"
            if p.turn_scale > 0
            else "  (a turn-rate scale ≤ 0 has no UMBmark reading)",
            f"  residual per window: forward {o.rms_before[0] * 1e3:.1f} → {o.rms_after[0] * 1e3:.1f} mm,"
            f" heading {math.degrees(o.rms_before[1]):.2f} → {math.degrees(o.rms_after[1]):.2f}°",
            f"  R (std, {r_source}): x {r[0] * 1e3:.1f} mm,"
            f" y {r[1] * 1e3:.1f} mm, θ {math.degrees(r[2]):.2f}°;"
            f" Q (std per √s): x/y {q[0] * 1e3:.1f} mm, θ {math.degrees(q[2]):.2f}°; per √rad turned"
            f" {math.degrees(n.q_turn):.2f}°, per √m driven {n.q_drive * 1e3:.0f} mm ({n.runs} filter runs)",
            f"  consistency ({n.objective}), the given Q → fitted: mean {n.before.mean:.2f} →"
            f" {n.after.mean:.2f} (3 is consistent),"
            f" inside the 95 % band {n.before.inside_fraction * 100:.1f} → {n.after.inside_fraction * 100:.1f} %",
        ]
        if self.smoothing is not None:
            f = self.smoothing
            where = f"in the mocap's gaps ({f.gap_rows} rows)" if f.gap_rows else "(no mocap gaps: all rows)"
            lines.append(
                f"  for the smoother: Q x/y {self.params.noise.q[0] * 1e3:.1f} mm per √s, per √rad turned"
                f" {math.degrees(self.params.q_turn):.2f}°; smoothed position RMSE {where}"
                f" {f.rmse_before_m * 1e3:.1f} → {f.rmse_after_m * 1e3:.1f} mm, NEES inside the band"
                f" {f.before.inside_fraction * 100:.1f} → {f.after.inside_fraction * 100:.1f} %"
                f" ({f.runs} smoother runs)"
            )
        return "\n".join(lines)


def calibrate_arrays(
    odometry: Odometry,
    measurements: Trajectory,
    truth: Trajectory | None,
    window: tuple[float, float],
    base: FilterConfig,
    truth_label: str = "the truth",
    progress: Callable[[int, int], None] | None = None,
    smooth: bool = False,
    workers: Workers | None = None,
) -> Calibration:
    """Fit inside ``window`` (s): odometry against the truth (or the measurements without one),
    the mocap heading offset, R against the truth, then Q for consistency."""
    if smooth and truth is None:  # before the work
        raise CalibrationError("--smooth tunes Q against a truth, and this run has none (give --truth FILE)")
    fit = _fit([RunInputs(None, odometry, measurements, truth, truth_label, window, base)], progress, workers)
    calibration = Calibration(fit.params, fit.odometry, fit.noise, truth_label, window)
    if not smooth or truth is None:
        return calibration
    n = fit.noise
    filter_config = replace(base, noise=n.noise, q_mode=QMode.TIME, q_turn=n.q_turn, q_drive=n.q_drive)
    return for_smoothing(calibration, fit.executed[0], fit.corrected[0], truth, filter_config)


def for_smoothing(
    calibration: Calibration, executed: Odometry, measurements: Trajectory, truth: Trajectory, fitted: FilterConfig
) -> Calibration:
    """``calibration`` with its Q refined for the smoother (:func:`tune_for_smoothing`), on the
    odometry as executed and the measurements with the heading offset applied."""
    smoothing = tune_for_smoothing(executed, measurements, fitted, truth, calibration.window)
    params = replace(calibration.params, noise=smoothing.noise, q_turn=smoothing.q_turn)
    return replace(calibration, params=params, smoothing=smoothing)


@dataclass(frozen=True, slots=True)
class RunInputs:
    """What a calibration reads of one recording."""

    path: Path | None  # None: arrays handed in (errors then name no file)
    odometry: Odometry
    measurements: Trajectory
    truth: Trajectory | None
    truth_label: str
    window: tuple[float, float]
    base: FilterConfig  # with the sensor timeout of the run's mocap rate


def calibrate_recording(
    path: Path,
    truth_file: Path | None,
    fraction: float,
    base: FilterConfig,
    progress: Callable[[int, int], None] | None = None,
    smooth: bool = False,
    workers: Workers | None = None,
) -> Calibration:
    """Calibrate on the first ``fraction`` of a recording's run, with the sensor timeout of its
    mocap rate (``smooth``: Q refined for ``rollo replay --smooth``)."""
    run = load_run(path, truth_file, fraction, base)
    return calibrate_arrays(
        run.odometry, run.measurements, run.truth, run.window, run.base, run.truth_label, progress, smooth, workers
    )


#: What a calibration reads of a recording: its inputs and its truth (the rest is not decoded).
CALIBRATION_ENTITIES = (
    paths.WHEEL_SPEEDS,
    paths.MOCAP_POSE,
    paths.TRUTH_POSE,
)


def load_run(path: Path, truth_file: Path | None, fraction: float, base: FilterConfig) -> RunInputs:
    """A recording's odometry, preprocessed mocap, truth and calibration window (its first
    ``fraction``)."""
    from rollo.run.eval import EvalError, load_truth

    recording = read_recording(path, entities=CALIBRATION_ENTITIES)
    odometry, mocap = recorded_odometry(recording), recorded_mocap(recording)
    if odometry is None:
        raise CalibrationError(f"{path}: no wheel speeds (odometry) in the recording")
    if mocap is None:
        raise CalibrationError(f"{path}: no mocap in the recording")
    measurements = preprocess(mocap.t_s, mocap.pose, rate_hz=DEFAULT_RATE_HZ)
    base = replace(base, timeout_s=sensor_timeout_s(stream_rate_hz(measurements.t_s, DEFAULT_RATE_HZ)))
    truth: Trajectory | None
    try:  # the mocap is what is fitted against it, not a truth
        truth, label = load_truth(recording, truth_file, mocap_as_truth=False)
    except EvalError as exc:
        if truth_file is not None:  # a truth asked for and not read is an error, not the mocap
            raise CalibrationError(str(exc)) from None
        truth, label = None, "the mocap (no separate truth)"
    start = float(max(odometry.t_s[0], measurements.t_s[0]))
    end = float(min(odometry.t_s[-1], measurements.t_s[-1]))
    window = (start, start + fraction * (end - start))
    return RunInputs(path, odometry, measurements, truth, label, window, base)


@dataclass(frozen=True, slots=True)
class PooledCalibration:
    """One robot's parameters fitted on several runs together, and each run's residuals."""

    calibration: Calibration
    runs: tuple[tuple[Path | None, OdometryFit], ...]

    def report(self) -> str:
        lines = [self.calibration.report(), f"  each run under the pooled fit ({len(self.runs)} runs):"]
        width = max(len(str(path)) for path, _ in self.runs)
        for path, fit in self.runs:
            lines.append(
                f"    {path!s:<{width}}  {fit.windows:>5} windows, residual forward"
                f" {fit.rms_before[0] * 1e3:.1f} → {fit.rms_after[0] * 1e3:.1f} mm, heading"
                f" {math.degrees(fit.rms_before[1]):.2f} → {math.degrees(fit.rms_after[1]):.2f}°"
            )
        return "\n".join(lines)


def calibrate_pooled(
    runs: list[RunInputs], progress: Callable[[int, int], None] | None = None, workers: Workers | None = None
) -> PooledCalibration:
    """One robot's odometry and noise fitted on all ``runs`` together (see :func:`_fit`)."""
    fit = _fit(runs, progress, workers)
    labels = sorted({run.truth_label for run in runs})
    seconds = sum(run.window[1] - run.window[0] for run in runs)
    calibration = Calibration(
        fit.params, fit.odometry, fit.noise, f"{', '.join(labels)} ({len(runs)} runs pooled)", (0.0, seconds)
    )
    return PooledCalibration(calibration, tuple((run.path, each) for run, each in zip(runs, fit.each, strict=True)))


@dataclass(frozen=True, slots=True)
class _Fit:
    """What :func:`_fit` finds, and the runs' odometry as executed and measurements corrected."""

    params: Params
    odometry: OdometryFit
    each: list[OdometryFit]
    noise: NoiseFit
    executed: list[Odometry]
    corrected: list[Trajectory]


def _fit(runs: Sequence[RunInputs], progress: Callable[[int, int], None] | None, workers: Workers | None) -> _Fit:
    """Fit inside each run's window: odometry against the truth (or the measurements without one)
    with all runs' windows in one least-squares problem, one mocap heading offset (the runs'
    circular mean, weighted by their measurements), one R against the truth (their pooled
    variance), then Q for consistency on the NEES samples of all runs at once."""

    def named(run: RunInputs, text: str) -> str:
        return text if run.path is None else f"{run.path}: {text}"

    for run in runs:
        if len(_inside(run.measurements, run.window)) < 5:
            raise CalibrationError(named(run, "fewer than 5 measurements in the calibration window"))
    references = [run.truth if run.truth is not None else _inside(run.measurements, run.window) for run in runs]
    try:
        whole, each = fit_odometry_pooled(
            [(run.odometry, reference, run.window) for run, reference in zip(runs, references, strict=True)]
        )
    except MetricsError as exc:
        raise CalibrationError(str(exc)) from None
    fitted = whole.params
    executed = [fitted.apply(run.odometry) for run in runs]  # the heading offset below does not change it
    sin_sum = cos_sum = 0.0
    for run, odometry, reference in zip(runs, executed, references, strict=True):
        window_meas = _inside(run.measurements, run.window)
        if run.truth is not None:
            offset = heading_offset_against_truth(window_meas, run.truth)
        else:  # the lab: the rigid body against the direction of travel
            offset = fit_heading_offset(odometry, reference)
        sin_sum += len(window_meas.t_s) * math.sin(offset)
        cos_sum += len(window_meas.t_s) * math.cos(offset)
    offset = math.atan2(sin_sum, cos_sum)
    fitted = replace(fitted, heading_offset_rad=offset)
    corrected = [Trajectory(run.measurements.t_s, run.measurements.pose + np.array([0.0, 0.0, offset])) for run in runs]
    variances, counts = [], []
    for run, poses in zip(runs, corrected, strict=True):
        window_corrected = _inside(poses, run.window)
        try:
            r_run = (
                measurement_noise(window_corrected, run.truth)
                if run.truth is not None
                else measurement_noise_from_jitter(window_corrected)
            )
        except MetricsError as exc:
            raise CalibrationError(named(run, str(exc))) from None
        variances.append(np.square(r_run))
        counts.append(len(window_corrected.t_s))
    pooled_r = np.sqrt(np.average(np.array(variances), axis=0, weights=np.array(counts, dtype=float)))
    r = (float(pooled_r[0]), float(pooled_r[1]), float(pooled_r[2]))
    # the consistency "before" is the given Q with the fitted R, on the fitted odometry
    noise_runs = [
        NoiseRun(odometry, poses, replace(run.base, noise=Noise(run.base.noise.q, r)), run.truth, run.window)
        for run, odometry, poses in zip(runs, executed, corrected, strict=True)
    ]
    noise_fit = _tune(noise_runs, r, progress, workers)
    params = Params(fitted, noise_fit.noise, QMode.TIME, noise_fit.q_turn, noise_fit.q_drive)
    return _Fit(params, whole, each, noise_fit, executed, corrected)


def _inside(poses: Trajectory, window: tuple[float, float]) -> Trajectory:
    return poses.select((poses.t_s >= window[0]) & (poses.t_s <= window[1]))


__all__ = [
    "MOST_DEFAULT_PROCESSES",
    "Calibration",
    "CalibrationError",
    "PooledCalibration",
    "RunInputs",
    "Workers",
    "calibrate_arrays",
    "calibrate_pooled",
    "calibrate_recording",
    "for_smoothing",
    "load_run",
    "started_workers",
]

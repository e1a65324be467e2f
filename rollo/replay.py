"""``rollo replay``: the filter re-run on recorded data, columnar from file to recording.

Inputs so far: ``rollo-ekf-run`` (the original's ``ekf_runs_280216`` files). The logged estimate
in those files is the regression oracle: :func:`compare` matches rows by stamp and reports
coverage and mean errors, and :func:`choose_loop_phase` finds the original's unknown loop delay.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import rerun as rr

from rollo.blueprints import blueprint_for
from rollo.errors import RolloError
from rollo.filter.model import Noise, steady_state_variance, wrap_angle
from rollo.filter.seed import FilterResult, Measurements, Odometry, SeedInit, dead_reckoning, run_seed
from rollo.formats.rollo2016 import EkfRun, Series, measurements, odometry_from_odom, read_ekf_run
from rollo.formats.tum import write_tum
from rollo.record import paths
from rollo.record.ellipse import DEFAULT_K_SIGMA
from rollo.record.filter_log import log_filter
from rollo.record.recorder import blueprint_path, prepare_output

FORMATS = ("rollo-ekf-run",)
TIMINGS = ("seed",)
INITS = ("logged", "first")
#: The 2016 runs carry times relative to their first sample; on the recording's timeline they
#: start at the day they were recorded (2016-02-28, 00:00 UTC), since the hour is not known.
EKF_RUN_EPOCH_S = datetime(2016, 2, 28, tzinfo=UTC).timestamp()
#: Loop phases tried by ``--loop-phase auto`` (s): [0, 0.1) in 1 ms steps.
PHASE_GRID_S = np.arange(0.0, 0.1, 0.001)
#: A logged estimate counts as reproduced at a stamp when an update has that stamp (s).
STAMP_MATCH_S = 1e-6
REQUIRED_COVERAGE = 0.85

Report = Callable[[str], None]


class ReplayError(RolloError):
    """A replay asked for something the input cannot give."""


@dataclass(frozen=True, slots=True)
class ReplaySettings:
    input: Path
    format: str = "rollo-ekf-run"
    timing: str = "seed"
    q: tuple[float, float, float] | None = None  # None: from the file name, else 0.1
    r: tuple[float, float, float] | None = None
    init: str = "logged"
    loop_phase_s: float | None = None  # None: auto
    meas_offset_s: float = 0.0
    output: Path | None = None
    tum: Path | None = None
    k_sigma: float = DEFAULT_K_SIGMA


@dataclass(frozen=True, slots=True)
class Comparison:
    """How well a result reproduces a logged estimate."""

    matched: int
    logged: int
    mean_position_error_m: float
    mean_heading_error_rad: float
    max_position_error_m: float

    @property
    def coverage(self) -> float:
        return self.matched / self.logged if self.logged else 0.0

    def describe(self) -> str:
        return (
            f"reproduced {self.matched}/{self.logged} logged estimates ({100 * self.coverage:.0f} %):"
            f" mean position error {self.mean_position_error_m * 1e3:.4f} mm"
            f" (max {self.max_position_error_m * 1e3:.4f} mm),"
            f" mean heading error {self.mean_heading_error_rad * 1e3:.4f} mrad"
        )


@dataclass(frozen=True, slots=True)
class ReplayOutcome:
    result: FilterResult
    loop_phase_s: float
    noise: Noise
    comparison: Comparison | None
    output: Path | None
    tum: Path | None


def compare(result: FilterResult, logged: Series, *, skip_first: bool = True) -> Comparison:
    """Match updates to logged estimates by stamp; errors over the matched ones. With
    ``skip_first`` the first logged row (the one a ``--init logged`` run starts from) is not counted."""
    logged_t, logged_x = (logged.t_s[1:], logged.xyz[1:]) if skip_first else (logged.t_s, logged.xyz)
    if not len(result) or not len(logged_t):
        return Comparison(0, len(logged_t), np.nan, np.nan, np.nan)
    index = np.clip(np.searchsorted(result.t_s, logged_t), 0, len(result) - 1)
    candidates = np.stack([index, np.clip(index - 1, 0, len(result) - 1)])
    gaps = np.abs(result.t_s[candidates] - logged_t)
    best = candidates[np.argmin(gaps, axis=0), np.arange(len(logged_t))]
    matched = np.abs(result.t_s[best] - logged_t) <= STAMP_MATCH_S
    if not matched.any():
        return Comparison(0, len(logged_t), np.nan, np.nan, np.nan)
    est, ref = result.x[best[matched]], logged_x[matched]
    position = np.hypot(est[:, 0] - ref[:, 0], est[:, 1] - ref[:, 1])
    heading = np.abs(est[:, 2] - ref[:, 2])
    return Comparison(
        int(matched.sum()), len(logged_t), float(position.mean()), float(heading.mean()), float(position.max())
    )


def _score(comparison: Comparison) -> tuple[bool, float]:
    error = comparison.mean_position_error_m
    return (comparison.coverage < REQUIRED_COVERAGE, error if np.isfinite(error) else np.inf)


def choose_loop_phase(
    odometry: Odometry, meas: Measurements, noise: Noise, init: SeedInit, logged: Series
) -> tuple[float, FilterResult, Comparison]:
    """The loop delay in [0, 0.1) s that best reproduces the logged estimate: enough coverage
    first, then the smallest mean position error."""
    best: tuple[tuple[bool, float], float, FilterResult, Comparison] | None = None
    for phase in PHASE_GRID_S:
        result = run_seed(odometry, meas, noise, init, float(phase))
        comparison = compare(result, logged)
        score = _score(comparison)
        if best is None or score < best[0]:
            best = (score, float(phase), result, comparison)
    assert best is not None
    return best[1], best[2], best[3]


def noise_for(settings: ReplaySettings, run: EkfRun) -> Noise:
    default_q = run.q if run.q is not None else 0.1
    default_r = run.r if run.r is not None else 0.1
    return Noise(settings.q or (default_q,) * 3, settings.r or (default_r,) * 3)


def seed_init(settings: ReplaySettings, run: EkfRun, meas: Measurements, noise: Noise) -> SeedInit:
    if settings.init == "logged":
        variance = [steady_state_variance(q, r) for q, r in zip(noise.q, noise.r, strict=True)]
        return SeedInit(float(run.ekf.t_s[0]), run.ekf.xyz[0].copy(), np.diag(variance))
    # the original: x0 = first measurement, P0 = I
    return SeedInit(float(meas.t_s[0]), meas.xyz[0].copy(), np.eye(3))


def run_replay(settings: ReplaySettings, report: Report) -> ReplayOutcome:
    if settings.format not in FORMATS:
        raise ReplayError(f"format {settings.format!r} is not supported yet (supported: {', '.join(FORMATS)})")
    if settings.timing not in TIMINGS:
        raise ReplayError(f"timing {settings.timing!r} is not available yet (available: {', '.join(TIMINGS)})")
    output = prepare_output(settings.output) if settings.output is not None else None
    run = read_ekf_run(settings.input)
    odometry = odometry_from_odom(run.odom)
    meas = measurements(run.meas, settings.meas_offset_s)
    noise = noise_for(settings, run)
    init = seed_init(settings, run, meas, noise)
    if settings.loop_phase_s is None:
        phase, result, comparison = choose_loop_phase(odometry, meas, noise, init, run.ekf)
        report(f"loop phase: auto → {phase * 1e3:.0f} ms after each wheel-speed stamp")
    else:
        phase = settings.loop_phase_s
        result = run_seed(odometry, meas, noise, init, phase)
        comparison = compare(result, run.ekf)
    report(
        f"{run.name}: {len(result)} updates, timing seed, q {'/'.join(f'{v:g}' for v in noise.q)},"
        f" r {'/'.join(f'{v:g}' for v in noise.r)}, init {settings.init}"
    )
    report(comparison.describe())
    if settings.tum is not None:
        try:
            write_tum(settings.tum, result.t_s, result.x[:, 0], result.x[:, 1], wrap_angle(result.x[:, 2]))
        except OSError as exc:
            raise ReplayError(f"cannot write {settings.tum}: {exc.strerror or exc}") from None
    if output is not None:
        _record(output, settings, run, result, odometry, init, phase, comparison)
    return ReplayOutcome(result, phase, noise, comparison, output, settings.tum)


def _record(
    output: Path,
    settings: ReplaySettings,
    run: EkfRun,
    result: FilterResult,
    odometry: Odometry,
    init: SeedInit,
    phase: float,
    comparison: Comparison,
) -> None:
    xy = result.x[:, :2] if len(result) else run.ekf.xyz[:, :2]
    centre = (xy.min(axis=0) + xy.max(axis=0)) / 2.0
    extent = max(float(np.ptp(xy[:, 0])), float(np.ptp(xy[:, 1])), 0.1) * 1.5
    blueprint = blueprint_for(paths.APP_REPLAY, (float(centre[0]), float(centre[1]), extent))
    blueprint.save(paths.APP_REPLAY, str(blueprint_path(output)))
    rec = rr.RecordingStream(paths.APP_REPLAY)
    rec.save(str(output), default_blueprint=blueprint)
    try:
        rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        epoch = EKF_RUN_EPOCH_S

        def shifted(r: FilterResult) -> FilterResult:
            return FilterResult(r.t_s + epoch, r.x, r.P, r.z, r.innovation, r.nis, r.accepted)

        t_dr, dr = dead_reckoning(odometry, init.x, init.t_s)
        log_filter(rec, shifted(result), (t_dr + epoch, dr), (run.ekf.t_s + epoch, run.ekf.xyz), settings.k_sigma)
        rec.set_time(paths.TIMELINE, timestamp=epoch + float(init.t_s))
        rec.log(
            paths.EVENTS,
            rr.TextLog(
                f"replay of {run.name}: timing seed, loop phase {phase * 1e3:.0f} ms, init {settings.init};"
                f" {comparison.describe()}"
            ),
        )
    finally:
        rec.flush()
        rec.disconnect()

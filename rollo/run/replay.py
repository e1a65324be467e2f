"""``rollo replay``: the filter re-run on recorded data, columnar from file to recording.

Inputs: ``rollo-ekf-run`` (the original's ``ekf_runs_280216`` files) and ``rrd`` (rollo's own
recordings: the modelled wheel speeds and the mocap samples, through the preprocessor). The
logged estimate of an EKF run is the regression oracle: :func:`compare` matches rows by stamp and
reports coverage and mean errors, and :func:`choose_loop_phase` finds the original's unknown loop
delay. For a simulated rollo recording the comparison is against the simulator's truth.

Rerun is imported only once a replay runs (:func:`run_replay`), after the ordered filter's
process is forked: numba's kernels load there while this process imports Rerun and reads.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from enum import StrEnum
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rollo.errors import RolloError
from rollo.filter.batch import warm_up
from rollo.filter.gate import DEFAULT_GATE_PROBABILITY
from rollo.filter.model import Noise, steady_state_variance
from rollo.filter.ordered import sensor_timeout_s, stream_rate_hz
from rollo.filter.params import Params, filter_config
from rollo.filter.seed import SeedInit, dead_reckoning, dead_reckoning_held, run_seed
from rollo.filter.smoother import offline_run
from rollo.filter.types import FilterConfig, FilterEvent, FilterResult, Init, QMode, Timing, outage_spans
from rollo.formats.inputs import (
    BagTopics,
    InputFormat,
    MocapPreprocessing,
    Reference,
    ReplayInput,
    SyntheticMocap,
    clean_input,
    ekf_run_input,
    mocap_log_input,
    mrclam_input,
    rosbag_input,
)
from rollo.formats.mrclam import ROBOT_IDS
from rollo.formats.tum import write_tum
from rollo.io.files import check_output, refuse_input_as_output
from rollo.metrics.association import MetricsError
from rollo.metrics.consistency import Consistency, tuning_advice
from rollo.metrics.scoring import Score, nees_of, score, truth_is_fused
from rollo.mocap.preprocess import DEFAULT_RATE_HZ, DEFAULT_SAMPLESIZE, PreprocessMode, decimated
from rollo.numerics.angles import wrap_angle
from rollo.numerics.availability import Availability
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.process import Child, Worker
from rollo.record import paths
from rollo.record.ellipse import DEFAULT_K_SIGMA
from rollo.record.timeline import Timelines
from rollo.run import Report
from rollo.sim.robot import SimSamples

if TYPE_CHECKING:  # Rerun's modules: imported when a replay runs (see the module's doc)
    from rollo.record.reader import Recording
    from rollo.record.sink import RecordingSink
    from rollo.run.recording import BlueprintFor, Recorder

#: MRCLAM replays have estimate rows on this grid (s) between measurements too, to score them.
MRCLAM_GRID_S = 0.1
#: Loop phases tried by ``--loop-phase auto`` (s): [0, 0.1) in 1 ms steps.
PHASE_GRID_S = np.arange(0.0, 0.1, 0.001)
#: A logged estimate counts as reproduced at a stamp when an update has that stamp (s).
STAMP_MATCH_S = 1e-6
REQUIRED_COVERAGE = 0.85


class ReplayError(RolloError):
    """A replay asked for something the input cannot give."""


def _choice(kind: type[StrEnum], value: str, what: str, verb: str) -> StrEnum:
    try:
        return kind(value)
    except ValueError:
        raise ReplayError(f"{what} {value!r} is not {verb} ({verb}: {', '.join(kind)})") from None


@dataclass(frozen=True, slots=True)
class ReplaySettings:
    input: Path
    format: InputFormat = InputFormat.EKF_RUN
    timing: Timing = Timing.ORDERED
    q: tuple[float, float, float] | None = None  # None: from the file name, else 0.1
    r: tuple[float, float, float] | None = None
    init: Init | None = None  # None: the logged estimate's first pose for a 2016 run, else the first measurement
    loop_phase_s: float | None = None  # None: auto
    meas_offset_s: float | None = None  # None: 0
    output: Path | None = None
    tum: Path | None = None
    k_sigma: float = DEFAULT_K_SIGMA
    gate_probability: float | None = DEFAULT_GATE_PROBABILITY
    q_mode: QMode | None = None  # None: the --params file's, else the default
    #: the mocap's rate (Hz): a recording's preprocessor, MRCLAM's decimated Vicon, a bag's pose
    #: topic decimated to it; None: 25 Hz, and a bag's poses at their own rate
    mocap_rate_hz: float | None = None
    # an option left None was not given: it is refused only when given for another format
    mocap_mode: PreprocessMode | None = None  # None: latest
    samplesize: int | None = None  # None: DEFAULT_SAMPLESIZE
    mocap_yaw_offset_rad: float | None = None  # None: 0
    command: str | None = None  # rollo-mocap-log: the command held through the log
    robot_id: int | None = None  # mrclam (None: 1)
    mocap_noise: tuple[float, float] | None = None  # mrclam: σ of the decimated Vicon poses (m, rad); None: 0, 0
    outage: tuple[float, float] | None = None  # mrclam: (every, length) s, mocap withheld mid-period
    seed: int | None = None  # mrclam: noise seed (None: 0)
    params: Params | None = None  # fitted odometry and noise (rollo calibrate)
    bag: BagTopics = field(default_factory=BagTopics)  # rosbag: which topics are what
    smooth: bool = False  # ordered timing: an RTS smoother over the run (recorded beside, its --tum)
    blueprint: BlueprintFor | None = None  # the recording's layout, from the command

    def __post_init__(self) -> None:
        # modes are checked once, here: the rest of the run compares enum members
        object.__setattr__(self, "format", _choice(InputFormat, self.format, "format", "supported"))
        object.__setattr__(self, "timing", _choice(Timing, self.timing, "timing", "available"))
        init = self.init or (Init.LOGGED if self.format == InputFormat.EKF_RUN else Init.FIRST)
        object.__setattr__(self, "init", _choice(Init, init, "init", "available"))
        if self.mocap_mode is not None:
            object.__setattr__(self, "mocap_mode", _choice(PreprocessMode, self.mocap_mode, "mocap mode", "available"))
        if self.samplesize is not None and self.samplesize < 1:
            raise ReplayError(f"--samplesize must be at least 1, got {self.samplesize}")
        if self.robot_id is not None and self.robot_id not in ROBOT_IDS:
            raise ReplayError(f"--robot-id must be {ROBOT_IDS[0]}..{ROBOT_IDS[-1]}, got {self.robot_id}")
        rate = self.mocap_rate_hz
        if rate is not None and not (math.isfinite(rate) and rate > 0):
            raise ReplayError(f"the mocap rate must be a positive number of Hz, not {rate:g}")
        noise_m, noise_rad = self.mocap_noise or (0.0, 0.0)
        if not (noise_m >= 0 and noise_rad >= 0):
            raise ReplayError(f"--vicon-noise must not be negative, got {noise_m:g},{math.degrees(noise_rad):g}")
        if self.outage is not None and not 0 < self.outage[1] < self.outage[0]:
            raise ReplayError(f"--vicon-outage needs 0 < LENGTH < EVERY, got {self.outage[0]:g},{self.outage[1]:g}")
        if self.smooth and self.timing == Timing.SEED:
            raise ReplayError("--smooth needs --timing ordered (the smoother runs over the ordered filter)")
        self._refuse_what_does_not_apply()
        is_dir = self.input.is_dir() and self.format != InputFormat.ROSBAG  # a ROS 2 bag is a folder
        if is_dir != (self.format == InputFormat.MRCLAM):
            folder = f"{self.input} is a folder: give --format mrclam"
            raise ReplayError(folder if is_dir else "--format mrclam takes a dataset folder")

    def _refuse_what_does_not_apply(self) -> None:
        """An option given for another format or timing is an error naming where it applies,
        not a setting silently ignored (an option not None was given, even at its default)."""
        everywhere_but_2016 = tuple(f for f in InputFormat if f != InputFormat.EKF_RUN)
        preprocessed = (InputFormat.RRD, InputFormat.MOCAP_LOG)
        rules: list[tuple[str, bool, tuple[InputFormat, ...]]] = [
            ("--command", self.command is not None, (InputFormat.MOCAP_LOG,)),
            ("--robot-id", self.robot_id is not None, (InputFormat.MRCLAM,)),
            ("--vicon-noise", self.mocap_noise is not None, (InputFormat.MRCLAM,)),
            ("--vicon-outage", self.outage is not None, (InputFormat.MRCLAM,)),
            ("--vicon-seed", self.seed is not None, (InputFormat.MRCLAM,)),
            ("--mocap-mode", self.mocap_mode is not None, preprocessed),
            ("--samplesize", self.samplesize is not None, preprocessed),
            ("--mocap-rate", self.mocap_rate_hz is not None, everywhere_but_2016),
            ("--mocap-yaw-offset", self.mocap_yaw_offset_rad is not None, everywhere_but_2016),
            ("--meas-offset", self.meas_offset_s is not None, (InputFormat.EKF_RUN, *preprocessed)),
        ]
        bag = self.bag
        for option, value in (
            ("--control", bag.control),
            ("--pose", bag.pose),
            ("--truth", bag.truth),
            ("--tf", bag.tf),
        ):
            rules.append((option, value is not None, (InputFormat.ROSBAG,)))
        for option, given, formats in rules:
            if given and self.format not in formats:
                where = ", ".join(str(f) for f in formats)
                raise ReplayError(f"{option} applies to --format {where}, not to {self.format}")
        if self.loop_phase_s is not None and self.timing != Timing.SEED:
            raise ReplayError("--loop-phase applies to --timing seed (the original's loop), not to ordered")

    @property
    def preprocessor_rate_hz(self) -> float:
        """The mocap rate a recording's preprocessor and MRCLAM's decimation use."""
        return DEFAULT_RATE_HZ if self.mocap_rate_hz is None else self.mocap_rate_hz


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
            f"compared at {self.matched}/{self.logged} stamps ({100 * self.coverage:.0f} %):"
            f" mean position error {self.mean_position_error_m * 1e3:.4f} mm"
            f" (max {self.max_position_error_m * 1e3:.4f} mm),"
            f" mean heading error {self.mean_heading_error_rad * 1e3:.4f} mrad"
        )


@dataclass(frozen=True, slots=True)
class ReplayOutcome:
    result: FilterResult
    smoothed: Trajectory | None
    loop_phase_s: float
    noise: Noise
    comparison: Comparison | None  # with a 2016 run's logged estimate
    scores: tuple[Score, ...]  # against the truth: the filter's, and with --smooth the smoother's
    output: Path | None
    tum: Path | None


def compare(result: FilterResult, logged: Trajectory, *, skip_first: bool = True) -> Comparison:
    """Match updates to logged estimates by stamp; errors over the matched ones. With
    ``skip_first`` the first logged row (the one a ``--init logged`` run starts from) is not counted."""
    logged_t, logged_x = (logged.t_s[1:], logged.pose[1:]) if skip_first else (logged.t_s, logged.pose)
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
    odometry: Odometry, meas: Trajectory, noise: Noise, init: SeedInit, logged: Trajectory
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


def load_input(settings: ReplaySettings) -> ReplayInput:
    """The input's arrays, with a ``--params`` fit applied to its odometry and mocap headings."""
    with input_started(settings) as loaded:
        return loaded()


@contextlib.contextmanager
def input_started(settings: ReplaySettings) -> Iterator[Callable[[], ReplayInput]]:
    """The input's reading started, in children of its own: the block may do other work while
    they read (a rollo recording's two readers, another input's one), and calls what it is given
    for the input. Leaving the block stops what still reads. A MRCLAM hour's text takes 0.15 s
    to parse: beside Rerun's import, not after it."""
    if settings.format != InputFormat.RRD:
        reader = Child(partial(_read_input, settings))
        try:
            yield reader.answer
        finally:
            reader.stop()
        return
    with _recording_started(settings.input, _preprocessing(settings)) as loaded:
        yield lambda: _fitted(settings, loaded())  # a --params fit's odometry, as every input's


def _preprocessing(settings: ReplaySettings) -> MocapPreprocessing:
    return MocapPreprocessing(
        settings.preprocessor_rate_hz,
        settings.mocap_mode or PreprocessMode.LATEST,
        settings.samplesize or DEFAULT_SAMPLESIZE,
        _yaw_offset_rad(settings),  # the given offset and a --params fit's
        settings.meas_offset_s or 0.0,
    )


def _read_input(settings: ReplaySettings) -> ReplayInput:
    if settings.format == InputFormat.EKF_RUN:
        return _fitted(settings, ekf_run_input(settings.input, settings.meas_offset_s or 0.0))
    if settings.format == InputFormat.MOCAP_LOG:
        return _fitted(settings, mocap_log_input(settings.input, settings.command, _preprocessing(settings)))
    if settings.format == InputFormat.MRCLAM:
        return mrclam_replay_input(settings)
    assert settings.format == InputFormat.ROSBAG
    return _bag_input(settings)


def _yaw_offset_rad(settings: ReplaySettings) -> float:
    """The measurements' heading offset: the given one, and a ``--params`` fit's."""
    fitted = settings.params.odometry.heading_offset_rad if settings.params is not None else 0.0
    return (settings.mocap_yaw_offset_rad or 0.0) + fitted


def _fitted(settings: ReplaySettings, data: ReplayInput) -> ReplayInput:
    """The input with a ``--params`` fit applied to its odometry (as it is without one)."""
    if settings.params is None:
        return data
    return replace(data, odometry=settings.params.odometry.apply(data.odometry))


def _bag_input(settings: ReplaySettings) -> ReplayInput:
    """A ROS bag as the settings name its topics (a ``--params`` fit applied as to MRCLAM's)."""
    data = rosbag_input(settings.input, settings.bag, _yaw_offset_rad(settings))
    if settings.mocap_rate_hz is not None:  # the pose topic decimated, each pose with its own R
        data = replace(data, measurements=decimated(data.measurements, settings.mocap_rate_hz))
    if settings.r is not None:  # --r given: it is every measurement's R, whatever the bag says
        data = replace(data, measurements=replace(data.measurements, covariance=None))
    return _fitted(settings, data)


def mrclam_replay_input(settings: ReplaySettings) -> ReplayInput:
    """A MRCLAM robot as the settings ask (mocap rate, noise, outages; a ``--params`` fit)."""
    mocap = SyntheticMocap(
        settings.preprocessor_rate_hz,
        settings.mocap_noise or (0.0, 0.0),
        settings.outage,
        settings.seed or 0,
        _yaw_offset_rad(settings),
    )
    return _fitted(settings, mrclam_input(settings.input, settings.robot_id or 1, mocap))


@contextlib.contextmanager
def _recording_started(path: Path, mocap: MocapPreprocessing) -> Iterator[Callable[[], ReplayInput]]:
    """A rollo recording: its modelled wheel speeds and its mocap samples, through the
    preprocessor. Two reading children, on two cores (:func:`~rollo.record.reader.started_both`):
    one decodes the wheel speeds, the other the mocap and the truth (only their chunks); each
    makes its arrays (a third of the tables' size to send back)."""
    from rollo.record.reader import started_both

    read_poses: Callable[[Path], tuple[Trajectory, Trajectory | None]] = partial(_recorded_poses, mocap=mocap)
    with started_both(_recorded_wheel_speeds, read_poses, path) as answers:

        def loaded() -> ReplayInput:
            odometry, (meas, reference) = answers()
            # wheel speeds in a rollo recording are the commands in effect from their stamp on
            truth = None if reference is None else Reference(reference, "simulator truth")
            return ReplayInput(path.stem, odometry, meas, truth)

        yield loaded


def _read_needing(path: Path, needed: list[str], also: list[str]) -> Recording:
    """The entities ``needed`` and ``also`` of a recording; :class:`ReplayError` without the first."""
    from rollo.record.reader import read_here

    recording = read_here(path, [*needed, *also])
    missing = [entity for entity in needed if recording.rows(entity) == 0]
    if missing:
        raise ReplayError(f"{path}: the recording has no {', '.join(missing)} to filter")
    return recording


def _recorded_wheel_speeds(path: Path) -> Odometry:
    from rollo.record.inputs import recorded_odometry

    odometry = recorded_odometry(_read_needing(path, [paths.WHEEL_SPEEDS], []))
    assert odometry is not None
    return odometry


def _recorded_poses(path: Path, mocap: MocapPreprocessing) -> tuple[Trajectory, Trajectory | None]:
    """The measurements (the mocap through the preprocessor) and the simulator's truth, if any."""
    from rollo.record.inputs import recorded_mocap

    recording = _read_needing(path, [paths.MOCAP_POSE], [paths.TRUTH_POSE])
    mocap_samples = recorded_mocap(recording)
    assert mocap_samples is not None
    reference = None
    if recording.rows(paths.TRUTH_POSE):
        positions = recording.vectors(paths.TRUTH_POSE, "positions")
        reference = Trajectory(
            recording.times_s(paths.TRUTH_POSE),
            np.column_stack([positions[:, 0], positions[:, 1], recording.headings(paths.TRUTH_POSE)]),
        )
    return mocap.apply(mocap_samples.t_s, mocap_samples.pose), reference


def seed_init(settings: ReplaySettings, data: ReplayInput, noise: Noise) -> SeedInit:
    if settings.init == Init.LOGGED:
        logged = data.logged_estimate
        if logged is None:
            raise ReplayError("--init logged needs an input with a logged estimate (rollo-ekf-run)")
        variance = [steady_state_variance(q, r) for q, r in zip(noise.q, noise.r, strict=True)]
        return SeedInit(float(logged.t_s[0]), logged.pose[0].copy(), np.diag(variance))
    # the original: x0 = first measurement, P0 = I
    return SeedInit(float(data.measurements.t_s[0]), data.measurements.pose[0].copy(), np.eye(3))


def _restamped(trajectory: Trajectory, data: ReplayInput, times: Timelines) -> Trajectory:
    """``trajectory`` with its stamps as its recording (``times``, on the input's ``epoch_s``)
    will give them back."""
    stamps = times.recorded_s(trajectory.t_s + data.epoch_s)
    return Trajectory(stamps, trajectory.pose, trajectory.covariance)


def scores_against_truth(
    data: ReplayInput, result: FilterResult, smoothed: Trajectory | None, timeout_s: float, times: Timelines
) -> tuple[Score, ...]:
    """The filter's score against the input's truth, and the smoother's: eval's APE, over all
    rows and inside the outages of the filter's availability (``timeout_s``), as the recording
    on ``times`` draws them (:func:`rollo.metrics.scoring.score`)."""
    truth = data.truth
    if truth is None or len(truth) < 2 or not len(result):
        return ()
    steps = Availability(timeout_s).steps(result.t_s[result.measured], float(result.t_s[-1]))
    availability = (times.recorded_s(steps[0] + data.epoch_s), steps[1])
    scored = []
    recorded_truth = _restamped(truth, data, times)
    for name, trajectory in (("estimate", result.estimate), ("smoothed", smoothed)):
        if trajectory is None:
            continue
        try:  # every stamp as the recording holds it: the figures eval reads back
            scored.append(score(name, _restamped(trajectory, data, times), recorded_truth, availability=availability))
        except MetricsError:  # the truth does not meet the run: nothing to score
            continue
    return tuple(scored)


def consistency_of(result: FilterResult, scores: tuple[Score, ...]) -> dict[str, Consistency | None]:
    """The filter's NEES against the truth (from its score's rows, :func:`scores_against_truth`:
    as eval reads them from the recording) and its NIS."""
    nis = Consistency.of(result.nis[result.measured]) if result.measured.any() else None
    estimate = next((s for s in scores if s.name == "estimate"), None)
    nees = None if estimate is None else Consistency.of(nees_of(estimate))
    return {"NEES": nees, "NIS": nis}


def truth_lines(data: ReplayInput, scores: tuple[Score, ...]) -> list[str]:
    """What a replay says of its scores, and whether its truth is what it fused."""
    if data.reference is None or data.reference.logged_estimate:
        return []
    lines = [f"against the {data.reference.label}, {s.describe()}" for s in scores]
    if data.reference.fused:
        lines.append(truth_is_fused(data.pose_source))
    return lines


def compare_interpolated(result: FilterResult, truth: Trajectory) -> Comparison:
    """Errors against a reference interpolated at the update stamps (accepted updates only): the
    ordered policy's comparison with a 2016 run's logged estimate."""
    inside = (result.t_s >= truth.t_s[0]) & (result.t_s <= truth.t_s[-1]) & (result.status == 0)
    if not inside.any():
        return Comparison(0, len(result), np.nan, np.nan, np.nan)
    t = result.t_s[inside]
    x = np.interp(t, truth.t_s, truth.pose[:, 0])
    y = np.interp(t, truth.t_s, truth.pose[:, 1])
    theta = np.interp(t, truth.t_s, np.unwrap(truth.pose[:, 2]))
    est = result.x[inside]
    position = np.hypot(est[:, 0] - x, est[:, 1] - y)
    heading = np.abs(wrap_angle(est[:, 2] - theta))
    return Comparison(
        int(inside.sum()), len(result), float(position.mean()), float(heading.mean()), float(position.max())
    )


def replay_config(
    settings: ReplaySettings, input_noise: Noise | None = None, pose_rate_hz: float | None = None
) -> FilterConfig:
    """The filter of a replay (:func:`rollo.filter.params.filter_config`): ``input_noise`` is
    the input's own (a 2016 run's, from its file name); the sensor timeout of its pose stream's
    rate (``pose_rate_hz``, a bag's measured one; else the mocap rate), and for MRCLAM and bags
    rows on a grid between the (sparse) measurements."""
    return filter_config(
        settings.params,
        q=settings.q,
        r=settings.r,
        q_mode=settings.q_mode,
        input_noise=input_noise,
        gate_probability=settings.gate_probability,
        timeout_s=sensor_timeout_s(pose_rate_hz or settings.preprocessor_rate_hz),
        grid_s=MRCLAM_GRID_S if settings.format in (InputFormat.MRCLAM, InputFormat.ROSBAG) else None,
    )


def _input_noise(data: ReplayInput) -> Noise | None:
    """A 2016 run's q and r (its file name's), for each axis."""
    if data.q is None and data.r is None:
        return None
    default = Noise()
    return Noise(
        default.q if data.q is None else (data.q,) * 3,
        default.r if data.r is None else (data.r,) * 3,
    )


def run_replay(settings: ReplaySettings, report: Report) -> ReplayOutcome:
    """The replay the settings ask for; its reports go to ``report``. The ordered filter runs in
    a :class:`rollo.process.Worker` forked first, which loads numba's kernels while this process
    imports Rerun and reads the input (here instead under ``ROLLO_ONE_PROCESS=1``)."""
    for written in (settings.output, settings.tum):
        if written is not None:
            refuse_input_as_output(written, settings.input)
    output = check_output(settings.output) if settings.output is not None else None
    with contextlib.ExitStack() as started:
        worker = started.enter_context(Worker(warm_up)) if settings.timing == Timing.ORDERED else None
        # a file that is not a recording is read from now on, beside what follows
        loaded = None if settings.format == InputFormat.RRD else started.enter_context(input_started(settings))
        # Rerun, and what reads and records with it, while the worker loads numba: all of it
        # before a recording's readers are forked, which would each import it again
        import rollo.record.columns
        import rollo.record.filter_log
        import rollo.record.inputs
        import rollo.record.sink
        import rollo.run.recording  # noqa: F401

        if loaded is None:
            loaded = started.enter_context(input_started(settings))
        opened: list[RecordingSink] = []  # the output's, opened while the input is read
        try:
            return _replay(settings, report, worker, output, opened, loaded)
        except BaseException:
            for sink in opened:
                sink.discard()  # nothing recorded yet: an older file stays as it was (closed: a no-op)
            raise


def _replay(
    settings: ReplaySettings,
    report: Report,
    worker: Worker | None,
    output: Path | None,
    opened: list[RecordingSink],
    loaded: Callable[[], ReplayInput],
) -> ReplayOutcome:
    from rollo.record.sink import RecordingSink

    if output is not None:  # while the input is read; its blueprint comes with the result, which frames the map
        opened.append(RecordingSink(output, paths.APP_REPLAY, None))
    data, dropped = clean_input(loaded())
    for line in dropped:  # what was not data: counted, told, never filtered
        report(f"{data.name}: {line}")
    if not len(data.measurements.t_s):
        raise ReplayError(f"{settings.input}: no measurements to filter")
    # a bag's pose topic has its own rate (an AMCL pose at 1.4 Hz): its gaps are outages by it
    pose_rate = None
    if settings.format == InputFormat.ROSBAG:
        pose_rate = stream_rate_hz(data.measurements.t_s, settings.mocap_rate_hz or math.inf)
    config = replay_config(settings, _input_noise(data), pose_rate)
    noise = config.noise
    events: list[FilterEvent] = []
    phase = 0.0
    comparison: Comparison | None = None
    smoothed: Trajectory | None = None
    reckoned: list[Trajectory] = []  # the dead reckoning, made while the worker filters
    if settings.timing == Timing.SEED:
        init = seed_init(settings, data, noise)
        logged = data.logged_estimate
        if settings.loop_phase_s is None and logged is not None:
            phase, result, comparison = choose_loop_phase(
                data.odometry_at_end(), data.measurements, noise, init, logged
            )
            report(f"loop phase: auto → {phase * 1e3:.0f} ms after each wheel-speed stamp")
        else:
            phase = settings.loop_phase_s or 0.0
            result = run_seed(data.odometry_at_end(), data.measurements, noise, init, phase)
        start = (init.t_s, init.x)
    else:
        ordered_init = None
        if settings.init == Init.LOGGED:
            seeded = seed_init(settings, data, noise)
            ordered_init = (seeded.t_s, seeded.x, seeded.P)
        inputs = (data.odometry, data.measurements, config, ordered_init, settings.smooth)
        # where the filter starts: the given start, else (as a rule) the first measurement
        expected = (
            (ordered_init[0], ordered_init[1])
            if ordered_init is not None
            else (float(data.measurements.t_s[0]), data.measurements.pose[0])
        )

        def reckon() -> None:  # while the worker filters: the dead reckoning from that start
            reckoned.append(_reckoning(data, expected))

        assert worker is not None  # the ordered filter's
        worker.start(offline_run, *inputs)
        if output:
            reckon()  # here, while the worker filters
        result, events, smoothed = worker.result()
        start = (float(result.t_s[0]), result.x[0]) if ordered_init is None else (ordered_init[0], ordered_init[1])
        if start[0] != expected[0] or not np.array_equal(start[1], expected[1]):
            reckoned.clear()  # the filter started elsewhere: reckoned again from there
    rejected = int(result.rejected.sum())
    own_r = data.measurements.covariance is not None and settings.timing == Timing.ORDERED
    r_text = "from each pose's covariance" if own_r else "/".join(f"{v:g}" for v in noise.r)
    report(
        f"{data.name}: {len(result)} rows, timing {settings.timing}, q {'/'.join(f'{v:g}' for v in noise.q)},"
        f" r {r_text}, init {settings.init}; {rejected} measurements rejected"
    )
    logged = data.logged_estimate
    if comparison is None and logged is not None:
        # the regression against the original: the seed policy updates at the logged stamps; the
        # ordered one at the measurements', so the logged estimate is interpolated there
        comparison = compare(result, logged) if settings.timing == Timing.SEED else compare_interpolated(result, logged)
    if comparison is not None:
        report(f"against the logged estimate: {comparison.describe()}")
    times = Timelines(data.epoch_s + float(start[0]))  # the recording's: run time 0 where the filter started
    scores = scores_against_truth(data, result, smoothed, config.timeout_s, times)
    for line in truth_lines(data, scores):
        report(line)
    run_name = str(output) if output is not None else "RUN.rrd"
    advice = tuning_advice(run_name, consistency_of(result, scores), truth_is_fused=data.truth_is_fused)
    if advice is not None:
        report(advice)
    if settings.tum is not None:
        # with --smooth the best trajectory afterwards is the smoothed one
        try:
            write_tum(settings.tum, result.estimate if smoothed is None else smoothed)
        except OSError as exc:
            raise ReplayError(f"cannot write {settings.tum}: {exc.strerror or exc}") from None
    if opened:
        reckoning = reckoned[0] if reckoned else _reckoning(data, start)
        recorded = Recorded(result, events, reckoning, phase, comparison, scores, smoothed, config.timeout_s, times)
        _record(opened[0], settings, data, recorded)
    return ReplayOutcome(result, smoothed, phase, noise, comparison, scores, output, settings.tum)


def _record_inputs(recorder: Recorder, data: ReplayInput, epoch: float) -> None:
    from rollo.record.live_log import log_wheel_speed_columns

    odometry = data.odometry
    speeds = (odometry.left_rad_s, odometry.right_rad_s)
    log_wheel_speed_columns(recorder.stream, recorder.styles, recorder.times, odometry.t_s + epoch, *speeds)
    meas = data.measurements
    recorder.mocap(meas.shifted(epoch), np.ones(len(meas), dtype=bool))


def _reckoning(data: ReplayInput, start: tuple[float, np.ndarray]) -> Trajectory:
    """The dead reckoning from ``start`` (t, x), as much of it as the recording draws."""
    from rollo.record.filter_log import drawn_dead_reckoning

    if data.odometry_end_s is not None:  # the 2016 runs: speeds read at their interval's end
        return drawn_dead_reckoning(dead_reckoning(data.odometry_at_end(), start[1], start[0]))
    # every other input's speeds hold from their stamp (a recording's commands, a bag's odometry)
    return drawn_dead_reckoning(dead_reckoning_held(data.odometry, start[1], start[0]))


@dataclass(frozen=True, slots=True)
class Recorded:
    """What a replay puts in its recording."""

    result: FilterResult
    events: list[FilterEvent]
    reckoning: Trajectory  # the dead reckoning from the start (its drawn rows)
    phase: float
    comparison: Comparison | None  # with a 2016 run's logged estimate
    scores: tuple[Score, ...]  # against the truth
    smoothed: Trajectory | None
    timeout_s: float  # the filter's: where the availability steps to an outage
    times: Timelines  # the recording's timeline, run time 0 where the filter started (what it was scored on)


def _record(sink: RecordingSink, settings: ReplaySettings, data: ReplayInput, run: Recorded) -> None:
    """The run into its recording (``sink``, opened without a blueprint: the recorder makes it at
    its close, framed on the run, with the views of what it holds)."""
    from rollo.run.recording import Recorder, framing_of

    result, smoothed = run.result, run.smoothed

    epoch = data.epoch_s
    # framed on what the map shows (estimate, truth, measurements): eval frames its series the same
    framing = framing_of(
        result.x, data.measurements.pose, *(() if data.reference is None else (data.reference.poses.pose,))
    )
    choose = settings.blueprint
    remake = None if choose is None else (lambda framed, drawn: choose(paths.APP_REPLAY, framed, drawn))
    recorder = Recorder(sink, run.times.origin_s, framing, remake)
    recorder.outage_timeout_s = run.timeout_s
    try:
        stated: dict[str, float | str] = {"filter_timeout_s": run.timeout_s, "pose_source": data.pose_source}
        if data.truth_is_fused:
            stated["truth_is_fused"] = 1.0  # eval says so of the recording, as replay did
        recorder.settings(stated)
        recorder.styles.pose_source = data.pose_source  # the legend's and the plots' name of it
        shifted = result.shifted(epoch)
        logged = None
        if data.logged_estimate is not None:
            logged = data.logged_estimate.shifted(epoch)
        elif (truth := data.truth) is not None:  # where the simulator's goes
            recorder.sim_samples(SimSamples(truth=truth.shifted(epoch)))
            recorder.written()
        # the inputs, so that eval and calibrate can re-run the filter on this recording, and
        # export has its commands (a recording replayed too: the output stands on its own)
        _record_inputs(recorder, data, epoch)
        recorder.written()
        measured_s = shifted.t_s[shifted.measured]
        last_s = float(measured_s[-1]) if len(measured_s) else None  # past it the bands only grow
        recorder.filter_run(shifted, run.reckoning.shifted(epoch), logged, settings.k_sigma, bands_until_s=last_s)
        if smoothed is not None:
            recorder.written()
            recorder.smoothed_run(smoothed.shifted(epoch), settings.k_sigma, last_s)
        timing = f"timing {settings.timing}" + (
            f", loop phase {run.phase * 1e3:.0f} ms" if settings.timing == Timing.SEED else ""
        )
        summary = f"replay of {data.name}: {timing}, init {settings.init}"
        if run.comparison is not None:
            summary += f"; against the logged estimate: {run.comparison.describe()}"
        for line in truth_lines(data, run.scores):
            summary += f"; {line}"
        recorder.event(run.times.origin_s, summary, level=None)
        for event in outage_spans(run.events):  # an outage one line, at its start
            recorder.event(epoch + event.t_s, event.text, "WARN")
    finally:
        recorder.close()

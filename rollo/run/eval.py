"""``rollo eval``: a recording's estimate and dead reckoning against ground truth.

Tool layer over :mod:`rollo.metrics` (the pure maths): it finds the trajectories in a recording
(or a truth file), computes APE, RPE per metre and per second, NEES and NIS with their χ² bands
and an outage-drift curve (the filter re-run on the recording's own inputs with mocap withheld in
windows), and renders the result as a table, JSON, CSV or series in a recording beside the run.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rollo.errors import RolloError
from rollo.filter.batch import run_batch
from rollo.filter.ordered import sensor_timeout_s, stream_rate_hz
from rollo.filter.params import filter_config
from rollo.filter.seed import dead_reckoning_held
from rollo.filter.types import FilterConfig, StatusCode
from rollo.formats.cleaning import clean_stream
from rollo.formats.mrclam import read_groundtruth
from rollo.formats.tum import read_tum
from rollo.io.files import check_output
from rollo.metrics.association import Alignment, MetricsError, align, associate, interpolate, moved
from rollo.metrics.consistency import Consistency, tuning_advice
from rollo.metrics.pose_errors import DEFAULT_RPE, PoseErrors, RpeDelta, Stats, best_time_offset, rpe
from rollo.metrics.scoring import Score, nees_against, score, truth_is_fused, truth_max_gap_s
from rollo.mocap.preprocess import DEFAULT_RATE_HZ, preprocess
from rollo.numerics.angles import wrap_angle
from rollo.numerics.covariance import covariance_from_upper
from rollo.numerics.timeseries import Odometry, last_per_stamp
from rollo.numerics.trajectory import Trajectory
from rollo.process import signals_held
from rollo.record import paths
from rollo.record.eval_log import log_aligned_map, log_drift, log_error_bands, log_errors, log_nees
from rollo.record.inputs import recorded_mocap, recorded_odometry
from rollo.record.reader import Recording, read_recording
from rollo.record.rrd_file import RrdFile
from rollo.record.style import Styles
from rollo.record.timeline import Timelines
from rollo.robot.kinematics import OdometryParams
from rollo.run.recording import BlueprintFor, Framing, framing_of

#: Outage lengths of the drift curve (s); those longer than a third of the run are left out.
OUTAGE_LENGTHS_S = (1.0, 2.0, 5.0, 10.0, 20.0)
#: After an outage the filter gets this long with mocap before the next one starts (s).
RECOVERY_S = 10.0
SUBJECTS = ("estimate", "dead_reckoning")


class EvalError(RolloError):
    """The recording cannot be evaluated (no estimate, no truth, no overlap)."""


@dataclass(frozen=True, slots=True)
class EvalSettings:
    truth: Path | None = None  # a recording, a bag (with truth_topic), TUM or MRCLAM .dat
    truth_topic: str | None = None
    alignment: Alignment = Alignment.NONE
    max_offset_s: float = 0.0  # > 0: search the time offset in ±this
    #: the RPEs: how far apart each one's pairs are (m, s, rows, ° or rad), evo's --delta/--delta_unit
    rpe: tuple[RpeDelta, ...] = DEFAULT_RPE
    rpe_pairs_from_reference: bool = False  # evo's --pairs_from_reference
    max_gap_s: float | None = None  # the truth's longest interpolated gap (None: truth_max_gap_s)
    #: the outage-drift re-runs' filter (:func:`rollo.filter.params.filter_config`) and the
    #: odometry fit they apply (``--params``), as replay and the live commands do
    filter: FilterConfig = field(default_factory=filter_config)
    odometry_fit: OdometryParams | None = None
    mocap_rate_hz: float = DEFAULT_RATE_HZ
    outage_lengths_s: tuple[float, ...] = OUTAGE_LENGTHS_S
    #: score only the rows in this window, s from the run's start (None: from the start, to the end)
    t_start_s: float | None = None
    t_end_s: float | None = None

    def __post_init__(self) -> None:
        start, end = self.t_start_s, self.t_end_s
        if (start is not None and start < 0) or (end is not None and end <= 0):
            raise EvalError("--t-start must not be negative and --t-end must be positive (s from the run's start)")
        if start is not None and end is not None and end <= start:
            raise EvalError(f"--t-end ({end:g} s) must be after --t-start ({start:g} s)")
        if not self.rpe:
            raise EvalError("give at least one RPE delta")
        if not (self.max_offset_s >= 0 and math.isfinite(self.max_offset_s)):
            raise EvalError(f"--offset-search must not be negative, got {self.max_offset_s:g}")
        if self.truth_topic is not None:
            from rollo.formats.rosbag import is_bag

            if self.truth is None or not is_bag(self.truth):
                raise EvalError("--truth-topic names a pose topic of the ROS bag given as --truth")

    @property
    def windowed(self) -> bool:
        return self.t_start_s is not None or self.t_end_s is not None

    def gap_s(self, truth: Trajectory) -> float:
        """The longest truth gap interpolated across: the settings', else the truth's own rule."""
        return truth_max_gap_s(truth, self.max_gap_s)


def _in_window(t_s: np.ndarray, origin_s: float, settings: EvalSettings) -> np.ndarray:
    """Which stamps fall in the settings' window (s from ``origin_s``, the run's start)."""
    since = np.asarray(t_s) - origin_s
    inside: np.ndarray = np.ones(len(since), dtype=bool)
    if settings.t_start_s is not None:
        inside &= since >= settings.t_start_s
    if settings.t_end_s is not None:
        inside &= since <= settings.t_end_s
    return inside


@dataclass(frozen=True, slots=True)
class SubjectResult:
    score: Score  # the APE, as replay prints it (:func:`rollo.metrics.scoring.score`)
    rpe: tuple[PoseErrors, ...]  # one per EvalSettings.rpe

    @property
    def name(self) -> str:
        return self.score.name

    @property
    def ape(self) -> PoseErrors:
        return self.score.ape

    @property
    def aligned_xy(self) -> np.ndarray:
        """(n, 2) m: the trajectory as scored (moved by the alignment)."""
        return self.score.aligned.xy

    @property
    def reference_xy(self) -> np.ndarray:
        """(n, 2) m: the truth at its stamps."""
        return self.score.reference.xy


@dataclass(frozen=True, slots=True)
class DriftPoint:
    outage_s: float
    windows: int
    mean_m: float
    max_m: float


@dataclass(frozen=True, slots=True)
class EvalReport:
    run: str
    truth_label: str
    alignment: Alignment
    offset_s: float
    subjects: tuple[SubjectResult, ...]
    nees: Consistency | None
    nees_series: tuple[np.ndarray, np.ndarray] | None  # (t, nees)
    #: (t, estimate − truth (n, 3) m, m, rad wrapped, 2σ (n, 3)): the error with the band it should stay in
    error_series: tuple[np.ndarray, np.ndarray, np.ndarray] | None
    nis: Consistency | None
    drift: tuple[DriftPoint, ...]
    smoothed_nees: Consistency | None = None  # the RTS smoother's (replay --smooth), when the run has it
    run_path: str = "RUN.rrd"  # the recording, as the advice names it
    truth_is_fused: bool = False  # the recorded truth is the stream the filter fused (replay said)
    window_s: tuple[float | None, float | None] = (None, None)  # --t-start, --t-end (s from the start)
    rpe_deltas: tuple[RpeDelta, ...] = DEFAULT_RPE  # what each subject's rpe is
    pose_source: str = "mocap"  # what the run fused, as replay named it (a bag's "pose estimate /amcl_pose")
    origin_s: float = 0.0  # the run's start (s since the epoch): plots count time from it

    def series_entities(self) -> frozenset[str]:
        """The entities :func:`write_series` writes of this report (its blueprint shows them)."""
        entities = {f"{paths.EVAL}/summary", *(f"{paths.EVAL_MAP}/{s.name}" for s in self.subjects)}
        entities.add(paths.EVAL_MAP_TRUTH)
        entities.update(paths.eval_series(m, s.name) for s in self.subjects for m in paths.EVAL_METRICS)
        if self.error_series is not None:
            entities.update(paths.eval_error(axis) for axis in paths.EVAL_ERROR_AXES)
        if self.nees_series is not None:
            entities.update((f"{paths.EVAL}/nees/nees", f"{paths.EVAL_NEES_LOG10}/nees"))
        if self.drift:
            entities.update((paths.EVAL_DRIFT_MEAN, paths.EVAL_DRIFT_MAX))
        return frozenset(entities)

    def _window_text(self) -> str:
        start, end = self.window_s
        if start is None and end is None:
            return ""
        return f", rows from {start or 0.0:g} s to {'the end' if end is None else f'{end:g} s'}"

    @property
    def advice(self) -> str | None:
        """One line naming the fix when the filter's NEES or NIS is far out of its band."""
        return tuning_advice(self.run_path, {"NEES": self.nees, "NIS": self.nis}, truth_is_fused=self.truth_is_fused)

    def rows(self) -> list[dict[str, object]]:
        """One flat row per (subject, metric, part): what JSON and CSV carry."""
        out: list[dict[str, object]] = []
        for subject in self.subjects:
            metrics = [("ape", subject.ape)]
            metrics += [(d.key, errors) for d, errors in zip(self.rpe_deltas, subject.rpe, strict=True)]
            for metric, errors in metrics:
                for part, stats in (("translation_m", errors.translation), ("rotation_rad", errors.rotation)):
                    out.append({"subject": subject.name, "metric": metric, "part": part, **stats.as_dict()})
            in_outage = subject.score.in_outage
            if in_outage is not None:  # the rows inside the mocap's outages
                where = {"subject": subject.name, "metric": "ape_in_outage", "part": "translation_m"}
                out.append({**where, **in_outage.as_dict()})
        return out

    def as_json(self) -> str:
        def consistency(c: Consistency | None) -> dict[str, object] | None:
            if c is None:
                return None
            return {
                "mean": c.mean,
                "inside_fraction": c.inside_fraction,
                "sample_band": list(c.sample_band),
                "mean_band": list(c.mean_band),
                "n": c.n,
            }

        document = {
            "run": self.run,
            "truth": self.truth_label,
            "truth_is_fused": self.truth_is_fused,
            "alignment": self.alignment,
            "time_offset_s": self.offset_s,
            "window_s": list(self.window_s),
            "rpe": [{"metric": d.key, "delta": d.delta, "unit": d.unit} for d in self.rpe_deltas],
            "errors": self.rows(),
            "nees": consistency(self.nees),
            "smoothed_nees": consistency(self.smoothed_nees),
            "nis": consistency(self.nis),
            "advice": self.advice,
            "outage_drift": [
                {"outage_s": d.outage_s, "windows": d.windows, "mean_m": d.mean_m, "max_m": d.max_m} for d in self.drift
            ],
        }
        return json.dumps(document, indent=2, allow_nan=True)

    def as_csv(self) -> str:
        buffer = io.StringIO()
        fields = ["subject", "metric", "part", *Stats.__dataclass_fields__]
        writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        for row in self.rows():
            writer.writerow(row)
        for d in self.drift:
            writer.writerow(
                {
                    "subject": "estimate",
                    "metric": f"outage_drift_{d.outage_s:g}s",
                    "part": "translation_m",
                    "mean": d.mean_m,
                    "max": d.max_m,
                    "n": d.windows,
                }
            )
        return buffer.getvalue()

    def table(self) -> str:
        """evo's statistics of each error of each subject, one row each, with its pair count;
        then NEES, NIS, the outage drift and the advice."""
        lines = [
            f"{self.run}: against {self.truth_label}, alignment {self.alignment},"
            f" time offset {self.offset_s * 1e3:.1f} ms{self._window_text()}"
            + (f"; {truth_is_fused(self.pose_source)}" if self.truth_is_fused else ""),
            f"{'':<{_NAME}}{'pairs':>7}" + "".join(f"{head:>{_WIDTH}}" for head in _STATISTICS),
        ]
        for s in self.subjects:
            errors: list[tuple[str, Stats, str]] = [
                ("APE (mm)", s.ape.translation, "mm"),
                ("APE θ (°)", s.ape.rotation, "°"),
            ]
            for delta, relative in zip(self.rpe_deltas, s.rpe, strict=True):
                errors += [
                    (f"{delta.label} (mm)", relative.translation, "mm"),
                    (f"{delta.label} θ (°)", relative.rotation, "°"),
                ]
            if s.score.in_outage is not None:
                errors.append(("APE in outages (mm)", s.score.in_outage, "mm"))
            for k, (label, stats, unit) in enumerate(errors):
                name = f"{s.name if k == 0 else '':<16}{label}"
                scale = 1e3 if unit == "mm" else math.degrees(1.0)
                cells = "".join(_cell(getattr(stats, f) * scale, unit, _WIDTH) for f in _STATISTICS)
                lines.append(f"{name:<{_NAME}}{stats.n:>7}{cells}")
        for label, c in (("NEES", self.nees), ("NEES smoothed", self.smoothed_nees), ("NIS", self.nis)):
            if c is not None and c.n:
                lines.append(
                    f"{label}: mean {c.mean:.2f} (band of the mean {c.mean_band[0]:.2f}–{c.mean_band[1]:.2f},"
                    f" {'inside' if c.mean_inside else 'outside'}), {c.inside_fraction * 100:.1f} % of {c.n} samples"
                    f" inside the 95 % band {c.sample_band[0]:.3f}–{c.sample_band[1]:.2f}"
                )
        if self.drift:
            lines.append(
                "outage drift (mocap withheld, estimate error at the end of the outage"
                + ("" if self.alignment == Alignment.NONE else f", aligned {self.alignment}")
                + "):"
            )
            for d in self.drift:
                lines.append(
                    f"  {d.outage_s:>5g} s: mean {d.mean_m * 1e3:7.1f} mm, max {d.max_m * 1e3:7.1f} mm"
                    f" over {d.windows} windows"
                )
        if self.advice is not None:
            lines.append(self.advice)
        return "\n".join(lines)


#: the table's statistics, evo's order; its name column's and each cell's width
_STATISTICS = ("rmse", "mean", "median", "std", "min", "max")
_NAME = 38
_WIDTH = 10


def _cell(value: float, unit: str, width: int) -> str:
    """A table cell: mm to 0.1, degrees to 0.01, "—" where there is no value (e.g. RPE per metre
    of a run shorter than a metre); at least one space before it."""
    if not math.isfinite(value):
        return " —".rjust(width)
    return f" {value:.{1 if unit == 'mm' else 2}f}{unit}".rjust(width)


# --- finding the trajectories ---------------------------------------------------------------


def recorded_trajectory(recording: Recording, entity: str, heading_entity: str | None, field_name: str) -> Trajectory:
    """Poses of a map entity (``field_name``: positions or origins) with the heading of
    ``heading_entity``, else of the arrows, else NaN."""
    t = recording.times_s(entity)
    xy = recording.vectors(entity, field_name)[:, :2]
    if heading_entity is not None and recording.rows(heading_entity) == len(t):
        theta = recording.headings(heading_entity)
    elif field_name == "origins":
        vectors = recording.vectors(entity, "vectors")
        theta = np.arctan2(vectors[:, 1], vectors[:, 0])
    else:
        theta = np.full(len(t), np.nan)
    return Trajectory.of(t, np.column_stack([xy, theta]))


def read_truth_file(path: Path, topic: str | None = None) -> tuple[Trajectory, str]:
    """A truth from a file (its poses, its label): a rollo recording with a truth (a separate
    ``rollo sim``'s, say), a ROS bag's pose ``topic``, a MRCLAM ``RobotN_Groundtruth.dat`` or a
    TUM file. What is not data (a NaN, a line out of order) is dropped and said."""
    from rollo.errors import RecordingError
    from rollo.formats.rosbag import POSE_TYPES, RosbagError, is_bag, list_topics, read_poses

    bag = is_bag(path)
    try:
        if bag:
            if topic is None:
                poses = ", ".join(
                    f"{t.name} ({t.msgtype.split('/')[-1]})" for t in list_topics(path) if t.msgtype in POSE_TYPES
                )
                raise EvalError(
                    f"{path} is a ROS bag: give --truth-topic TOPIC, one of its pose topics ({poses or 'none'})"
                )
            read, label = read_poses(path, topic, what="truth"), f"truth {topic} of {path.name}"
        elif path.suffix == ".rrd":
            other = read_recording(path)
            if other.rows(paths.TRUTH_POSE) < 2:
                raise EvalError(f"{path} has no truth to compare with (it records no {paths.TRUTH_POSE})")
            read = recorded_trajectory(other, paths.TRUTH_POSE, paths.TRUTH_POSE, "positions")
            label = f"the truth recorded in {path.name}"
        else:
            read = read_groundtruth(path) if path.suffix == ".dat" else read_tum(path)
            label = f"truth file {path.name}"
    except RosbagError as exc:  # it names the bag
        raise EvalError(str(exc)) from None
    except (OSError, ValueError, RecordingError) as exc:
        raise EvalError(f"cannot read the truth file {path}: {exc}") from None
    keep, dropped = clean_stream("poses", read.t_s, read.pose)
    if keep.sum() < 2:
        raise EvalError(f"the truth file {path} has fewer than two poses that are data")
    told = dropped.describe(len(keep))
    return Trajectory.of(read.t_s[keep], read.pose[keep]), label + (f" ({told})" if told else "")


def load_truth(
    recording: Recording, truth_path: Path | None, mocap_as_truth: bool = True, truth_topic: str | None = None
) -> tuple[Trajectory, str]:
    """The truth file (:func:`read_truth_file`), else the recording's simulator/Vicon truth, else
    (``mocap_as_truth``) its full-rate mocap."""
    if truth_path is not None:
        return read_truth_file(truth_path, truth_topic)
    if recording.rows(paths.TRUTH_POSE) >= 2:
        return recorded_trajectory(recording, paths.TRUTH_POSE, paths.TRUTH_POSE, "positions"), "the recorded truth"
    if mocap_as_truth and recording.rows(paths.MOCAP_POSE) >= 2:
        return recorded_trajectory(recording, paths.MOCAP_POSE, paths.MOCAP_POSE, "positions"), "the full-rate mocap"
    raise EvalError(
        "no ground truth: the recording has no truth or mocap; give --truth FILE (a recording, a bag"
        " with --truth-topic, TUM or MRCLAM .dat)"
    )


def load_estimate(recording: Recording) -> Trajectory:
    """The filter's estimate, with its covariances when the recording has one per row."""
    if recording.rows(paths.ESTIMATE_POSE) < 2:
        raise EvalError("the recording has no filter estimate to evaluate")
    estimate_entity = paths.state_entity("x_m")
    if recording.rows(estimate_entity):  # every row of the filter; its first value: the estimate
        rows = recording.estimate_rows()
        estimate = Trajectory.of(rows.t_s, rows.pose)
    else:  # a recording made before the state's rows were merged: the pose glyph had every row
        estimate_entity = paths.ESTIMATE_POSE
        estimate = recorded_trajectory(
            recording, paths.ESTIMATE_POSE, paths.state_series("theta_rad", "estimate"), "origins"
        )
    return replace(
        estimate, covariance=_covariance(recording, paths.ESTIMATE_COVARIANCE, estimate_entity, len(estimate))
    )


def _covariance(recording: Recording, entity: str, rows_of: str, count: int) -> np.ndarray | None:
    """The (count, 3, 3) covariances of ``entity``, one per row of ``rows_of`` as Trajectory.of
    keeps them (sorted, the last of equal stamps); None when they do not match."""
    if recording.rows(entity) != recording.rows(rows_of):
        return None
    upper = recording.scalar_rows(entity, len(paths.COVARIANCE_FIELDS))[last_per_stamp(recording.times_s(entity))]
    return covariance_from_upper(upper) if len(upper) == count else None


def dead_reckoning_from(odometry: Odometry, pose: np.ndarray, t0_s: float) -> Trajectory:
    """The wheel speeds integrated from ``pose`` at ``t0_s`` (held from their stamps, as the
    filter holds them), the start included."""
    reckoned = dead_reckoning_held(odometry, pose, t0_s)
    return Trajectory.of(np.append(t0_s, reckoned.t_s), np.vstack([pose, reckoned.pose]))


def dead_reckoning(recording: Recording, estimate: Trajectory) -> Trajectory | None:
    """Dead reckoning from the estimate's first pose on the recorded wheel speeds (held from their
    stamps, as the filter used them), at the estimate's stamps; else the recorded positions."""
    odometry = recorded_odometry(recording)
    if odometry is not None and len(odometry.t_s):
        start = np.array([estimate.xy[0, 0], estimate.xy[0, 1], estimate.theta[0]])
        trajectory = dead_reckoning_from(odometry, start, float(estimate.t_s[0]))
        if len(trajectory) >= 3:  # two odometry steps after the start
            inside = estimate.t_s[(estimate.t_s >= trajectory.t_s[0]) & (estimate.t_s <= trajectory.t_s[-1])]
            sampled = interpolate(trajectory, inside)
            return Trajectory.of(inside, sampled)
    if recording.rows(paths.DEAD_RECKONING_POSE) >= 2:
        return recorded_trajectory(recording, paths.DEAD_RECKONING_POSE, None, "positions")
    return None


# --- the evaluation -------------------------------------------------------------------------


def _subject(
    name: str,
    trajectory: Trajectory,
    truth: Trajectory,
    settings: EvalSettings,
    offset: float,
    availability: tuple[np.ndarray, np.ndarray] | None = None,
) -> SubjectResult:
    scored = score(
        name,
        trajectory,
        truth,
        availability=availability,
        max_gap_s=settings.max_gap_s,
        offset_s=offset,
        alignment=settings.alignment,
    )
    moved, ref = scored.aligned, scored.reference
    return SubjectResult(
        scored,
        tuple(
            rpe(moved, ref, d.delta, d.unit, pairs_from_reference=settings.rpe_pairs_from_reference)
            for d in settings.rpe
        ),
    )


def recorded_availability(recording: Recording) -> tuple[np.ndarray, np.ndarray] | None:
    """The filter's availability as the run recorded it (stamps, 1/0): where its outages were."""
    if not recording.rows(paths.MOCAP_AVAILABLE):
        return None
    return recording.times_s(paths.MOCAP_AVAILABLE), recording.scalars(paths.MOCAP_AVAILABLE)


def outage_drift(
    odometry: Odometry, measurements: Trajectory, truth: Trajectory, settings: EvalSettings
) -> tuple[DriftPoint, ...]:
    """The filter re-run with mocap withheld in windows of each length: position error at the
    end of each window, against the truth (each re-run moved onto it by the settings' alignment,
    as the scored estimate is)."""
    if len(measurements.t_s) < 2:
        return ()
    start, end = float(measurements.t_s[0]), float(measurements.t_s[-1])
    timeout_s = sensor_timeout_s(stream_rate_hz(measurements.t_s, settings.mocap_rate_hz))
    config = replace(settings.filter, timeout_s=timeout_s)
    points = []
    for length in settings.outage_lengths_s:
        if length > (end - start) / 3.0:
            continue
        period = length + RECOVERY_S
        starts = start + RECOVERY_S + period * np.arange(int((end - start - RECOVERY_S) // period))
        starts = starts[starts + length < end]
        if not len(starts):
            continue
        window = np.searchsorted(starts, measurements.t_s, side="right") - 1
        withheld = (window >= 0) & (measurements.t_s < starts[np.clip(window, 0, None)] + length)
        kept = Trajectory(measurements.t_s[~withheld], measurements.pose[~withheld])
        result, _ = run_batch(odometry, kept, config)
        # the last prediction row of each window: the estimate before mocap returns
        predicted = result.status == StatusCode.PREDICTION
        rows = np.searchsorted(result.t_s, starts + length, side="left") - 1  # one per window
        usable = rows >= 0
        safe = np.clip(rows, 0, None)
        usable &= predicted[safe] & (result.t_s[safe] >= starts)
        usable &= (result.t_s[safe] >= truth.t_s[0]) & (result.t_s[safe] <= truth.t_s[-1])
        rows = rows[usable]
        if not len(rows):
            continue
        ends = Trajectory(result.t_s[rows], result.x[rows])
        if settings.alignment != Alignment.NONE:  # the re-run moved onto the truth as the APE's estimate is
            _, est, ref = associate(Trajectory.of(result.t_s, result.x), truth, settings.gap_s(truth))
            _, angle, translation = align(est, ref, settings.alignment)
            ends = moved(ends, angle, translation)
        true_end = interpolate(truth, ends.t_s)
        error = np.hypot(*(ends.xy - true_end[:, :2]).T)
        points.append(DriftPoint(length, len(rows), float(error.mean()), float(error.max())))
    return tuple(points)


def _nees(
    trajectory: Trajectory, truth: Trajectory, settings: EvalSettings, offset: float
) -> tuple[Trajectory, Trajectory, np.ndarray]:
    """(the trajectory, with its covariances, and the truth associated; the NEES of each row)."""
    return nees_against(trajectory, truth, max_gap_s=settings.max_gap_s, offset_s=offset)


def evaluate(path: Path, settings: EvalSettings) -> EvalReport:
    recording = read_recording(path)
    truth, truth_label = load_truth(recording, settings.truth, truth_topic=settings.truth_topic)
    estimate = load_estimate(recording)
    origin_s = recording.run_origin_s()
    if origin_s is None:
        origin_s = float(estimate.t_s[0])
    if settings.windowed:
        length_s = float(estimate.t_s[-1]) - origin_s
        estimate = estimate.select(_in_window(estimate.t_s, origin_s, settings))
        if len(estimate) < 2:
            raise EvalError(
                f"fewer than two estimate rows between --t-start and --t-end (the run is {length_s:.1f} s long)"
            )
    try:
        offset = 0.0
        if settings.max_offset_s > 0:
            offset = best_time_offset(estimate, truth, settings.max_offset_s, settings.alignment, settings.gap_s(truth))
        availability = recorded_availability(recording)
        subjects = [_subject("estimate", estimate, truth, settings, offset, availability)]
        smoothed_nees = None
        if recording.rows(paths.smoothed_entity("x_m")) >= 2:  # replay --smooth: scored beside
            rows = recording.estimate_rows(paths.smoothed_entity)
            smoothed = Trajectory.of(rows.t_s, rows.pose)
            smoothed = replace(
                smoothed,
                covariance=_covariance(
                    recording, paths.SMOOTHED_COVARIANCE, paths.smoothed_entity("x_m"), len(smoothed)
                ),
            )
            if settings.windowed:
                smoothed = smoothed.select(_in_window(smoothed.t_s, origin_s, settings))
            subjects.append(_subject("smoothed", smoothed, truth, settings, offset, availability))
            if smoothed.covariance is not None:
                smoothed_nees = Consistency.of(_nees(smoothed, truth, settings, offset)[2])
        dr = dead_reckoning(recording, estimate)
        if dr is not None and len(dr) >= 2:
            subjects.append(_subject("dead_reckoning", dr, truth, settings, offset))
        nees_result = None
        nees_series = None
        error_series = None
        if estimate.covariance is not None:
            est, ref, values = _nees(estimate, truth, settings, offset)
            nees_result = Consistency.of(values)
            nees_series = (est.t_s, values)
            error = est.pose - ref.pose
            error[:, 2] = wrap_angle(error[:, 2])
            two_sigma = 2.0 * np.sqrt(np.clip(np.diagonal(est.covariances, axis1=1, axis2=2), 0.0, None))
            # the prior's ±2σ (2 m at t = 0, and at the first measurement, which starts the
            # filter) is not drawn: it would flatten the band the filter has after it
            # the first measurement (a replay's: its first mocap pose): the prior's ±2σ before it
            first = next((e for e in (paths.MEASUREMENT, paths.MOCAP_POSE) if e in recording.tables), None)
            if first is not None:
                two_sigma[est.t_s <= recording.times_s(first)[0]] = np.nan
            error_series = (est.t_s, error, two_sigma)
    except MetricsError as exc:
        raise EvalError(str(exc)) from None
    nis_result = None
    if recording.rows(paths.NIS_VALUE):
        nis = recording.nis()
        if settings.windowed:
            nis = nis[_in_window(recording.times_s(paths.NIS_VALUE), origin_s, settings)]
        nis_result = Consistency.of(nis)
    drift: tuple[DriftPoint, ...] = ()
    odometry, mocap = recorded_odometry(recording), recorded_mocap(recording)
    if odometry is not None and mocap is not None:
        fit = settings.odometry_fit  # the fit's odometry and mocap heading offset, as replay applies them
        measurements = preprocess(
            mocap.t_s,
            mocap.pose,
            rate_hz=settings.mocap_rate_hz,
            yaw_offset_rad=0.0 if fit is None else fit.heading_offset_rad,
        )
        drift = outage_drift(odometry if fit is None else fit.apply(odometry), measurements, truth, settings)
    return EvalReport(
        path.stem,
        truth_label,
        settings.alignment,
        offset,
        tuple(subjects),
        nees_result,
        nees_series,
        error_series,
        nis_result,
        drift,
        smoothed_nees,
        str(path),
        # the recorded truth (not a --truth file) is what the filter fused
        settings.truth is None and recording.settings.get("truth_is_fused") == 1.0,
        (settings.t_start_s, settings.t_end_s),
        settings.rpe,
        pose_source=str(recording.settings.get("pose_source", "mocap")),
        origin_s=origin_s,
    )


def recording_framing(recording: Recording) -> Framing | None:
    """The map's framing of a recording, as its run framed it: the estimate, the truth, the mocap."""
    entities = ((paths.ESTIMATE_POSE, "origins"), (paths.TRUTH_POSE, "positions"), (paths.MOCAP_POSE, "positions"))
    return framing_of(*(recording.vectors(entity, field) for entity, field in entities if recording.rows(entity)))


def write_series(report: EvalReport, recording: Recording, output: Path, blueprint_for: BlueprintFor | None) -> None:
    """The errors over time as series in a recording with the run's application and recording id:
    opened together with the run (``rollo view RUN.rrd RUN.eval.rrd``), the viewer shows them in a
    tab beside the run's views (the blueprint written beside ``output``)."""
    check_output(output)  # before a stream exists: a failed save would leave its data in memory
    rec = rr.RecordingStream(recording.application_id, recording_id=recording.recording_id)
    # the run's layout with an eval tab, also as the .rbl beside (the command's choice)
    # the views of what the run and its series hold (a run without a smoother has no smoother's errors)
    drawn = frozenset(recording.entity_paths()) | report.series_entities()
    framing = recording_framing(recording)
    blueprint = None if blueprint_for is None else blueprint_for(recording.application_id, framing, drawn)
    # written beside and renamed at the end, as every recording: an older series stays whole
    try:
        file = RrdFile(output, None if blueprint is None else (recording.application_id, blueprint))
    except OSError as exc:
        raise EvalError(f"cannot write {output}: {exc.strerror or exc}") from None
    try:
        _write_series(rec, file, report, recording, blueprint)
    except BaseException:
        # interrupted (a signal) or failed half way: nothing of this series is left behind
        with signals_held(), contextlib.suppress(RuntimeError):
            rec.disconnect()
            file.discard()
        raise
    error = file.take_error()
    if error is not None:
        file.discard()
        raise EvalError(f"cannot write {output}: {error.strerror or error}")
    try:
        with signals_held():
            file.commit()
    except OSError as exc:
        raise EvalError(f"cannot write {output}: {exc.strerror or exc}") from None


def _write_series(
    rec: rr.RecordingStream, file: RrdFile, report: EvalReport, recording: Recording, blueprint: rrb.Blueprint | None
) -> None:
    rec.set_sinks(rr.FileSink(file.sink_path), default_blueprint=blueprint)
    styles = Styles()
    origin = recording.run_origin_s()
    times = Timelines(origin if origin is not None else float(recording.estimate_rows().t_s[0]))
    times.state_origin(rec)
    aligned: dict[str, np.ndarray] = {}
    for subject in report.subjects:
        errors = subject.ape
        first_rpe = subject.rpe[0]
        log_errors(
            rec,
            styles,
            times,
            subject.name,
            (errors.t_s, errors.translation_m, errors.rotation_rad),
            (first_rpe.t_s, first_rpe.translation_m),
        )
        aligned.setdefault("truth", subject.reference_xy)
        aligned[subject.name] = subject.aligned_xy
    if report.error_series is not None:
        log_error_bands(rec, styles, times, *report.error_series)
    if report.nees_series is not None:
        t, values = report.nees_series
        log_nees(rec, styles, times, t, values, None if report.nees is None else report.nees.sample_band)
    if report.drift:
        log_drift(
            rec,
            np.array([d.outage_s for d in report.drift]),
            np.array([d.mean_m for d in report.drift]),
            np.array([d.max_m for d in report.drift]),
        )
    log_aligned_map(rec, styles, aligned)
    # a code block: the table's columns stay in a monospaced font, unwrapped
    table = rr.TextDocument(f"```\n{report.table()}\n```", media_type=rr.MediaType.MARKDOWN)
    rec.log(f"{paths.EVAL}/summary", table, static=True)
    rec.flush()
    rec.disconnect()


__all__ = [
    "EvalError",
    "EvalReport",
    "EvalSettings",
    "dead_reckoning_from",
    "evaluate",
    "outage_drift",
    "recorded_trajectory",
    "write_series",
]

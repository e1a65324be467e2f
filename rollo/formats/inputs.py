"""A replay's input as arrays, whatever file it came from: the original's EKF runs and mocap
logs (2016), and MRCLAM robots. rollo's own recordings are read by ``rollo.run.replay``
(reading them needs Rerun)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from datetime import UTC, datetime
from enum import StrEnum
from pathlib import Path

import numpy as np

from rollo.formats.cleaning import clean_stream, overlap_s, usable_covariances
from rollo.formats.mrclam import read_groundtruth, read_odometry, robot_files
from rollo.formats.rollo2016 import (
    FormatError,
    command_from_name,
    measurements,
    odometry_held,
    read_ekf_run,
    read_mocap_log,
)
from rollo.formats.rollo2016 import parse_command as parse_log_command
from rollo.formats.rosbag import (
    ODOMETRY,
    POSE_WITH_COVARIANCE,
    TWIST,
    RosbagError,
    header_offset_s,
    is_bag,
    read_control,
    read_poses,
    topic_type,
)
from rollo.mocap.preprocess import DEFAULT_RATE_HZ, DEFAULT_SAMPLESIZE, PreprocessMode, preprocess
from rollo.numerics.angles import wrap_angle
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import unicycle_wheel_speeds
from rollo.robot.model import datagram_wheel_speeds


class InputFormat(StrEnum):
    """The files ``rollo replay`` reads."""

    EKF_RUN = "rollo-ekf-run"
    MOCAP_LOG = "rollo-mocap-log"
    RRD = "rrd"
    MRCLAM = "mrclam"
    ROSBAG = "rosbag"


#: The 2016 runs carry times relative to their first sample; on the recording's timeline they
#: start at the day they were recorded (2016-02-28, 00:00 UTC), since the hour is not known.
EKF_RUN_EPOCH_S = datetime(2016, 2, 28, tzinfo=UTC).timestamp()


@dataclass(frozen=True, slots=True)
class Reference:
    """What a replay compares its estimate with: a truth, or (a 2016 EKF run) the original's own
    logged estimate, which the regression against the original matches row by row."""

    poses: Trajectory
    label: str  # as the messages name it: "Vicon truth", "truth (/odom)", "logged estimate"
    logged_estimate: bool = False
    fused: bool = False  # the truth is the stream the filter fused (then a score measures its lag)

    @staticmethod
    def logged(poses: Trajectory) -> Reference:
        return Reference(poses, "logged estimate", logged_estimate=True)


@dataclass(frozen=True, slots=True)
class ReplayInput:
    """Arrays of one input, whatever its format."""

    name: str
    odometry: Odometry  # wheel speeds, each held from its stamp
    measurements: Trajectory
    reference: Reference | None
    epoch_s: float = 0.0  # added to the input's times on the recording's timeline
    q: float | None = None  # the noise the input was filtered with, when it says (a 2016 run's name)
    r: float | None = None
    odometry_end_s: float | None = None  # where the last speed's interval ends, when the input says
    #: what the measurements are, as messages and the recording's legend name them: "mocap", or a
    #: bag's "pose estimate /amcl_pose" (an AMCL pose is a localizer's estimate, not mocap)
    pose_source: str = "mocap"

    @property
    def truth(self) -> Trajectory | None:
        """The reference when it is a truth (not the original's logged estimate)."""
        return None if self.reference is None or self.reference.logged_estimate else self.reference.poses

    @property
    def truth_is_fused(self) -> bool:
        """The truth is the stream the filter fused (MRCLAM's Vicon without noise or outages)."""
        return self.reference is not None and self.reference.fused

    @property
    def logged_estimate(self) -> Trajectory | None:
        return self.reference.poses if self.reference is not None and self.reference.logged_estimate else None

    def odometry_at_end(self) -> Odometry:
        """The speeds stamped at the end of their interval, as the original's loop read them
        (the seed policy), where the input says where the last interval ends (the 2016 runs'
        dead-reckoning poses); otherwise held from their stamps as :attr:`odometry`."""
        if self.odometry_end_s is None:
            return self.odometry
        held = self.odometry
        return replace(held, t_s=np.append(held.t_s[1:], self.odometry_end_s))


def _clean_odometry(odometry: Odometry, told: list[str]) -> Odometry:
    keep, dropped = clean_stream("wheel speeds", odometry.t_s, odometry.left_rad_s, odometry.right_rad_s)
    line = dropped.describe(len(keep))
    if line is None:
        return odometry
    if line not in told:
        told.append(line)
    return Odometry(odometry.t_s[keep], odometry.left_rad_s[keep], odometry.right_rad_s[keep])


def _clean_poses(poses: Trajectory, stream: str, told: list[str]) -> Trajectory:
    keep, dropped = clean_stream(stream, poses.t_s, poses.pose)
    if poses.covariance is not None:
        usable = usable_covariances(poses.covariance)
        dropped = replace(dropped, not_numbers=dropped.not_numbers + int((keep & ~usable).sum()))
        keep &= usable
    line = dropped.describe(len(keep))
    if line is None:
        return poses
    told.append(line)
    return Trajectory(poses.t_s[keep], poses.pose[keep], None if poses.covariance is None else poses.covariance[keep])


def clean_input(data: ReplayInput) -> tuple[ReplayInput, list[str]]:
    """The input without what is not data (see :mod:`rollo.formats.cleaning`), and a line for
    each stream something was dropped from; a FormatError when its measurements and its wheel
    speeds do not meet in time (two clocks that disagree)."""
    told: list[str] = []
    held = _clean_odometry(data.odometry, told)
    measurements = _clean_poses(data.measurements, "measurements", told)
    reference = data.reference
    if reference is not None:
        reference = replace(reference, poses=_clean_poses(reference.poses, f"{reference.label} poses", told))
    odometry_t, meas_t = held.t_s, measurements.t_s
    # (one wheel-speed sample is a command held through the whole input: it has no span)
    if len(odometry_t) > 1 and len(meas_t) and overlap_s(odometry_t, meas_t) < 0:
        raise FormatError(
            f"{data.name}: the measurements (stamps {meas_t.min():.6g}..{meas_t.max():.6g} s) and the wheel speeds"
            f" ({odometry_t.min():.6g}..{odometry_t.max():.6g} s) do not meet in time: their clocks disagree"
        )
    return replace(data, odometry=held, measurements=measurements, reference=reference), told


@dataclass(frozen=True, slots=True)
class MocapPreprocessing:
    """How raw mocap samples become the filter's measurements (the 2016 preprocessor)."""

    rate_hz: float = DEFAULT_RATE_HZ
    mode: PreprocessMode = PreprocessMode.LATEST
    samplesize: int = DEFAULT_SAMPLESIZE
    yaw_offset_rad: float = 0.0
    offset_s: float = 0.0  # added to the mocap stamps

    def apply(self, t_s: np.ndarray, pose: np.ndarray, valid: np.ndarray | None = None) -> Trajectory:
        return preprocess(
            t_s + self.offset_s,
            pose,
            valid,
            rate_hz=self.rate_hz,
            mode=self.mode,
            samplesize=self.samplesize,
            yaw_offset_rad=self.yaw_offset_rad,
        )


def detect_format(path: Path) -> InputFormat:
    """The format of an input from its content: a folder is MRCLAM, an .rrd starts with Rerun's
    magic, the 2016 CSVs by their header; anything else is a FormatError naming the formats."""
    if is_bag(path):
        return InputFormat.ROSBAG
    if path.is_dir():
        return InputFormat.MRCLAM
    try:
        with path.open("rb") as handle:
            head = handle.read(64)
    except OSError as exc:
        raise FormatError(f"cannot read {path}: {exc.strerror or exc}") from None
    if head.startswith((b"RRF2", b"RRF1", b"RRF0")):
        return InputFormat.RRD
    first = head.split(b"\n", 1)[0].strip()
    if first.startswith(b"series,t_rel_s"):
        return InputFormat.EKF_RUN
    if first.startswith(b"t_callback_s,x_m,y_m,theta_rad"):
        return InputFormat.MOCAP_LOG
    known = ", ".join(InputFormat)
    raise FormatError(f"{path}: not a format rollo knows from its content; give --format ({known})")


def ekf_run_input(path: Path, offset_s: float = 0.0) -> ReplayInput:
    """An EKF run of the original: its measurements, its odometry and its logged estimate."""
    run = read_ekf_run(path)
    return ReplayInput(
        run.name,
        odometry_held(run.odom),
        measurements(run.meas, offset_s),
        Reference.logged(run.ekf),
        EKF_RUN_EPOCH_S,
        run.q,
        run.r,
        odometry_end_s=float(run.odom.t_s[-1]),
    )


def mocap_log_input(path: Path, command: str | None, mocap: MocapPreprocessing) -> ReplayInput:
    """A mocap log of the original, with the command that was held through it (from the file
    name unless given, e.g. ``forward:12``)."""
    log = read_mocap_log(path)
    datagram = parse_log_command(command) if command else command_from_name(log.name)
    if datagram is None:
        raise FormatError(f"{path}: no command in the file name; give --command, e.g. forward:12")
    speeds = datagram_wheel_speeds(datagram)
    # the command is held through the whole log (its manoeuvres are not labelled)
    samples = log.samples
    odometry = Odometry(samples.t_s[:1].copy(), np.array([speeds.left_rad_s]), np.array([speeds.right_rad_s]))
    return ReplayInput(log.name, odometry, mocap.apply(samples.t_s, samples.pose, log.valid), None)


def outage_mask(t_s: np.ndarray, start_s: float, every_s: float, length_s: float) -> np.ndarray:
    """True inside the outages: ``length_s`` centred in every ``every_s`` period from ``start_s``
    (30, 10 → [10, 20) of each period)."""
    phase: np.ndarray = np.mod(np.asarray(t_s) - start_s, every_s)
    low = (every_s - length_s) / 2.0
    inside: np.ndarray = (phase >= low) & (phase < low + length_s)
    return inside


@dataclass(frozen=True, slots=True)
class SyntheticMocap:
    """Mocap made from a MRCLAM robot's Vicon poses: decimated, noised, withheld in outages."""

    rate_hz: float = DEFAULT_RATE_HZ
    noise: tuple[float, float] = (0.0, 0.0)  # σ of the decimated poses (m, rad)
    outage: tuple[float, float] | None = None  # (every, length) s, withheld mid-period
    seed: int = 0
    yaw_offset_rad: float = 0.0


def mrclam_input(folder: Path, robot_id: int, mocap: SyntheticMocap) -> ReplayInput:
    """A MRCLAM robot: its commands (v, w) as odometry through the unicycle mapping, its Vicon
    poses decimated to the mocap rate and noised as the measurements, the full rate as truth."""
    odometry_file, truth_file = robot_files(folder, robot_id)
    t, v, w = read_odometry(odometry_file)
    left, right = unicycle_wheel_speeds(v, w)
    odometry = Odometry(t, left, right)
    truth = read_groundtruth(truth_file)
    decimated = preprocess(truth.t_s, truth.pose, rate_hz=mocap.rate_hz)
    rng = np.random.default_rng(mocap.seed)
    sigma_m, sigma_rad = mocap.noise
    pose = decimated.pose + rng.standard_normal(decimated.pose.shape) * np.array([sigma_m, sigma_m, sigma_rad])
    pose[:, 2] = wrap_angle(pose[:, 2] + mocap.yaw_offset_rad)
    keep = np.ones(len(decimated.t_s), dtype=bool)
    if mocap.outage is not None:
        keep = ~outage_mask(decimated.t_s, float(t[0]), *mocap.outage)
    meas = Trajectory(decimated.t_s[keep], pose[keep])
    fused = mocap.noise == (0.0, 0.0) and mocap.outage is None  # the measurements are Vicon poses
    name = f"{folder.name} robot {robot_id}"
    return ReplayInput(name, odometry, meas, Reference(truth, "Vicon truth", fused=fused))


@dataclass(frozen=True, slots=True)
class BagTopics:
    """Which topics of a ROS bag are what (``tf``: PARENT, CHILD of a TF topic's transform)."""

    control: str | None = None
    pose: str | None = None
    truth: str | None = None
    tf: tuple[str, str] | None = None


def rosbag_input(path: Path, topics: BagTopics, yaw_offset_rad: float = 0.0) -> ReplayInput:
    """A ROS bag: the control (v, w) as odometry through the unicycle mapping (as MRCLAM's), the
    poses as the measurements (each with its own R when the messages carry a covariance), the
    truth topic as the reference. Header stamps throughout (see :mod:`rollo.formats.rosbag`)."""
    if topics.control is None or topics.pose is None:
        missing = " and ".join(
            name for name, value in (("--control", topics.control), ("--pose", topics.pose)) if not value
        )
        raise RosbagError(f"{path}: a bag replay needs {missing} TOPIC (rollo replay {path} --list shows them)")
    poses = read_poses(path, topics.pose, topics.tf, "measurements")
    # a Twist has no header: only then is the header clock's offset read off the pose topic
    offset = header_offset_s(path, topics.pose) if topic_type(path, topics.control) == TWIST else None
    t, v, w = read_control(path, topics.control, offset)
    left, right = unicycle_wheel_speeds(v, w)
    odometry = Odometry(t, left, right)
    pose = poses.pose.copy()
    pose[:, 2] = wrap_angle(pose[:, 2] + yaw_offset_rad)
    reference = None
    if topics.truth is not None:
        truth = replace(read_poses(path, topics.truth, topics.tf, "truth"), covariance=None)
        reference = Reference(truth, f"truth ({topics.truth})", fused=topics.truth == topics.pose)
    # a pose's own covariance is its measurement's R (x, y, yaw of the message's 6×6)
    return ReplayInput(
        path.name, odometry, replace(poses, pose=pose), reference, pose_source=pose_source(path, topics.pose)
    )


def pose_source(path: Path, topic: str) -> str:
    """What a bag's pose topic is, by its type: a pose with a covariance (AMCL's, a fused
    odometry's) is a localizer's estimate; a bare pose or a transform (a mocap bridge's) is
    named by its topic."""
    kind = topic_type(path, topic)
    return f"pose estimate {topic}" if kind in (POSE_WITH_COVARIANCE, ODOMETRY) else f"poses {topic}"

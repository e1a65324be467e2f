"""``rollo export``: a run as a ROS bag, so RViz, Foxglove and evo open it.

Topics, all in the map's frame ``world`` (the robot's: ``base_link``), stamped with the run's
timestamps (the bag time of each message is its header stamp):

- :data:`ESTIMATE` geometry_msgs/PoseWithCovarianceStamped: every filter row, with its x, y, yaw
  covariance (z, roll and pitch at 1e6: not estimated);
- :data:`MOCAP` and :data:`TRUTH` geometry_msgs/PoseStamped: the mocap samples, the truth;
- :data:`COMMAND` geometry_msgs/TwistStamped: the commanded wheel speeds as (v, w);
- :data:`ODOMETRY` nav_msgs/Odometry: dead reckoning on those wheel speeds from the estimate's
  first pose, at the estimate's stamps, with the commanded twist;
- :data:`TF` tf2_msgs/TFMessage: ``world`` → ``base_link`` at every estimate row, and the truth
  and the mocap as frames of their own (:data:`TRUTH_FRAME`, :data:`MOCAP_FRAME`) at theirs.
  Every frame is a child of ``world``, so no static transform is needed (no ``/tf_static``);
- :data:`ESTIMATE_PATH` (and :data:`SMOOTHED_PATH`) nav_msgs/Path: see :func:`path_stream`.
"""

from __future__ import annotations

import contextlib
import errno
import fnmatch
import os
import shutil
import sqlite3
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from rosbags.rosbag1 import WriterError as WriterError1
from rosbags.rosbag2 import WriterError as WriterError2

from rollo.errors import RolloError
from rollo.formats.rosbag import (
    DEFAULT_ROS2_DISTRO,
    ROBOT_FRAME,
    ROS2_METADATA_VERSIONS,
    WORLD_FRAME,
    PathStream,
    PoseStream,
    Stream,
    TfStream,
    TwistStream,
    metadata_for_version,
    write_bag,
)
from rollo.io.files import partial_path
from rollo.numerics.covariance import covariance_from_upper
from rollo.numerics.trajectory import Trajectory
from rollo.process import signals_held
from rollo.record import paths
from rollo.record.inputs import recorded_odometry
from rollo.record.pose_log import thinned
from rollo.record.reader import Recording, read_recording
from rollo.robot.kinematics import unicycle_of_wheel_speeds
from rollo.run import Report
from rollo.run.eval import dead_reckoning, recorded_trajectory

ESTIMATE = "/rollo/estimate"
#: The RTS smoother's trajectory of a ``replay --smooth`` run, with its covariance
SMOOTHED = "/rollo/smoothed"
MOCAP = "/rollo/mocap"
TRUTH = "/rollo/truth"
COMMAND = "/rollo/cmd_vel"
ODOMETRY = "/rollo/odom"
TF = "/tf"
ESTIMATE_PATH = "/rollo/estimate/path"
SMOOTHED_PATH = "/rollo/smoothed/path"
#: The robot's frame by the truth and by the mocap, beside the estimate's ``base_link``.
TRUTH_FRAME = "base_link_truth"
MOCAP_FRAME = "base_link_mocap"
#: A path holds a pose of each span this long (s): 10 Hz draws a smooth line at a robot's speeds.
PATH_POSE_STEP_S = 0.1
#: A growing path is published at most this often (s) …
PATH_PERIOD_S = 1.0
#: … and once it has grown by this share since the last message: each message holds the whole
#: path so far, so a path at a fixed rate would grow the bag with the square of the run's length
#: (MRCLAM Dataset6's 900 s at 1 Hz: 310 MB); by 5 % it is 97 messages, 14 MB, where 2 % was 35 MB.
PATH_GROWTH = 0.05
#: What a bag's name ends in, and what it becomes.
BAG_KINDS = {".bag": "ROS 1 bag", ".mcap": "MCAP file (ROS 2)", "": "ROS 2 bag folder (sqlite3)"}


class ExportError(RolloError):
    """A run that cannot be exported where asked."""


@dataclass(frozen=True, slots=True)
class ExportOutcome:
    output: Path
    kind: str
    messages: dict[str, int]  # topic → messages written


def _poses(recording: Recording, entity: str, heading: str, field: str) -> Trajectory | None:
    """The entity's poses, as eval reads them; None without them or without a heading for each."""
    if not recording.rows(entity):
        return None
    trajectory = recorded_trajectory(recording, entity, heading, field)
    return None if np.isnan(trajectory.theta).any() else trajectory


def path_stream(topic: str, trajectory: Trajectory, whole: bool = False) -> PathStream:
    """The trajectory as nav_msgs/Path messages of its poses every :data:`PATH_POSE_STEP_S`: the
    path so far, published every :data:`PATH_PERIOD_S` once it has grown by :data:`PATH_GROWTH`,
    and whole at the last stamp; ``whole``: one message at the first stamp holding all of it
    (the smoothed trajectory, known whole once the run is over)."""
    keep = thinned(trajectory.t_s, PATH_POSE_STEP_S)  # the first pose of each span, and the last
    if keep[-1] != len(trajectory) - 1:
        keep = np.append(keep, len(trajectory) - 1)
    poses = Trajectory(trajectory.t_s[keep], trajectory.pose[keep])
    t = poses.t_s
    if whole:
        return PathStream(topic, poses, np.array([len(t)]), t[:1].copy())
    ends, stamps = [], []
    last_t, last_end = -np.inf, 0
    for i, t_i in enumerate(t.tolist()):
        end = i + 1
        if t_i - last_t >= PATH_PERIOD_S and end >= (1.0 + PATH_GROWTH) * last_end:
            ends.append(end)
            stamps.append(t_i)
            last_t, last_end = t_i, end
    if last_end != len(t):
        ends.append(len(t))
        stamps.append(float(t[-1]))
    return PathStream(topic, poses, np.array(ends), np.array(stamps))


def run_streams(recording: Recording) -> list[Stream]:
    """The run's estimate, mocap, truth, commands and odometry as bag streams, with their /tf
    frames and the paths of the estimate and the smoothed trajectory."""
    streams: list[Stream] = []
    estimate = recording.estimate_rows() if recording.rows(paths.state_entity("x_m")) else None
    if estimate is not None:
        if recording.rows(paths.ESTIMATE_COVARIANCE) == len(estimate):
            upper = recording.scalar_rows(paths.ESTIMATE_COVARIANCE, len(paths.COVARIANCE_FIELDS))
            estimate = replace(estimate, covariance=covariance_from_upper(upper))
        streams.append(PoseStream(ESTIMATE, estimate))
        streams.append(TfStream(TF, estimate, WORLD_FRAME, ROBOT_FRAME))
        streams.append(path_stream(ESTIMATE_PATH, estimate))
    if recording.rows(paths.smoothed_entity("x_m")):  # a replay --smooth: the best trajectory afterwards
        smoothed = recording.estimate_rows(paths.smoothed_entity)
        if recording.rows(paths.SMOOTHED_COVARIANCE) == len(smoothed):
            upper = recording.scalar_rows(paths.SMOOTHED_COVARIANCE, len(paths.COVARIANCE_FIELDS))
            smoothed = replace(smoothed, covariance=covariance_from_upper(upper))
        streams.append(PoseStream(SMOOTHED, smoothed))
        streams.append(path_stream(SMOOTHED_PATH, smoothed, whole=True))
    for topic, entity, frame in ((MOCAP, paths.MOCAP_POSE, MOCAP_FRAME), (TRUTH, paths.TRUTH_POSE, TRUTH_FRAME)):
        poses = _poses(recording, entity, entity, "positions")
        if poses is not None:
            streams.append(PoseStream(topic, poses))
            streams.append(TfStream(TF, poses, WORLD_FRAME, frame))
    odometry = recorded_odometry(recording)
    if odometry is not None:
        v, w = unicycle_of_wheel_speeds(odometry.left_rad_s, odometry.right_rad_s)
        streams.append(TwistStream(COMMAND, odometry.t_s, v, w))
        if estimate is not None:
            reckoned = dead_reckoning(recording, Trajectory.of(estimate.t_s, estimate.pose))  # at its stamps
            if reckoned is None:
                return streams
            held = np.clip(np.searchsorted(odometry.t_s, reckoned.t_s, side="right") - 1, 0, len(v) - 1)
            twist = np.column_stack([v[held], w[held]])
            streams.append(PoseStream(ODOMETRY, reckoned, twist=twist))
    return streams


#: What a ROS 2 bag folder that rollo export (or rosbag2) writes holds: only these may be replaced.
BAG_FOLDER_FILES = ("metadata.yaml", "*.db3", "*.db3-shm", "*.db3-wal", "*.mcap")


def _is_bag_folder(folder: Path) -> bool:
    """A ROS 2 bag folder: its metadata.yaml and storage files, nothing else (no subfolder)."""
    entries = list(folder.iterdir())
    return (folder / "metadata.yaml").is_file() and all(
        entry.is_file() and any(fnmatch.fnmatch(entry.name, pattern) for pattern in BAG_FOLDER_FILES)
        for entry in entries
    )


def _check_output(output: Path, overwrite: bool) -> None:
    """An output export may write: a new name, or (``overwrite``) a bag of the same kind; never a
    folder that holds anything but a bag."""
    if not output.parent.is_dir():
        raise ExportError(f"cannot write {output}: folder {output.parent} does not exist")
    if not output.exists() and not output.is_symlink():
        return
    if not overwrite:
        raise ExportError(f"{output} exists: give --overwrite to replace it, or another name")
    if output.is_dir() and output.suffix:
        raise ExportError(f"{output} is a folder: a {BAG_KINDS[output.suffix]} is a file, give another name")
    if output.is_dir() and not _is_bag_folder(output):
        held = sorted(entry.name for entry in output.iterdir())
        listing = ", ".join(held[:5]) + (", …" if len(held) > 5 else "") if held else "nothing"
        raise ExportError(
            f"{output} is a folder that is not a ROS 2 bag (it holds {listing}): --overwrite replaces only a bag"
            " folder (metadata.yaml and its storage files); give another name"
        )
    if not output.is_dir() and not output.suffix:
        raise ExportError(f"{output} is a file: a ROS 2 bag is a folder, give another name")


def _remove(path: Path) -> None:
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path, ignore_errors=True)
    elif path.exists() or path.is_symlink():
        with contextlib.suppress(OSError):
            path.unlink()


def export_run(
    run: Path,
    output: Path,
    overwrite: bool = False,
    status: Report | None = None,
    ros2_distro: str = DEFAULT_ROS2_DISTRO,
) -> ExportOutcome:
    """Write the run as a bag at ``output`` (kind by its suffix, see :data:`BAG_KINDS`): written
    beside and put in place at the end, so a failed or interrupted export leaves an older output
    as it was and nothing of its own behind; ``overwrite`` replaces only a bag. ``status`` is
    told what is being done ("exporting RUN | reading", "… | 2000/13060 messages"). A ROS 2 bag
    is written for ``ros2_distro`` (:data:`rollo.formats.rosbag.ROS2_METADATA_VERSIONS`)."""
    output = Path(os.path.abspath(output))  # "-o ." names the folder it is
    kind = BAG_KINDS.get(output.suffix)
    if kind is None:
        raise ExportError(f"{output}: a bag is a .bag, a .mcap or a folder (no suffix), not {output.suffix}")
    _check_output(output, overwrite)
    tell = status or (lambda _: None)
    tell(f"exporting {run.name} | reading")
    streams = run_streams(read_recording(run))
    if not streams:
        raise ExportError(f"{run}: nothing to export (no estimate, mocap, truth or wheel speeds)")
    # the bag is written under its own name (a ROS 2 folder names its storage file after itself)
    # in a hidden folder beside the output, then moved into place
    work = partial_path(output)
    old = work / "replaced"
    try:
        with signals_held():
            work.mkdir()
        bag = work / output.name
        progress = lambda done, total: tell(f"exporting {run.name} | {done}/{total} messages")  # noqa: E731
        write_for_distro(bag, streams, progress, ros2_distro)
        with signals_held():  # the old output out, the new one in: whole, or not at all
            if output.is_dir():
                os.replace(output, old)
            os.replace(bag, output)
    except (OSError, sqlite3.Error, WriterError1, WriterError2) as exc:
        raise ExportError(f"cannot write {output}: {_reason(exc)}") from None
    finally:
        with signals_held():
            _remove(work)
    counts: dict[str, int] = {}
    for stream in streams:  # /tf's frames are one topic
        counts[stream.topic] = counts.get(stream.topic, 0) + len(stream)
    return ExportOutcome(output, kind, counts)


def write_for_distro(
    bag: Path,
    streams: Sequence[Stream],
    progress: Callable[[int, int], None] | None = None,
    ros2_distro: str = DEFAULT_ROS2_DISTRO,
) -> None:
    """:func:`~rollo.formats.rosbag.write_bag`, a ROS 2 folder's metadata then at the version
    ``ros2_distro`` reads (rosbags writes 8 or 9). ``ROLLO_ROS_SERIALIZER=rosbags`` serializes
    through rosbags' message objects (the array serializer turned off)."""
    objects = os.environ.get("ROLLO_ROS_SERIALIZER", "") == "rosbags"
    write_bag(bag, streams, progress, ros2_distro, objects=objects)
    version = ROS2_METADATA_VERSIONS[ros2_distro]
    if version < 8 and not bag.suffix:
        rewrite_metadata(bag, version)


def rewrite_metadata(folder: Path, version: int) -> None:
    """A ROS 2 folder's ``metadata.yaml``, and the copy in its sqlite3 database, at ``version``."""
    from io import StringIO

    from ruamel.yaml import YAML

    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    path = folder / "metadata.yaml"
    written = yaml.load(path.read_text())
    information = metadata_for_version(written["rosbag2_bagfile_information"], version)
    text = StringIO()
    yaml.dump({"rosbag2_bagfile_information": information}, text)
    path.write_text(text.getvalue())
    for database in folder.glob("*.db3"):  # Iron and later read the metadata kept in the database
        inner = StringIO()
        yaml.dump(information, inner)
        with contextlib.closing(sqlite3.connect(database)) as connection, connection:
            connection.execute(
                "UPDATE metadata SET metadata_version = ?, metadata = ?", (version, inner.getvalue().strip())
            )


def _reason(exc: BaseException) -> str:
    if isinstance(exc, sqlite3.Error) and getattr(exc, "sqlite_errorcode", None) == sqlite3.SQLITE_FULL:
        return os.strerror(errno.ENOSPC)  # a ROS 2 bag's database on a full disk
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    cause = exc.__cause__ or exc.__context__
    if isinstance(cause, OSError) and cause.strerror:
        return cause.strerror
    return str(exc) or type(exc).__name__


__all__ = [
    "BAG_KINDS",
    "COMMAND",
    "ESTIMATE",
    "ESTIMATE_PATH",
    "MOCAP",
    "MOCAP_FRAME",
    "ODOMETRY",
    "SMOOTHED",
    "SMOOTHED_PATH",
    "TF",
    "TRUTH",
    "TRUTH_FRAME",
    "ExportError",
    "ExportOutcome",
    "export_run",
    "path_stream",
    "rewrite_metadata",
    "run_streams",
    "write_for_distro",
]

"""ROS bags in and out, through ``rosbags``: ROS 1 ``.bag`` files, ROS 2 bag folders (sqlite3 or
mcap storage) and single ``.mcap`` files, as the arrays a replay needs (in), and a run's arrays
as standard messages (out, :func:`write_bag`).

- control (:func:`read_control`): geometry_msgs Twist or TwistStamped command velocities, or
  nav_msgs Odometry's twist: (stamps, v m/s forward, w rad/s counter-clockwise);
- poses (:func:`read_poses`): geometry_msgs PoseStamped (mocap_optitrack, vrpn_client_ros,
  natnet_ros2), PoseWithCovarianceStamped and nav_msgs Odometry (their x, y, yaw covariance
  with them), or tf2_msgs TFMessage for one PARENT → CHILD transform: (stamps, (n, 3) x, y, yaw).

Time is the header stamp, not the time the bag recorded the message: a mocap pose is stamped
when it was measured, and a simulation's header stamps run on its own clock. A message without
a header (Twist) or with a zero stamp has only its receive time; it is moved onto the header
clock by the median offset (header − receive) of the bag's stamped messages, so that commands
and poses share one clock. Messages are put in stamp order; of equal stamps the last is kept.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Concatenate, ParamSpec, TypeVar

import numpy as np

from rollo.formats import ros_wire
from rollo.formats.rollo2016 import FormatError
from rollo.numerics.timeseries import last_per_stamp
from rollo.numerics.trajectory import Trajectory

TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
ODOMETRY = "nav_msgs/msg/Odometry"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
POSE_WITH_COVARIANCE = "geometry_msgs/msg/PoseWithCovarianceStamped"
TF = "tf2_msgs/msg/TFMessage"
CONTROL_TYPES = (TWIST, TWIST_STAMPED, ODOMETRY)
POSE_TYPES = (POSE_STAMPED, POSE_WITH_COVARIANCE, ODOMETRY, TF)
#: Rows and columns of x, y and yaw in a ROS 6×6 pose covariance (x, y, z, rot x, rot y, rot z).
_PLANAR = (0, 1, 5)


class RosbagError(FormatError):
    """A bag that cannot give what was asked: not readable, no such topic, a wrong type, empty."""


def _one_line(error: BaseException) -> str:
    """An error's message on one line, at most 200 characters (a parser's may hold the bytes it
    choked on, lines of them)."""
    text = " ".join(str(error).split())
    return text if len(text) <= 200 else text[:199] + "…"


P = ParamSpec("P")
R = TypeVar("R")


def _read_as_bag(read: Callable[Concatenate[Path, P], R]) -> Callable[Concatenate[Path, P], R]:
    """A read of a bag whose every failure is a :class:`RosbagError` of one line: a corrupt bag
    makes rosbags (and sqlite, the MCAP and CDR decoders under it) raise whatever its bytes lead
    it to (a ReaderError, an AssertionError, a UnicodeDecodeError, a MemoryError for a length
    field that asks for 40 GiB); none of that is a user's internal error."""

    def guarded(path: Path, /, *args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return read(path, *args, **kwargs)
        except RosbagError:
            raise
        except Exception as exc:  # the bag's bytes, not rollo: see above
            text = _one_line(exc)
            reason = f"{type(exc).__name__}: {text}" if text else type(exc).__name__
            raise RosbagError(f"{path}: not a readable ROS bag (corrupt? {reason})") from None

    guarded.__name__, guarded.__qualname__, guarded.__doc__ = read.__name__, read.__qualname__, read.__doc__
    return guarded


@dataclass(frozen=True, slots=True)
class Topic:
    name: str
    msgtype: str
    count: int


def is_bag(path: Path) -> bool:
    """A ROS 1 bag, a single MCAP file, or a ROS 2 bag folder."""
    return path.suffix in (".bag", ".mcap") or (path.is_dir() and (path / "metadata.yaml").is_file())


class _Bag:
    def __init__(self, path: Path) -> None:
        # rosbags is imported where a bag is read or written: the commands that never touch a bag
        # (a replay of a recording) do not pay for it
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        self.path = path
        try:
            self.reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
            self.reader.open()
        except (AnyReaderError, OSError, ValueError) as exc:
            raise RosbagError(f"{path}: not a readable ROS bag ({_one_line(exc)})") from None

    def topics(self) -> list[Topic]:
        counts: dict[str, Topic] = {}
        for c in self.reader.connections:
            known = counts.get(c.topic)
            counts[c.topic] = Topic(c.topic, c.msgtype, c.msgcount + (known.count if known else 0))
        return sorted(counts.values(), key=lambda t: t.name)

    def messages(self, topic: str, allowed: tuple[str, ...], what: str) -> Iterator[tuple[int, str, Any]]:
        """(receive time ns, type, message) of ``topic``, or a one-line error when the topic is
        missing, of another type, or empty."""
        connections = [c for c in self.reader.connections if c.topic == topic]
        if not connections:
            listing = ", ".join(f"{t.name} ({t.msgtype})" for t in self.topics()) or "none"
            raise RosbagError(f"{self.path}: no topic {topic} for the {what} (the bag has: {listing})")
        msgtype = connections[0].msgtype
        if msgtype not in allowed:
            short = ", ".join(t.split("/")[-1] for t in allowed)
            raise RosbagError(f"{self.path}: {topic} is {msgtype}; the {what} takes {short}")
        if not sum(c.msgcount for c in connections):
            raise RosbagError(f"{self.path}: {topic} has no messages")
        for connection, receive_ns, raw in self.reader.messages(connections=connections):
            yield receive_ns, msgtype, self.reader.deserialize(raw, connection.msgtype)

    def close(self) -> None:
        self.reader.close()


@_read_as_bag
def list_topics(path: Path) -> list[Topic]:
    """Every topic of the bag with its type and message count."""
    bag = _Bag(path)
    try:
        return bag.topics()
    finally:
        bag.close()


def _stamp_s(header: Any) -> float:
    return float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9


def yaw_of(q: Any) -> float:
    """Heading about +Z of a quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _planar(covariance: Any) -> np.ndarray:
    full = np.asarray(covariance, dtype=np.float64).reshape(6, 6)
    planar: np.ndarray = full[np.ix_(_PLANAR, _PLANAR)]
    return planar


def _on_header_clock(stamps: np.ndarray, receive_s: np.ndarray, header_offset_s: float | None) -> np.ndarray:
    """Stamps where a message had one; elsewhere its receive time on the header clock."""
    missing = ~(stamps > 0.0)
    if missing.any():
        stamps = stamps.copy()
        stamps[missing] = receive_s[missing] + (header_offset_s or 0.0)
    return stamps


def _ordered(t: np.ndarray, *columns: np.ndarray) -> tuple[np.ndarray, ...]:
    keep = last_per_stamp(t)
    return (t[keep], *(c[keep] for c in columns))


@_read_as_bag
def read_control(path: Path, topic: str, header_offset_s: float | None = None) -> tuple[np.ndarray, ...]:
    """(stamps s, v m/s, w rad/s) of a command or odometry topic; messages without a stamp take
    their receive time plus ``header_offset_s``."""
    bag = _Bag(path)
    try:
        rows = []
        for receive_ns, msgtype, msg in bag.messages(topic, CONTROL_TYPES, "control"):
            if msgtype == TWIST:
                stamp, twist = 0.0, msg
            elif msgtype == TWIST_STAMPED:
                stamp, twist = _stamp_s(msg.header), msg.twist
            else:
                stamp, twist = _stamp_s(msg.header), msg.twist.twist
            rows.append((stamp, receive_ns * 1e-9, float(twist.linear.x), float(twist.angular.z)))
    finally:
        bag.close()
    data = np.array(rows, dtype=np.float64)
    t = _on_header_clock(data[:, 0], data[:, 1], header_offset_s)
    return _ordered(t, data[:, 2], data[:, 3])


@_read_as_bag
def read_poses(path: Path, topic: str, tf: tuple[str, str] | None = None, what: str = "poses") -> Trajectory:
    """The planar poses of a pose topic (or of the ``tf`` PARENT → CHILD transform of a TF topic),
    by their header stamps, with their x, y, yaw covariance when the messages carry one."""
    bag = _Bag(path)
    t: list[float] = []
    pose: list[tuple[float, float, float]] = []
    covariance: list[np.ndarray] = []
    try:
        for _, msgtype, msg in bag.messages(topic, POSE_TYPES, what):
            if msgtype == TF:
                if tf is None:
                    raise RosbagError(f"{path}: {topic} is {TF}: give --tf PARENT:CHILD, the transform to read")
                for transform in msg.transforms:
                    if transform.header.frame_id.lstrip("/") == tf[0] and transform.child_frame_id.lstrip("/") == tf[1]:
                        move = transform.transform
                        t.append(_stamp_s(transform.header))
                        pose.append((move.translation.x, move.translation.y, yaw_of(move.rotation)))
                continue
            if msgtype == POSE_STAMPED:
                p = msg.pose
            else:  # PoseWithCovarianceStamped, Odometry: a pose with its covariance
                p = msg.pose.pose
                covariance.append(_planar(msg.pose.covariance))
            t.append(_stamp_s(msg.header))
            pose.append((p.position.x, p.position.y, yaw_of(p.orientation)))
    finally:
        bag.close()
    if not t:
        frames = f" {tf[0]} → {tf[1]}" if tf is not None else ""
        raise RosbagError(f"{path}: {topic} has no{frames} poses")
    times = np.array(t)
    poses = np.array(pose, dtype=np.float64)
    cov = np.array(covariance) if covariance else None
    keep = last_per_stamp(times)
    return Trajectory(times[keep], poses[keep], None if cov is None else cov[keep])


def topic_type(path: Path, topic: str) -> str | None:
    """The message type of ``topic`` (None: the bag has no such topic)."""
    return next((t.msgtype for t in list_topics(path) if t.name == topic), None)


@_read_as_bag
def header_offset_s(path: Path, topic: str) -> float | None:
    """Median header stamp − receive time of a stamped topic (s): the header clock's offset."""
    bag = _Bag(path)
    try:
        offsets = []
        for receive_ns, msgtype, msg in bag.messages(topic, POSE_TYPES + CONTROL_TYPES, "clock"):
            header = msg.transforms[0].header if msgtype == TF and msg.transforms else getattr(msg, "header", None)
            if header is not None and _stamp_s(header) > 0.0:
                offsets.append(_stamp_s(header) - receive_ns * 1e-9)
    finally:
        bag.close()
    return float(np.median(offsets)) if offsets else None


# --- out ----------------------------------------------------------------------------------------

#: The frame a run's poses are in (the map's), and the robot's.
WORLD_FRAME = "world"
ROBOT_FRAME = "base_link"


@dataclass(frozen=True, slots=True)
class PoseStream:
    """Planar poses to write on ``topic``: with covariances they are PoseWithCovarianceStamped;
    ``twist`` (n, 2) v (m/s), w (rad/s) makes them nav_msgs Odometry."""

    topic: str
    poses: Trajectory
    twist: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.poses)


@dataclass(frozen=True, slots=True)
class TwistStream:
    """Command velocities to write as TwistStamped: stamps (s), v (m/s), w (rad/s)."""

    topic: str
    t_s: np.ndarray
    v_m_s: np.ndarray
    w_rad_s: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True, slots=True)
class TfStream:
    """Transforms ``parent`` → ``child`` at planar poses, one tf2_msgs/TFMessage each (the
    streams of one topic, ``/tf``, are written as one, in stamp order)."""

    topic: str
    poses: Trajectory
    parent: str
    child: str

    def __len__(self) -> int:
        return len(self.poses)


@dataclass(frozen=True, slots=True)
class PathStream:
    """nav_msgs/Path messages of one trajectory: the k-th holds ``poses[:ends[k]]``, stamped ``t_s[k]``."""

    topic: str
    poses: Trajectory
    ends: np.ndarray
    t_s: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)


Stream = PoseStream | TwistStream | TfStream | PathStream
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
PATH = "nav_msgs/msg/Path"


def typestore(ros1: bool) -> Any:
    """The message types a bag is written with: ROS 1's (Noetic, with tf2_msgs/TFMessage, which
    rosbags' Noetic store leaves out; its MD5 is the real one) or ROS 2's (Humble)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    if not ros1:
        return get_typestore(Stores.ROS2_HUMBLE)
    store = get_typestore(Stores.ROS1_NOETIC)
    store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
    return store


#: Where a planar (x, y, yaw) covariance's nine values go in ROS's row-major 6×6.
_PLANAR_IN_6X6 = np.array([6 * row + column for row in _PLANAR for column in _PLANAR])
#: z, roll and pitch are not estimated: a large variance says so (ROS's convention).
_UNESTIMATED_6X6 = np.zeros(36)
_UNESTIMATED_6X6[[14, 21, 28]] = 1e6


def _covariances_6x6(planar: np.ndarray) -> np.ndarray:
    """(n, 3, 3) planar covariances as (n, 36): ROS's row-major 6×6 of each."""
    full = np.tile(_UNESTIMATED_6X6, (len(planar), 1))
    full[:, _PLANAR_IN_6X6] = planar.reshape(len(planar), 9)
    return full


def _twist_msg(store: Any, v: float, w: float) -> Any:
    vector = store.types["geometry_msgs/msg/Vector3"]
    return store.types["geometry_msgs/msg/Twist"](linear=vector(x=v, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=w))


def _stamps(t_s: np.ndarray) -> tuple[list[int], list[int], list[int]]:
    """(sec, nanosec) of each stamp as ROS writes them (nanosec rounded, at most 999 999 999) and
    each message's bag time (ns)."""
    t = np.asarray(t_s, dtype=np.float64)
    sec = np.floor(t)
    nanosec = np.minimum(999_999_999, np.rint((t - sec) * 1e9))
    return sec.astype(np.int64).tolist(), nanosec.astype(np.int64).tolist(), np.rint(t * 1e9).astype(np.int64).tolist()


def _header_type(store: Any) -> Callable[[int, int, int, str], Any]:
    """std_msgs Header of the store as ``header(k, sec, nanosec, frame_id)``: ROS 1's has a
    sequence number, the message's count on its topic from 0 (as a ROS 1 publisher's); ROS 2's
    has none."""
    header = store.types["std_msgs/msg/Header"]
    time = store.types["builtin_interfaces/msg/Time"]
    if "seq" in getattr(header, "__dataclass_fields__", {}):
        return lambda k, sec, ns, frame: header(seq=k, stamp=time(sec=sec, nanosec=ns), frame_id=frame)
    return lambda _, sec, ns, frame: header(stamp=time(sec=sec, nanosec=ns), frame_id=frame)


def _kind(stream: Stream) -> str:
    if isinstance(stream, TfStream):
        return TF_MESSAGE
    if isinstance(stream, PathStream):
        return PATH
    if isinstance(stream, TwistStream):
        return TWIST_STAMPED
    if stream.twist is not None:
        return ODOMETRY
    return POSE_WITH_COVARIANCE if stream.poses.covariance is not None else POSE_STAMPED


def _wire_stamps(t_s: np.ndarray) -> tuple[ros_wire.Stamped, np.ndarray]:
    """The stamps as :mod:`rollo.formats.ros_wire` takes them, and each message's bag time (ns)."""
    sec, nanosec, bag_ns = _stamps(t_s)
    return ros_wire.Stamped(np.array(sec), np.array(nanosec)), np.array(bag_ns, dtype=np.int64)


def _serialized(store: Any, stream: Stream, wire: ros_wire.Wire) -> tuple[np.ndarray, list[bytes]]:
    """(bag time ns, bytes) of the stream's messages, made for all rows at once."""
    if isinstance(stream, TwistStream):
        stamps, bag_ns = _wire_stamps(stream.t_s)
        return bag_ns, ros_wire.twist_stamped(wire, stamps, stream.v_m_s, stream.w_rad_s, ROBOT_FRAME)
    if isinstance(stream, PathStream):
        pose_stamps, _ = _wire_stamps(stream.poses.t_s)
        stamps, bag_ns = _wire_stamps(stream.t_s)
        return bag_ns, ros_wire.path(wire, pose_stamps, stream.poses.pose, stream.ends, stamps, WORLD_FRAME)
    stamps, bag_ns = _wire_stamps(stream.poses.t_s)
    pose = stream.poses.pose
    if isinstance(stream, TfStream):
        return bag_ns, ros_wire.tf_message(wire, stamps, pose, stream.parent, stream.child)
    kind = _kind(stream)
    if kind == POSE_STAMPED:
        return bag_ns, ros_wire.pose_stamped(wire, stamps, pose, WORLD_FRAME)
    covariance = (
        np.zeros((len(pose), 36)) if stream.poses.covariance is None else _covariances_6x6(stream.poses.covariance)
    )
    if kind == POSE_WITH_COVARIANCE:
        return bag_ns, ros_wire.pose_with_covariance_stamped(wire, stamps, pose, covariance, WORLD_FRAME)
    assert stream.twist is not None
    return bag_ns, ros_wire.odometry(wire, stamps, pose, covariance, stream.twist, WORLD_FRAME, ROBOT_FRAME)


def _pose_msg(store: Any, x: float, y: float, qz: float, qw: float) -> Any:
    types = store.types
    point, quaternion = types["geometry_msgs/msg/Point"], types["geometry_msgs/msg/Quaternion"]
    return types["geometry_msgs/msg/Pose"](
        position=point(x=x, y=y, z=0.0), orientation=quaternion(x=0.0, y=0.0, z=qz, w=qw)
    )


def _planar_rows(poses: Trajectory) -> Iterator[tuple[float, float, float, float]]:
    half = 0.5 * poses.pose[:, 2]
    xy = poses.pose[:, :2].T.tolist()
    return zip(xy[0], xy[1], np.sin(half).tolist(), np.cos(half).tolist(), strict=True)


def _messages(store: Any, stream: Stream) -> Iterator[tuple[int, Any]]:
    """The stream's messages as rosbags' objects, (bag time in ns, message), made one at a time
    (``ROLLO_ROS_SERIALIZER=rosbags``: :func:`_serialized` is the same bytes, faster): a bag's
    180 000 messages held at once had Python's collector walk them over and over."""
    types = store.types
    header = _header_type(store)
    if isinstance(stream, TfStream):
        sec, nanosec, bag_ns = _stamps(stream.poses.t_s)
        vector = types["geometry_msgs/msg/Vector3"]
        for i, row in enumerate(_planar_rows(stream.poses)):
            pose = _pose_msg(store, *row)
            translation = vector(x=pose.position.x, y=pose.position.y, z=0.0)
            move = types["geometry_msgs/msg/Transform"](translation=translation, rotation=pose.orientation)
            stamped = types["geometry_msgs/msg/TransformStamped"](
                header=header(0, sec[i], nanosec[i], stream.parent), child_frame_id=stream.child, transform=move
            )
            yield bag_ns[i], types[TF_MESSAGE](transforms=[stamped])
        return
    if isinstance(stream, PathStream):
        sec, nanosec, _ = _stamps(stream.poses.t_s)
        elements = [
            types[POSE_STAMPED](header=header(0, sec[i], nanosec[i], WORLD_FRAME), pose=_pose_msg(store, *row))
            for i, row in enumerate(_planar_rows(stream.poses))
        ]
        sec, nanosec, bag_ns = _stamps(stream.t_s)
        for k, end in enumerate(stream.ends.tolist()):
            yield bag_ns[k], types[PATH](header=header(k, sec[k], nanosec[k], WORLD_FRAME), poses=elements[:end])
        return
    if isinstance(stream, TwistStream):
        sec, nanosec, bag_ns = _stamps(stream.t_s)
        rows = zip(stream.v_m_s.tolist(), stream.w_rad_s.tolist(), strict=True)
        for k, (v, w) in enumerate(rows):
            msg = types[TWIST_STAMPED](header=header(k, sec[k], nanosec[k], ROBOT_FRAME), twist=_twist_msg(store, v, w))
            yield bag_ns[k], msg
        return
    poses = stream.poses
    kind = _kind(stream)
    sec, nanosec, bag_ns = _stamps(poses.t_s)
    covariance = None if poses.covariance is None else _covariances_6x6(poses.covariance)
    for i, row in enumerate(_planar_rows(poses)):
        stamp = header(i, sec[i], nanosec[i], WORLD_FRAME)
        pose = _pose_msg(store, *row)
        if kind == POSE_STAMPED:
            yield bag_ns[i], types[POSE_STAMPED](header=stamp, pose=pose)
            continue
        cov = covariance[i] if covariance is not None else np.zeros(36)
        with_cov = types["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=cov)
        if kind == POSE_WITH_COVARIANCE:
            yield bag_ns[i], types[POSE_WITH_COVARIANCE](header=stamp, pose=with_cov)
            continue
        assert stream.twist is not None
        twist = types["geometry_msgs/msg/TwistWithCovariance"](
            twist=_twist_msg(store, *stream.twist[i].tolist()), covariance=np.zeros(36)
        )
        yield bag_ns[i], types[ODOMETRY](header=stamp, child_frame_id=ROBOT_FRAME, pose=with_cov, twist=twist)


#: A bag's writer tells its progress every this many messages.
PROGRESS_EVERY = 2000

#: The ROS 2 releases a bag folder is written for, and the ``metadata.yaml`` version each one's
#: rosbag2 reads (``rosbag2_storage``'s ``BagMetadata::version``): Humble reads up to 5 (its
#: QoS profiles a YAML string); Jazzy's first releases 8; 9 (QoS profiles a YAML list, which
#: Humble refuses) from Kilted on.
ROS2_METADATA_VERSIONS = {"humble": 5, "jazzy": 8, "kilted": 9, "rolling": 9}
#: The oldest ROS 2 release still supported (Humble, until May 2027): what every newer one reads too.
DEFAULT_ROS2_DISTRO = "humble"
#: The metadata fields that came with a version (rosbag2's ``yaml.hpp``): older ones go without.
_METADATA_FIELD_SINCE = {"custom_data": 6, "ros_distro": 8}
_TOPIC_FIELD_SINCE = {"type_description_hash": 7}


def metadata_for_version(information: dict[str, Any], version: int) -> dict[str, Any]:
    """A ``rosbag2_bagfile_information`` as ``version`` writes it: the fields that came later left
    out (rosbags writes 8 or 9; 5 to 7 are 8 without them, the QoS profiles a string in both)."""
    if version >= 8:
        return {**information, "version": version}
    kept = {k: v for k, v in information.items() if _METADATA_FIELD_SINCE.get(k, 0) <= version}
    kept["version"] = version
    kept["topics_with_message_count"] = [
        {
            **topic,
            "topic_metadata": {
                k: v for k, v in topic["topic_metadata"].items() if _TOPIC_FIELD_SINCE.get(k, 0) <= version
            },
        }
        for topic in information["topics_with_message_count"]
    ]
    return kept


def write_bag(
    path: Path,
    streams: Sequence[Stream],
    progress: Callable[[int, int], None] | None = None,
    ros2_distro: str = DEFAULT_ROS2_DISTRO,
    objects: bool = False,
) -> None:
    """A bag of the streams, by ``path``'s suffix: ``.bag`` a ROS 1 bag, ``.mcap`` a single MCAP
    file, else a ROS 2 bag folder (sqlite3). Each message's bag time is its header stamp.
    ``progress(written, total)`` is told every :data:`PROGRESS_EVERY` messages and at the end.
    A ROS 2 bag is written for ``ros2_distro`` (:data:`ROS2_METADATA_VERSIONS`): the form of its
    topics' QoS profiles (in an MCAP file's channels too) and its metadata's version, 8 or 9
    (older ones: :func:`rollo.run.export.rewrite_metadata`). Messages are serialized for all rows
    at once (:mod:`rollo.formats.ros_wire`), or with ``objects`` one rosbags object at a time."""
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as Writer2

    # a ROS 1 bag carries ROS 1's definitions (its Header has a seq): what ROS 1 tools and evo expect
    ros1 = path.suffix == ".bag"
    store = typestore(ros1)
    wire: ros_wire.Wire = "ros1" if ros1 else "cdr"
    total = sum(len(stream) for stream in streams)
    written = 0
    topics: dict[str, list[Stream]] = {}  # the streams of a topic (/tf's frames) written as one
    for stream in streams:
        if len(stream):
            topics.setdefault(stream.topic, []).append(stream)

    def messages(of: list[Stream], serialize: Callable[[Any, str], Any]) -> Iterator[tuple[int, bytes]]:
        if not objects:
            made = [_serialized(store, stream, wire) for stream in of]
            if len(made) == 1:
                yield from zip(made[0][0].tolist(), made[0][1], strict=True)
                return
            times = np.concatenate([ns for ns, _ in made])
            raw = [data for _, blobs in made for data in blobs]
            for i in np.argsort(times, kind="stable").tolist():
                yield int(times[i]), raw[i]
            return
        kind = _kind(of[0])
        if len(of) == 1:  # one at a time (see _messages)
            for at_ns, msg in _messages(store, of[0]):
                yield at_ns, bytes(serialize(msg, kind))
            return
        for at_ns, msg in sorted((m for stream in of for m in _messages(store, stream)), key=lambda m: m[0]):
            yield at_ns, bytes(serialize(msg, kind))

    def each(writer: Any, serialize: Callable[[Any, str], Any]) -> None:
        nonlocal written
        for topic, of in topics.items():
            connection = writer.add_connection(topic, _kind(of[0]), typestore=store)
            for bag_ns, data in messages(of, serialize):
                writer.write(connection, bag_ns, data)
                written += 1
                if progress is not None and not written % PROGRESS_EVERY:
                    progress(written, total)
        if progress is not None:
            progress(written, total)

    if path.suffix == ".bag":
        with Writer1(path) as bag1:
            each(bag1, store.serialize_ros1)
        return
    version = ROS2_METADATA_VERSIONS[ros2_distro]
    folder = path.with_name(path.name + ".folder") if path.suffix == ".mcap" else path
    plugin = StoragePlugin.MCAP if path.suffix == ".mcap" else StoragePlugin.SQLITE3
    with Writer2(folder, version=9 if version >= 9 else 8, storage_plugin=plugin) as ros2:
        each(ros2, store.serialize_cdr)
    if path.suffix == ".mcap":  # one file: the folder's only MCAP, its metadata left out
        (inner,) = folder.glob("*.mcap")
        inner.replace(path)
        for leftover in folder.iterdir():
            leftover.unlink()
        folder.rmdir()


__all__ = [
    "CONTROL_TYPES",
    "DEFAULT_ROS2_DISTRO",
    "PATH",
    "POSE_TYPES",
    "ROS2_METADATA_VERSIONS",
    "TF_MESSAGE",
    "PathStream",
    "PoseStream",
    "RosbagError",
    "Stream",
    "TfStream",
    "Topic",
    "TwistStream",
    "header_offset_s",
    "is_bag",
    "list_topics",
    "metadata_for_version",
    "read_control",
    "read_poses",
    "topic_type",
    "typestore",
    "write_bag",
    "yaw_of",
]

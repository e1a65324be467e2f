"""The export's array serializers give rosbags' own bytes, message by message (ROS 1 and CDR)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from rollo.formats import ros_wire
from rollo.formats.ros_wire import Stamped, Wire
from rollo.formats.rosbag import typestore

N = 7
RNG = np.random.default_rng(28)
T = 1.7e9 + np.cumsum(RNG.uniform(0.001, 0.2, N))
SEC = np.floor(T).astype(np.int64)
NANOSEC = np.minimum(999_999_999, np.rint((T - SEC) * 1e9)).astype(np.int64)
STAMPS = Stamped(SEC, NANOSEC)
POSES = np.column_stack([RNG.normal(size=N), RNG.normal(size=N), RNG.uniform(-np.pi, np.pi, N)])
COV = RNG.normal(size=(N, 36))
TWIST = RNG.normal(size=(N, 2))


def _store(wire: Wire) -> Any:
    return typestore(wire == "ros1")


def _serialize(store: Any, wire: Wire, message: Any, kind: str) -> bytes:
    raw = store.serialize_ros1(message, kind) if wire == "ros1" else store.serialize_cdr(message, kind)
    return bytes(raw)


def _header(store: Any, k: int, frame: str, seq: int | None = None) -> Any:
    header, time = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    stamp = time(sec=int(SEC[k]), nanosec=int(NANOSEC[k]))
    if "seq" in header.__dataclass_fields__:
        return header(seq=k if seq is None else seq, stamp=stamp, frame_id=frame)
    return header(stamp=stamp, frame_id=frame)


def _pose(store: Any, k: int) -> Any:
    t = store.types
    half = 0.5 * POSES[k, 2]
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=POSES[k, 0], y=POSES[k, 1], z=0.0),
        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=np.sin(half), w=np.cos(half)),
    )


def _twist(store: Any, v: float, w: float) -> Any:
    vector = store.types["geometry_msgs/msg/Vector3"]
    return store.types["geometry_msgs/msg/Twist"](linear=vector(x=v, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=w))


WIRES: list[Wire] = ["ros1", "cdr"]


@pytest.mark.parametrize("wire", WIRES)
def test_pose_stamped_and_with_covariance(wire: Wire) -> None:
    store = _store(wire)
    t = store.types
    plain = ros_wire.pose_stamped(wire, STAMPS, POSES, "world")
    covariant = ros_wire.pose_with_covariance_stamped(wire, STAMPS, POSES, COV, "world")
    for k in range(N):
        kind = "geometry_msgs/msg/PoseStamped"
        assert plain[k] == _serialize(
            store, wire, t[kind](header=_header(store, k, "world"), pose=_pose(store, k)), kind
        )
        kind = "geometry_msgs/msg/PoseWithCovarianceStamped"
        with_cov = t["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(store, k), covariance=COV[k])
        message = t[kind](header=_header(store, k, "world"), pose=with_cov)
        assert covariant[k] == _serialize(store, wire, message, kind)


@pytest.mark.parametrize("wire", WIRES)
def test_odometry_and_twist_stamped(wire: Wire) -> None:
    store = _store(wire)
    t = store.types
    odometry = ros_wire.odometry(wire, STAMPS, POSES, COV, TWIST, "world", "base_link")
    twists = ros_wire.twist_stamped(wire, STAMPS, TWIST[:, 0], TWIST[:, 1], "base_link")
    for k in range(N):
        kind = "nav_msgs/msg/Odometry"
        message = t[kind](
            header=_header(store, k, "world"),
            child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(store, k), covariance=COV[k]),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=_twist(store, *TWIST[k]), covariance=np.zeros(36)),
        )
        assert odometry[k] == _serialize(store, wire, message, kind)
        kind = "geometry_msgs/msg/TwistStamped"
        message = t[kind](header=_header(store, k, "base_link"), twist=_twist(store, *TWIST[k]))
        assert twists[k] == _serialize(store, wire, message, kind)


@pytest.mark.parametrize("wire", WIRES)
def test_tf_and_path(wire: Wire) -> None:
    store = _store(wire)
    t = store.types
    transforms = ros_wire.tf_message(wire, STAMPS, POSES, "world", "base_link_truth")
    ends = np.array([1, 3, N])
    message_stamps = Stamped(SEC[ends - 1], NANOSEC[ends - 1])
    paths = ros_wire.path(wire, STAMPS, POSES, ends, message_stamps, "world")
    for k in range(N):
        pose = _pose(store, k)
        move = t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](x=pose.position.x, y=pose.position.y, z=0.0),
            rotation=pose.orientation,
        )
        stamped = t["geometry_msgs/msg/TransformStamped"](
            header=_header(store, k, "world", seq=0), child_frame_id="base_link_truth", transform=move
        )
        kind = "tf2_msgs/msg/TFMessage"
        assert transforms[k] == _serialize(store, wire, t[kind](transforms=[stamped]), kind)
    kind = "nav_msgs/msg/Path"
    for m, end in enumerate(ends):
        poses = [
            t["geometry_msgs/msg/PoseStamped"](header=_header(store, k, "world", seq=0), pose=_pose(store, k))
            for k in range(end)
        ]
        header = _header(store, int(end) - 1, "world", seq=m)
        assert paths[m] == _serialize(store, wire, t[kind](header=header, poses=poses), kind)

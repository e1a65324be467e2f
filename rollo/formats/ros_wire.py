"""An export's messages serialized for all rows at once: ROS 1 and CDR bytes from arrays.

rosbags serializes one message object at a time (about 8 µs each, most of an export's time).
The messages an export writes have a fixed layout once their frame names are known: a header, a
frame name, float64 fields. So each kind is a numpy structured type with the wire's offsets (ROS 1
packed; CDR aligned to each field's size after the 4-byte encapsulation header, little-endian),
filled for every row at once and cut into messages. The bytes are rosbags' own, to the byte
(``tests/formats/test_ros_wire.py``). :func:`rollo.formats.rosbag.write_bag` uses it unless
told to write through rosbags' message objects (``rollo export``: ``ROLLO_ROS_SERIALIZER=rosbags``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

Wire = Literal["ros1", "cdr"]
#: CDR, little-endian, no options: the first four bytes of every ROS 2 message.
_CDR_ENCAPSULATION = b"\x00\x01\x00\x00"


@dataclass
class _Layout:
    """A message's fields at their wire offsets, built field by field; ``encapsulated`` False: a
    CDR message's part without the encapsulation header (a Path's poses), aligned from its start."""

    wire: Wire
    encapsulated: bool = True
    names: list[str] = field(default_factory=list)
    formats: list[str] = field(default_factory=list)
    offsets: list[int] = field(default_factory=list)
    constants: dict[str, bytes | int] = field(default_factory=dict)
    size: int = 0

    def __post_init__(self) -> None:
        if self.wire == "cdr" and self.encapsulated:
            self._add("encapsulation", "S4", 4, 1)
            self.constants["encapsulation"] = _CDR_ENCAPSULATION

    def _add(self, name: str, fmt: str, size: int, alignment: int) -> None:
        if self.wire == "cdr" and alignment > 1:  # aligned from the end of the encapsulation header
            base = 4 if self.encapsulated else 0
            self.size = base + (self.size - base + alignment - 1) // alignment * alignment
        self.names.append(name)
        self.formats.append(fmt)
        self.offsets.append(self.size)
        self.size += size

    def number(self, name: str, fmt: Literal["<i4", "<u4", "<f8"], count: int = 1) -> None:
        size = 8 if fmt == "<f8" else 4
        self._add(name, fmt if count == 1 else f"({count},){fmt}", size * count, size)

    def string(self, name: str, text: str) -> None:
        """A constant string: its length (CDR counts the terminating NUL, ROS 1 has none) and bytes."""
        raw = text.encode() + (b"\0" if self.wire == "cdr" else b"")
        self.number(f"{name}.length", "<u4")
        self.constants[f"{name}.length"] = len(raw)
        if raw:
            self._add(name, f"S{len(raw)}", len(raw), 1)
            self.constants[name] = raw

    def header(self, frame: str) -> None:
        if self.wire == "ros1":
            self.number("seq", "<u4")
            self.number("sec", "<u4")
            self.number("nanosec", "<u4")
        else:
            self.number("sec", "<i4")
            self.number("nanosec", "<u4")
        self.string("frame_id", frame)

    def pose(self) -> None:
        for name in ("x", "y", "z", "qx", "qy", "qz", "qw"):
            self.number(name, "<f8")

    def twist(self) -> None:
        for name in ("vx", "vy", "vz", "wx", "wy", "wz"):
            self.number(name, "<f8")

    def array(self, rows: int) -> np.ndarray:
        dtype = np.dtype({"names": self.names, "formats": self.formats, "offsets": self.offsets, "itemsize": self.size})
        table = np.zeros(rows, dtype=dtype)
        for name, value in self.constants.items():
            table[name] = value
        return table


@dataclass(frozen=True, slots=True)
class Stamped:
    """The rows every stamped message has: stamps (sec, nanosec) and, in ROS 1, ``seq``."""

    sec: np.ndarray
    nanosec: np.ndarray


def _cut(table: np.ndarray) -> list[bytes]:
    blob = table.tobytes()
    size = table.dtype.itemsize
    return [blob[i : i + size] for i in range(0, len(blob), size)]


def _fill_header(table: np.ndarray, stamps: Stamped, wire: Wire, counted: bool = True) -> None:
    """Stamps, and (ROS 1, ``counted``) ``seq`` the topic's count from 0 as a ROS 1 publisher's;
    not ``counted`` (a transform's or a path pose's own header) it stays 0."""
    table["sec"] = stamps.sec
    table["nanosec"] = stamps.nanosec
    if wire == "ros1" and counted:
        table["seq"] = np.arange(len(table))


def _posed(layout: _Layout, stamps: Stamped, xy_yaw: np.ndarray, counted: bool = True) -> np.ndarray:
    """The layout's rows with their headers and planar poses (z, roll, pitch 0) filled in."""
    table = layout.array(len(xy_yaw))
    _fill_header(table, stamps, layout.wire, counted)
    half = 0.5 * xy_yaw[:, 2]
    table["x"] = xy_yaw[:, 0]
    table["y"] = xy_yaw[:, 1]
    table["qz"] = np.sin(half)
    table["qw"] = np.cos(half)
    return table


def pose_stamped(wire: Wire, stamps: Stamped, xy_yaw: np.ndarray, frame: str) -> list[bytes]:
    """geometry_msgs/PoseStamped of planar poses (z, roll, pitch 0)."""
    layout = _Layout(wire)
    layout.header(frame)
    layout.pose()
    return _cut(_posed(layout, stamps, xy_yaw))


def pose_with_covariance_stamped(
    wire: Wire, stamps: Stamped, xy_yaw: np.ndarray, covariance_6x6: np.ndarray, frame: str
) -> list[bytes]:
    """geometry_msgs/PoseWithCovarianceStamped; ``covariance_6x6`` (n, 36) row-major."""
    layout = _Layout(wire)
    layout.header(frame)
    layout.pose()
    layout.number("covariance", "<f8", 36)
    table = _posed(layout, stamps, xy_yaw)
    table["covariance"] = covariance_6x6
    return _cut(table)


def odometry(
    wire: Wire,
    stamps: Stamped,
    xy_yaw: np.ndarray,
    covariance_6x6: np.ndarray,
    twist_v_w: np.ndarray,
    frame: str,
    child_frame: str,
) -> list[bytes]:
    """nav_msgs/Odometry: the pose with its covariance, the twist (v, w) with a zero covariance."""
    layout = _Layout(wire)
    layout.header(frame)
    layout.string("child_frame_id", child_frame)
    layout.pose()
    layout.number("covariance", "<f8", 36)
    layout.twist()
    layout.number("twist_covariance", "<f8", 36)
    table = _posed(layout, stamps, xy_yaw)
    table["covariance"] = covariance_6x6
    table["vx"] = twist_v_w[:, 0]
    table["wz"] = twist_v_w[:, 1]
    return _cut(table)


def twist_stamped(wire: Wire, stamps: Stamped, v_m_s: np.ndarray, w_rad_s: np.ndarray, frame: str) -> list[bytes]:
    """geometry_msgs/TwistStamped of (v, w)."""
    layout = _Layout(wire)
    layout.header(frame)
    layout.twist()
    table = layout.array(len(v_m_s))
    _fill_header(table, stamps, wire)
    table["vx"] = v_m_s
    table["wz"] = w_rad_s
    return _cut(table)


def tf_message(wire: Wire, stamps: Stamped, xy_yaw: np.ndarray, parent: str, child: str) -> list[bytes]:
    """tf2_msgs/TFMessage, one transform each: ``parent`` → ``child`` at each planar pose."""
    layout = _Layout(wire)
    layout.number("transforms.length", "<u4")
    layout.constants["transforms.length"] = 1
    layout.header(parent)
    layout.string("child_frame_id", child)
    layout.pose()  # translation, rotation: the same seven float64
    return _cut(_posed(layout, stamps, xy_yaw, counted=False))  # tf publishers leave seq 0


def path(
    wire: Wire, stamps: Stamped, xy_yaw: np.ndarray, ends: np.ndarray, message_stamps: Stamped, frame: str
) -> list[bytes]:
    """nav_msgs/Path messages, the k-th holding poses ``[0, ends[k])`` (PoseStamped at ``stamps``),
    stamped ``message_stamps[k]``."""
    element = _Layout(wire, encapsulated=False)
    element.header(frame)
    element.pose()
    body = _posed(element, stamps, xy_yaw, counted=False).tobytes()
    size = element.size
    head = _Layout(wire)
    head.header(frame)
    head.number("poses.length", "<u4")
    if wire == "cdr" and ((head.size - 4) % 8 or size % 8):
        raise ValueError("a Path whose poses are not 8-byte aligned")  # not so for any frame name rollo writes
    heads = head.array(len(ends))
    _fill_header(heads, message_stamps, wire)
    heads["poses.length"] = ends
    cut = head.size
    head_blob = heads.tobytes()
    return [head_blob[k * cut : (k + 1) * cut] + body[: int(n) * size] for k, n in enumerate(ends)]


__all__ = [
    "Stamped",
    "Wire",
    "odometry",
    "path",
    "pose_stamped",
    "pose_with_covariance_stamped",
    "tf_message",
    "twist_stamped",
]

"""NatNet, OptiTrack Motive's UDP protocol: decode what Motive sends, encode what the simulator sends.

Pure functions on bytes (no sockets). Every message is ``uint16 id, uint16 payload bytes,
payload``, little-endian. Frames of data are decoded for NatNet 3.0 through 4.x: 4.1 added a byte
count after every section's count (and a precision timestamp to the suffix), so from 4.1 on the
sections rollo does not use are skipped by their size. Only what localization needs is kept:
rigid bodies (id, position, orientation, mean marker error, tracking-valid flag), the frame number,
Motive's timestamp and the three high-resolution ticks whose differences are the latencies.

Why not a package: ``natnet`` (0.3.0) decodes 3.0 frames right but reads the server info without
the clock frequency and the data port, reads uint64 as the platform's ``unsigned long`` (4 bytes on
Windows) and has no 4.x precision timestamp; ``motioncapture`` (1.1) only runs a live multicast
client (no bytes in, no timestamps or tracking flags out, no timeout). ``natnet`` is the
independent parser the tests check the simulator's frames against.
"""

from __future__ import annotations

import ipaddress
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rollo.errors import RolloError

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_DISCONNECTBYTIMEOUT = 11
NAT_ECHOREQUEST = 12
NAT_ECHORESPONSE = 13
NAT_DISCOVERY = 14
NAT_UNRECOGNIZED_REQUEST = 100

MESSAGE_NAMES = {
    NAT_CONNECT: "connect",
    NAT_SERVERINFO: "server info",
    NAT_REQUEST: "request",
    NAT_RESPONSE: "response",
    NAT_REQUEST_MODELDEF: "model definition request",
    NAT_MODELDEF: "model definitions",
    NAT_REQUEST_FRAMEOFDATA: "frame request",
    NAT_FRAMEOFDATA: "frame of data",
    NAT_MESSAGESTRING: "message string",
    NAT_DISCONNECT: "disconnect",
    NAT_KEEPALIVE: "keep-alive",
    NAT_DISCONNECTBYTIMEOUT: "disconnect by timeout",
    NAT_ECHOREQUEST: "echo request",
    NAT_ECHORESPONSE: "echo response",
    NAT_DISCOVERY: "discovery",
    NAT_UNRECOGNIZED_REQUEST: "unrecognized request",
}

#: Motive's defaults: commands on 1510, data on 1511, multicast group 239.255.42.99.
COMMAND_PORT = 1510
DATA_PORT = 1511
MULTICAST_GROUP = "239.255.42.99"
#: The decoder's range of protocol versions (major, minor).
OLDEST = (3, 0)
NEWEST_MAJOR = 4

_HEADER = struct.Struct("<HH")
_NAME_BYTES = 256
_RIGID_BODY = struct.Struct("<i3f4ffh")  # id, position, orientation xyzw, mean error, params
_SUFFIX_3 = struct.Struct("<IIdQQQ")  # timecode, subframe, timestamp, mid-exposure, received, transmit
_PRECISION = struct.Struct("<II")
_VERSION = struct.Struct("<4B")


class NatNetError(RolloError):
    """A NatNet packet that cannot be decoded: the message says what and where."""


Version = tuple[int, int, int, int]


@dataclass(frozen=True, slots=True)
class ServerInfo:
    """What a server says about itself in answer to a connect request."""

    application: str
    application_version: Version
    natnet_version: Version
    clock_frequency_hz: int  # ticks per second of the high-resolution timestamps (0: unknown)
    data_port: int
    multicast: bool
    multicast_group: str

    @property
    def protocol(self) -> tuple[int, int]:
        return self.natnet_version[0], self.natnet_version[1]


@dataclass(frozen=True, slots=True)
class RigidBodyDescription:
    id: int
    name: str
    parent_id: int


@dataclass(frozen=True, slots=True)
class ModelDefinitions:
    rigid_bodies: tuple[RigidBodyDescription, ...]
    marker_sets: tuple[str, ...]

    def names(self) -> dict[int, str]:
        return {body.id: body.name for body in self.rigid_bodies}


@dataclass(frozen=True, slots=True)
class RigidBody:
    id: int
    position: tuple[float, float, float]  # m, Motive's frame
    orientation: tuple[float, float, float, float]  # quaternion x, y, z, w
    mean_error_m: float
    tracking_valid: bool


@dataclass(frozen=True, slots=True)
class Frame:
    frame_number: int
    rigid_bodies: tuple[RigidBody, ...]
    timestamp_s: float  # Motive's own clock: seconds since it started
    mid_exposure_ticks: int  # cameras' mid-exposure, on the high-resolution clock
    data_received_ticks: int  # camera data received by Motive
    transmit_ticks: int  # frame sent
    params: int

    def rigid_body(self, body_id: int) -> RigidBody | None:
        for body in self.rigid_bodies:
            if body.id == body_id:
                return body
        return None


@dataclass(frozen=True, slots=True)
class Packet:
    """One decoded message. ``body`` is a ServerInfo, ModelDefinitions, Frame, bytes (others)."""

    message_id: int
    body: ServerInfo | ModelDefinitions | Frame | bytes

    @property
    def name(self) -> str:
        return MESSAGE_NAMES.get(self.message_id, f"message {self.message_id}")


class _Reader:
    """Little-endian reads from a payload; running off its end is a NatNetError."""

    def __init__(self, data: bytes, what: str) -> None:
        self.data = memoryview(data)
        self.offset = 0
        self.what = what

    def need(self, count: int) -> None:
        if count < 0 or self.offset + count > len(self.data):
            raise NatNetError(
                f"truncated {self.what}: needs {count} more bytes at byte {self.offset} of {len(self.data)}"
            )

    def unpack(self, layout: struct.Struct) -> tuple[Any, ...]:
        self.need(layout.size)
        values = layout.unpack_from(self.data, self.offset)
        self.offset += layout.size
        return values

    def int32(self) -> int:
        self.need(4)
        (value,) = struct.unpack_from("<i", self.data, self.offset)
        self.offset += 4
        return int(value)

    def count(self, item_bytes: int, label: str) -> int:
        value = self.int32()
        if value < 0 or value * max(item_bytes, 1) > len(self.data) - self.offset:
            raise NatNetError(f"garbled {self.what}: {label} count {value} at byte {self.offset - 4}")
        return value

    def skip(self, count: int) -> None:
        self.need(count)
        self.offset += count

    def cstring(self) -> str:
        end = bytes(self.data[self.offset :]).find(b"\0")
        if end < 0:
            raise NatNetError(f"truncated {self.what}: unterminated name at byte {self.offset}")
        text = bytes(self.data[self.offset : self.offset + end]).decode("utf-8", errors="replace")
        self.offset += end + 1
        return text

    def fixed_string(self, size: int) -> str:
        self.need(size)
        raw = bytes(self.data[self.offset : self.offset + size])
        self.offset += size
        return raw.split(b"\0", 1)[0].decode("utf-8", errors="replace")

    @property
    def left(self) -> int:
        return len(self.data) - self.offset


def split_message(packet: bytes) -> tuple[int, bytes]:
    """The message id and payload of one UDP packet (the header's byte count checked)."""
    if len(packet) < _HEADER.size:
        raise NatNetError(f"truncated packet: {len(packet)} bytes, a NatNet header is {_HEADER.size}")
    message_id, size = _HEADER.unpack_from(packet)
    payload = packet[_HEADER.size :]
    if size > len(payload):
        name = MESSAGE_NAMES.get(message_id, f"message {message_id}")
        raise NatNetError(f"truncated {name}: header says {size} payload bytes, packet has {len(payload)}")
    # some servers say 0 for frames larger than 64 KiB; trust the datagram then
    return message_id, payload if size == 0 and message_id == NAT_FRAMEOFDATA else payload[:size]


def check_version(version: tuple[int, int]) -> None:
    if version < OLDEST or version[0] > NEWEST_MAJOR:
        raise NatNetError(
            f"NatNet {version[0]}.{version[1]} is not supported (rollo decodes {OLDEST[0]}.{OLDEST[1]} through"
            f" {NEWEST_MAJOR}.x)"
        )


def decode_packet(packet: bytes, version: tuple[int, int] = OLDEST) -> Packet:
    """Decode one UDP packet. ``version`` (from the server info) is needed for frames and model
    definitions. Unknown message ids are a NatNetError; known ones rollo does not use come back
    with their raw payload."""
    message_id, payload = split_message(packet)
    if message_id == NAT_SERVERINFO:
        return Packet(message_id, decode_server_info(payload))
    if message_id == NAT_FRAMEOFDATA:
        return Packet(message_id, decode_frame(payload, version))
    if message_id == NAT_MODELDEF:
        return Packet(message_id, decode_model_definitions(payload, version))
    if message_id not in MESSAGE_NAMES:
        raise NatNetError(f"unknown NatNet message id {message_id} ({len(payload)} payload bytes)")
    return Packet(message_id, payload)


def decode_server_info(payload: bytes) -> ServerInfo:
    r = _Reader(payload, "server info")
    application = r.fixed_string(_NAME_BYTES)
    a0, a1, a2, a3 = r.unpack(_VERSION)
    n0, n1, n2, n3 = r.unpack(_VERSION)
    frequency, data_port, multicast = 0, DATA_PORT, False
    group = MULTICAST_GROUP
    if r.left >= 15:  # NatNet 3.0+: the connection info
        frequency, data_port, multicast_flag, *address = r.unpack(struct.Struct("<QHB4B"))
        multicast = bool(multicast_flag)
        group = ".".join(str(int(part)) for part in address)
    return ServerInfo(
        application,
        (a0, a1, a2, a3),
        (n0, n1, n2, n3),
        int(frequency),
        int(data_port),
        multicast,
        group,
    )


def _section_size(r: _Reader, version: tuple[int, int]) -> int | None:
    return r.int32() if version >= (4, 1) else None


def _skip_section(
    r: _Reader, version: tuple[int, int], label: str, item_bytes: int, skip_item: Callable[[], None]
) -> None:
    """A section rollo does not use: by its byte count (4.1+) or item by item."""
    count = r.count(item_bytes, label)
    size = _section_size(r, version)
    if size is not None:
        r.skip(size)
        return
    for _ in range(count):
        skip_item()


def decode_frame(payload: bytes, version: tuple[int, int]) -> Frame:
    check_version(version)
    r = _Reader(payload, "frame of data")
    frame_number = r.int32()

    def marker_set() -> None:
        r.cstring()
        r.skip(12 * r.count(12, "marker"))

    def skeleton() -> None:
        r.int32()
        r.skip(_RIGID_BODY.size * r.count(_RIGID_BODY.size, "skeleton bone"))

    def channels(label: str) -> Callable[[], None]:
        def skip() -> None:
            r.int32()
            for _ in range(r.count(4, f"{label} channel")):
                r.skip(4 * r.count(4, f"{label} channel frame"))

        return skip

    _skip_section(r, version, "marker set", 5, marker_set)
    _skip_section(r, version, "unlabeled marker", 12, lambda: r.skip(12))
    count = r.count(_RIGID_BODY.size, "rigid body")
    size = _section_size(r, version)
    start = r.offset
    bodies = []
    for _ in range(count):
        body_id, x, y, z, qx, qy, qz, qw, error, params = r.unpack(_RIGID_BODY)
        bodies.append(RigidBody(int(body_id), (x, y, z), (qx, qy, qz, qw), float(error), bool(int(params) & 0x01)))
    if size is not None and r.offset - start != size:
        raise NatNetError(f"garbled frame of data: rigid bodies take {r.offset - start} bytes, the section says {size}")
    _skip_section(r, version, "skeleton", 8, skeleton)
    if version >= (4, 1):  # assets
        r.count(0, "asset")
        r.skip(r.int32())
    _skip_section(r, version, "labeled marker", 26, lambda: r.skip(26))  # id, position, size, params, residual
    _skip_section(r, version, "force plate", 8, channels("force plate"))
    _skip_section(r, version, "device", 8, channels("device"))
    timecode, subframe, timestamp, mid, received, transmit = r.unpack(_SUFFIX_3)
    del timecode, subframe
    # 4.1+ adds a precision timestamp; what is left (params + end tag) tells either way
    if r.left >= _PRECISION.size + 2 + 4 or (version >= (4, 1) and r.left >= _PRECISION.size + 2):
        r.unpack(_PRECISION)
    r.need(2)
    (params,) = struct.unpack_from("<h", r.data, r.offset)
    return Frame(
        frame_number,
        tuple(bodies),
        float(timestamp),
        int(mid),
        int(received),
        int(transmit),
        int(params),
    )


def decode_model_definitions(payload: bytes, version: tuple[int, int]) -> ModelDefinitions:
    """Rigid body names and ids (and marker set names). Before 4.1 a description of a kind rollo
    does not parse cannot be skipped: what came before it is returned."""
    check_version(version)
    r = _Reader(payload, "model definitions")
    bodies: list[RigidBodyDescription] = []
    marker_sets: list[str] = []
    for _ in range(r.count(4, "description")):
        kind = r.int32()
        size = _section_size(r, version)
        start = r.offset
        if kind == 0:
            marker_sets.append(r.cstring())
            for _ in range(r.count(1, "marker name")):
                r.cstring()
        elif kind == 1:
            name = r.cstring()
            body_id, parent_id = r.int32(), r.int32()
            bodies.append(RigidBodyDescription(body_id, name, parent_id))
            if size is None:
                r.skip(12)  # offset from the parent
                markers = r.count(16, "rigid body marker")
                r.skip(16 * markers)  # positions and active labels
                if version >= (4, 0):
                    for _ in range(markers):
                        r.cstring()
        elif size is None:
            break
        if size is not None:
            r.offset = start
            r.skip(size)
    return ModelDefinitions(tuple(bodies), tuple(marker_sets))


# --- encoding (the simulator is a Motive stand-in; the client sends requests) ----------------


def message(message_id: int, payload: bytes = b"") -> bytes:
    return _HEADER.pack(message_id, len(payload)) + payload


def connect_request(client_name: str = "rollo", natnet_version: Version = (3, 0, 0, 0)) -> bytes:
    """The connect request of NatNet 3+: client name, its version and the NatNet version it speaks."""
    name = client_name.encode()[: _NAME_BYTES - 1].ljust(_NAME_BYTES, b"\0")
    return message(NAT_CONNECT, name + bytes([0, 1, 0, 0]) + bytes(natnet_version))


def check_multicast_group(group: str) -> str:
    """``group`` if it is an IPv4 multicast address (224.0.0.0–239.255.255.255), else a
    ValueError saying what is wrong."""
    try:
        address = ipaddress.IPv4Address(group)
    except ValueError:
        raise ValueError(f"bad multicast group {group!r}: expected an IPv4 address") from None
    if not address.is_multicast:
        raise ValueError(f"{group} is not a multicast group (224.0.0.0–239.255.255.255)")
    return group


def encode_server_info(info: ServerInfo) -> bytes:
    name = info.application.encode()[: _NAME_BYTES - 1].ljust(_NAME_BYTES, b"\0")
    group = bytes(int(part) for part in info.multicast_group.split("."))
    payload = name + bytes(info.application_version) + bytes(info.natnet_version)
    payload += struct.pack("<QHB", info.clock_frequency_hz, info.data_port, int(info.multicast)) + group
    return message(NAT_SERVERINFO, payload)


def _section(version: tuple[int, int], count: int, body: bytes) -> bytes:
    size = struct.pack("<i", len(body)) if version >= (4, 1) else b""
    return struct.pack("<i", count) + size + body


def encode_model_definitions(definitions: ModelDefinitions, version: tuple[int, int]) -> bytes:
    """Rigid bodies (no markers) and marker sets (no marker names), as Motive lays them out."""
    check_version(version)
    items: list[bytes] = []
    for body in definitions.rigid_bodies:
        data = body.name.encode() + b"\0" + struct.pack("<ii3f", body.id, body.parent_id, 0.0, 0.0, 0.0)
        data += struct.pack("<i", 0)  # markers
        items.append(struct.pack("<i", 1) + (struct.pack("<i", len(data)) if version >= (4, 1) else b"") + data)
    for name in definitions.marker_sets:
        data = name.encode() + b"\0" + struct.pack("<i", 0)
        items.append(struct.pack("<i", 0) + (struct.pack("<i", len(data)) if version >= (4, 1) else b"") + data)
    return message(NAT_MODELDEF, struct.pack("<i", len(items)) + b"".join(items))


def encode_frame(frame: Frame, version: tuple[int, int]) -> bytes:
    """A frame of data with rigid bodies only (every other section empty)."""
    check_version(version)
    bodies = b"".join(
        _RIGID_BODY.pack(b.id, *b.position, *b.orientation, b.mean_error_m, 0x01 if b.tracking_valid else 0x00)
        for b in frame.rigid_bodies
    )
    payload = struct.pack("<i", frame.frame_number)
    payload += _section(version, 0, b"")  # marker sets
    payload += _section(version, 0, b"")  # unlabeled markers
    payload += _section(version, len(frame.rigid_bodies), bodies)
    payload += _section(version, 0, b"")  # skeletons
    if version >= (4, 1):
        payload += _section(version, 0, b"")  # assets
    payload += _section(version, 0, b"")  # labeled markers
    payload += _section(version, 0, b"")  # force plates
    payload += _section(version, 0, b"")  # devices
    payload += _SUFFIX_3.pack(
        0, 0, frame.timestamp_s, frame.mid_exposure_ticks, frame.data_received_ticks, frame.transmit_ticks
    )
    if version >= (4, 1):
        seconds = int(frame.timestamp_s)
        payload += _PRECISION.pack(seconds, int((frame.timestamp_s - seconds) * 2**32) & 0xFFFFFFFF)
    payload += struct.pack("<hi", frame.params, 0)  # params, end of data
    return message(NAT_FRAMEOFDATA, payload)


__all__ = [
    "COMMAND_PORT",
    "DATA_PORT",
    "MULTICAST_GROUP",
    "Frame",
    "ModelDefinitions",
    "NatNetError",
    "Packet",
    "RigidBody",
    "RigidBodyDescription",
    "ServerInfo",
    "connect_request",
    "decode_frame",
    "decode_model_definitions",
    "decode_packet",
    "decode_server_info",
    "encode_frame",
    "encode_model_definitions",
    "encode_server_info",
    "message",
    "split_message",
]

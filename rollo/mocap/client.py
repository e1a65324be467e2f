"""The NatNet client: a Motive (or ``rollo sim --natnet``) stream → ground poses on the host clock.

It connects the way Motive expects (connect → server info, model definitions for names), then
reads frames where Motive sends them: unicast (the default) to the address the connect and the
keep-alives come from, so on the command socket, and, for a server that sends them to the
client's host at the data port announced in the server info, on that port too when it can be
bound (a frame that comes on both is used once); or on a multicast group the user names. Only the
chosen rigid body is kept. Untracked frames are dropouts (``valid`` false), never zeros.

Time: each pose is stamped with the mocap's own mid-exposure time (high-resolution ticks, or
Motive's timestamp without a clock frequency) mapped onto the host clock by the smallest
``host receive − mocap transmit`` seen since connecting: the latency fields put the pose at its
exposure, the minimum removes the network's jitter.

A stream that goes quiet is reported once, the client keeps asking the server to connect, and the
stream coming back is picked up without a restart.
"""

from __future__ import annotations

import contextlib
import math
import select
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from rollo.errors import EndpointError, RolloError, UnsafeTargetError
from rollo.io.link import MAX_BATCH, Endpoint, drain, ip_of, is_loopback, parse_endpoint, resolve, route_source
from rollo.mocap.natnet import (
    COMMAND_PORT,
    NAT_FRAMEOFDATA,
    NAT_KEEPALIVE,
    NAT_MODELDEF,
    NAT_REQUEST_MODELDEF,
    NAT_SERVERINFO,
    Frame,
    ModelDefinitions,
    NatNetError,
    RigidBody,
    ServerInfo,
    check_version,
    connect_request,
    decode_packet,
    message,
)

SCHEME = "natnet://"


class UpAxis(StrEnum):
    """Motive's up axis."""

    Y = "y"  #: Motive's default: the floor is x, −z
    Z = "z"


UP_AXES = tuple(UpAxis)
DEFAULT_CONNECT_TIMEOUT_S = 3.0
#: No frame of the rigid body for this long: the stream is reported lost.
DEFAULT_LOST_AFTER_S = 0.5
_RETRY_S = 0.5
#: Frame numbers remembered to drop a frame that comes twice (both unicast conventions at once).
_RECENT_FRAMES = 512
_KEEPALIVE_S = 1.0
_MAX_PACKET = 65536


class MocapError(RolloError):
    """The mocap stream cannot be used: no server, no such rigid body, an unsafe address."""


Clock = Callable[[], float]
Samples = Callable[[np.ndarray, np.ndarray, np.ndarray], None]
Report = Callable[[float, str], None]


@dataclass(frozen=True, slots=True)
class NatNetSettings:
    """Where the stream is and what to take from it."""

    server: Endpoint
    rigid_body: str | None = None  # id or name; None: the only one in the stream
    multicast_group: str | None = None  # None: unicast (nothing joins a group unless named)
    interface: str | None = None  # local address; None: the one the route to the server uses
    up_axis: UpAxis = UpAxis.Y
    connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S
    lost_after_s: float = DEFAULT_LOST_AFTER_S

    def __str__(self) -> str:
        return f"{SCHEME}{self.server}"


def parse_mocap_url(text: str) -> Endpoint:
    """``natnet://HOST[:PORT]`` → the server's command endpoint (port 1510 by default)."""
    if not text.startswith(SCHEME):
        raise EndpointError(f"bad mocap source {text!r}: expected sim or natnet://HOST[:PORT]")
    return parse_endpoint(text[len(SCHEME) :].rstrip("/"), COMMAND_PORT)


#: ``--mocap``'s value for the built-in simulator's own mocap.
SIM_SOURCE = "sim"


def mocap_settings(
    source: str,
    *,
    rigid_body: str | None = None,
    multicast_group: str | None = None,
    interface: str | None = None,
    up_axis: UpAxis | None = None,
) -> NatNetSettings | None:
    """Where a live run's poses come from: None for the simulator's own (``source`` "sim"),
    else the NatNet stream at ``natnet://HOST[:PORT]`` (checked by :func:`check_safe`). A NatNet
    option given with "sim" is refused (MocapError), as is a bad URL (EndpointError)."""
    natnet_only = {
        "--rigid-body": rigid_body,
        "--multicast": multicast_group,
        "--interface": interface,
        "--up-axis": up_axis,
    }
    if source == SIM_SOURCE:
        given = [name for name, value in natnet_only.items() if value is not None]
        if given:
            verb = "needs" if len(given) == 1 else "need"
            raise MocapError(f"{', '.join(given)} {verb} --mocap natnet://HOST[:PORT]")
        return None
    settings = NatNetSettings(
        parse_mocap_url(source),
        rigid_body=rigid_body,
        multicast_group=multicast_group,
        interface=interface,
        up_axis=UpAxis.Y if up_axis is None else up_axis,
    )
    check_safe(settings)
    return settings


def ground_pose(body: RigidBody, up_axis: str = "y") -> tuple[float, float, float]:
    """(x, y, θ) on the floor. Y up (Motive's default): x = x, y = −z, θ = yaw about +Y (the
    original's convention); Z up: x = x, y = y, θ = yaw about +Z. θ is the heading of the body's
    x axis projected on the floor."""
    qx, qy, qz, qw = body.orientation
    x, y, z = body.position
    if up_axis == "y":
        return x, -z, math.atan2(2.0 * (qw * qy - qx * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
    if up_axis == "z":
        return x, y, math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    raise MocapError(f"up axis must be one of {', '.join(UP_AXES)}, not {up_axis!r}")


def mocap_time_s(frame: Frame, clock_frequency_hz: int) -> tuple[float, float]:
    """(exposure, transmit) on the mocap's clock, s."""
    if clock_frequency_hz > 0 and frame.transmit_ticks:
        return frame.mid_exposure_ticks / clock_frequency_hz, frame.transmit_ticks / clock_frequency_hz
    return frame.timestamp_s, frame.timestamp_s


#: A frame whose host-receive − mocap-transmit differs from the map by more than this jumped
#: against the host clock (s): network jitter on a lab's Wi-Fi is tens of milliseconds.
CLOCK_JUMP_S = 0.5
#: This many frames in a row that agree with each other but not with the map: the mocap clock
#: really jumped (Motive restarted, its clock reset): the map follows them.
RESYNC_FRAMES = 10


#: The longest a frame may take from its cameras' mid-exposure to its transmission (s): Motive's
#: latency is a few milliseconds (5.5 ms in the real capture); a second is far out.
MAX_LATENCY_S = 1.0


class ClockJump(Exception):  # noqa: N818 - a rejected frame, not a failure
    """A frame's stamp jumped against the host clock, or its stamps disagree: it is not used."""


def check_stamps(frame: Frame, clock_frequency_hz: int) -> None:
    """Every stamp a frame carries, checked against the others (a :class:`ClockJump` when they
    disagree): with a clock frequency, mid-exposure ≤ camera data received ≤ transmit, at most
    :data:`MAX_LATENCY_S` apart; Motive's own timestamp a finite time. A forged or corrupt
    frame whose transmit stamp looks right can carry any mid-exposure stamp, and the pose is
    stamped at mid-exposure."""
    if not math.isfinite(frame.timestamp_s):
        raise ClockJump(f"frame timestamp {frame.timestamp_s!r} is not a time")
    if clock_frequency_hz <= 0 or not frame.transmit_ticks:
        return
    latency = frame.transmit_ticks - frame.mid_exposure_ticks
    received = frame.data_received_ticks
    if not 0 <= latency <= MAX_LATENCY_S * clock_frequency_hz:
        raise ClockJump(
            f"frame stamps disagree: transmitted {latency / clock_frequency_hz:+.3f} s after mid-exposure"
            f" (expected 0 to {MAX_LATENCY_S:g} s)"
        )
    if received and not frame.mid_exposure_ticks <= received <= frame.transmit_ticks:
        raise ClockJump("frame stamps disagree: camera data received outside mid-exposure..transmit")


class ClockMap:
    """Mocap clock → host clock: the smallest host-receive − mocap-transmit seen so far, robust
    to a stamp that jumps: one frame (forged, or corrupt) far off the map is rejected
    (:class:`ClockJump`); :data:`RESYNC_FRAMES` in a row that agree with each other re-sync it.
    Every stamp of a frame is checked first (:func:`check_stamps`), so a mapped stamp is never
    more than :data:`MAX_LATENCY_S` before the frame's arrival (nor after it), re-sync or not:
    what the filter gets is bounded by the host clock, whatever a frame says."""

    def __init__(self) -> None:
        self.offset_s = math.inf
        self._candidates: list[float] = []
        self.resyncs = 0

    def reset(self) -> None:
        self.offset_s = math.inf
        self._candidates = []

    def host_time_s(self, frame: Frame, clock_frequency_hz: int, received_host_s: float) -> float:
        check_stamps(frame, clock_frequency_hz)
        exposure, transmit = mocap_time_s(frame, clock_frequency_hz)
        offset = received_host_s - transmit
        if not math.isfinite(offset):
            raise ClockJump(f"frame stamp {transmit!r} is not a time")
        if math.isfinite(self.offset_s) and abs(offset - self.offset_s) > CLOCK_JUMP_S:
            if self._candidates and abs(offset - self._candidates[-1]) > CLOCK_JUMP_S:
                self._candidates = []
            self._candidates.append(offset)
            if len(self._candidates) < RESYNC_FRAMES:
                raise ClockJump(f"frame stamp jumped {offset - self.offset_s:+.3f} s against the host clock")
            self.offset_s = min(self._candidates)
            self._candidates = []
            self.resyncs += 1
        else:
            self._candidates = []
            self.offset_s = min(self.offset_s, offset)
        stamp = exposure + self.offset_s
        if not received_host_s - MAX_LATENCY_S - CLOCK_JUMP_S <= stamp <= received_host_s:
            # the map's minimum came from another frame than this one: this one is off the map
            raise ClockJump(f"frame stamp maps {stamp - received_host_s:+.3f} s from its arrival")
        return stamp


def _same_host(sender: str, server: str) -> bool:
    """A packet's source is the server's host (an IPv4-mapped sender counts as its IPv4)."""
    try:
        return ip_of(sender) == ip_of(server)
    except ValueError:
        return sender == server


def choose_rigid_body(wanted: str | None, definitions: ModelDefinitions | None) -> int:
    """The id of the rigid body to track (by id or name), or a MocapError saying what there is."""
    known = definitions.names() if definitions is not None else {}
    listing = ", ".join(f"{i} {n!r}" for i, n in sorted(known.items())) or "none described"
    if wanted is None:
        ids = set(known)
        if len(ids) == 1:
            return next(iter(ids))
        raise MocapError(f"the stream has {len(ids)} rigid bodies ({listing}): choose one with --rigid-body ID|NAME")
    if wanted.lstrip("-").isdigit():
        body_id = int(wanted)
        if definitions is not None and known and body_id not in known:
            raise MocapError(f"rigid body {body_id} is not in the stream (it has: {listing})")
        return body_id
    for body_id, name in known.items():
        if name == wanted:
            return body_id
    raise MocapError(f"rigid body {wanted!r} is not in the stream (it has: {listing})")


class NatNetClient:
    """Connects, then (in a thread of its own) turns frames into pose samples for ``on_samples``
    (t_s, (n, 3) ground poses, valid) and says what happens to the stream through ``report``."""

    def __init__(
        self,
        settings: NatNetSettings,
        clock: Clock,
        on_samples: Samples,
        report: Report,
        on_idle: Callable[[float], None] | None = None,
    ) -> None:
        self.settings = settings
        self.on_idle = on_idle
        self.clock = clock
        self.on_samples = on_samples
        self.report = report
        family, address = resolve(settings.server)
        self._server_address = address
        self._family = family
        local = settings.interface or route_source(family, address)
        self.interface = local
        self._command = socket.socket(family, socket.SOCK_DGRAM)
        self._command.bind((local, 0))
        self._command.setblocking(False)
        self._data: socket.socket | None = None
        self.info: ServerInfo | None = None
        self.definitions: ModelDefinitions | None = None
        self.body_id: int | None = None
        self._clock_map = ClockMap()
        self.foreign = 0  # packets from another address than the server's, dropped
        self.jumped = 0  # frames rejected because their stamp jumped
        self.duplicates = 0  # frames that came a second time (on the other socket), dropped
        self._recent_frames: deque[int] = deque(maxlen=_RECENT_FRAMES)
        self._last_frame_host_s: float | None = None
        self._lost = False
        self._failed = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # --- connecting ---------------------------------------------------------------------------

    def _send(self, data: bytes) -> None:
        with contextlib.suppress(OSError):  # e.g. no route: reported by the timeout that follows
            self._command.sendto(data, self._server_address)

    def _receive(self, timeout_s: float) -> list[bytes]:
        """What came from the server (on either socket), at most a batch per socket; packets
        from any other address are counted and dropped."""
        sockets = [self._command] + ([self._data] if self._data is not None else [])
        ready, _, _ = select.select(sockets, [], [], max(0.0, timeout_s))
        out = []
        for sock in ready:
            for data, sender in drain(sock, _MAX_PACKET, MAX_BATCH):
                # server info only as an answer on the command socket
                answer = data[:2] == NAT_SERVERINFO.to_bytes(2, "little")
                if _same_host(sender[0], self._server_address[0]) and (sock is self._command or not answer):
                    out.append(data)
                else:
                    self.foreign += 1
        return out

    def _await(self, message_id: int, request: bytes, timeout_s: float) -> bytes | None:
        deadline = time.monotonic() + timeout_s
        next_send = 0.0
        while (now := time.monotonic()) < deadline:
            if now >= next_send:
                self._send(request)
                next_send = now + _RETRY_S
            for data in self._receive(min(next_send, deadline) - now):
                try:
                    if struct.unpack_from("<H", data)[0] == message_id:
                        return data
                except struct.error:
                    continue
        return None

    def connect(self) -> None:
        """Server info, model definitions, the rigid body, the data socket: or a MocapError."""
        s = self.settings
        answer = self._await(NAT_SERVERINFO, connect_request(), s.connect_timeout_s)
        if answer is None:
            raise MocapError(
                f"no answer from {s} within {s.connect_timeout_s:g} s (is Motive streaming there, and is its"
                " command port right?)"
            )
        try:
            info = decode_packet(answer).body
            assert isinstance(info, ServerInfo)
            check_version(info.protocol)
        except NatNetError as exc:
            raise MocapError(f"{s}: {exc}") from None
        self.info = info
        definitions = self._await(NAT_MODELDEF, message(NAT_REQUEST_MODELDEF), min(1.0, s.connect_timeout_s))
        if definitions is not None:
            try:
                body = decode_packet(definitions, info.protocol).body
                self.definitions = body if isinstance(body, ModelDefinitions) else None
            except NatNetError as exc:
                self.report(self.clock(), f"mocap: model definitions not readable ({exc}); names unknown")
        self.body_id = choose_rigid_body(s.rigid_body, self.definitions)
        self._data = self._open_data_socket(info)

    def _open_data_socket(self, info: ServerInfo) -> socket.socket | None:
        """Multicast: the group at the data port (or a MocapError). Unicast: Motive sends frames
        to the address the connect came from (the command socket); a server that sends them to
        this host's data port instead is heard too, when that port can be bound (None when not:
        the server's own socket has it, on one host)."""
        s = self.settings
        sock = socket.socket(self._family, socket.SOCK_DGRAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            if s.multicast_group is not None:
                sock.bind(("", info.data_port))
                membership = socket.inet_aton(s.multicast_group) + socket.inet_aton(self.interface)
                sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
            else:
                sock.bind((self.interface, info.data_port))
        except OSError as exc:
            sock.close()
            if s.multicast_group is None:
                return None
            reason = exc.strerror or exc
            raise MocapError(f"cannot listen for mocap frames on port {info.data_port}: {reason}") from None
        sock.setblocking(False)
        return sock

    @property
    def body_name(self) -> str:
        names = self.definitions.names() if self.definitions is not None else {}
        return names.get(self.body_id or -1, "")

    def describe(self) -> str:
        info = self.info
        assert info is not None
        name = f" {self.body_name!r}" if self.body_name else ""
        if self.settings.multicast_group:
            mode = f"multicast {self.settings.multicast_group}"
        else:
            mode = "unicast" + ("" if self._data is not None else " to the command socket")
        return (
            f"{self.settings} ({info.application} {'.'.join(map(str, info.application_version[:2]))}, NatNet"
            f" {info.protocol[0]}.{info.protocol[1]}, {mode} on port {info.data_port}), rigid body {self.body_id}{name}"
        )

    # --- streaming ----------------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="rollo-natnet", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_keepalive = time.monotonic() + _KEEPALIVE_S
        next_reconnect = 0.0
        while not self._stop.is_set():
            batch = self._receive(0.05)
            now_host = self.clock()
            try:
                self.handle(batch, now_host)
                if not batch and self.on_idle is not None:
                    self.on_idle(now_host)
            except Exception as exc:  # a failing consumer must not end the stream silently
                if not self._failed:
                    self._failed = True
                    self.report(now_host, f"mocap: samples not delivered: {type(exc).__name__}: {exc}")
            now = time.monotonic()
            if self.settings.multicast_group is None and now >= next_keepalive:
                self._send(message(NAT_KEEPALIVE))
                next_keepalive = now + _KEEPALIVE_S
            if self._lost and now >= next_reconnect:
                self._send(connect_request())  # a restarted server takes us back
                next_reconnect = now + _KEEPALIVE_S

    def handle(self, packets: list[bytes], received_host_s: float) -> None:
        """Decode packets received at ``received_host_s``; deliver samples; notice losses."""
        assert self.info is not None and self.body_id is not None
        t_out: list[float] = []
        poses: list[tuple[float, float, float]] = []
        valid: list[bool] = []
        for packet in packets:
            try:
                decoded = decode_packet(packet, self.info.protocol)
            except NatNetError as exc:
                self.report(received_host_s, f"mocap: packet ignored: {exc}")
                continue
            if decoded.message_id == NAT_SERVERINFO and isinstance(decoded.body, ServerInfo):
                self.info = decoded.body
                continue
            if decoded.message_id != NAT_FRAMEOFDATA or not isinstance(decoded.body, Frame):
                continue
            if decoded.body.frame_number in self._recent_frames:
                self.duplicates += 1  # a server that sends to both addresses: each frame once
                continue
            self._recent_frames.append(decoded.body.frame_number)
            body = decoded.body.rigid_body(self.body_id)
            if body is None:
                continue
            resyncs = self._clock_map.resyncs
            try:
                stamp = self._clock_map.host_time_s(decoded.body, self.info.clock_frequency_hz, received_host_s)
            except ClockJump as exc:
                self.jumped += 1
                if self.jumped == 1 or self.jumped % 1000 == 0:
                    self.report(
                        received_host_s,
                        f"mocap: frame {decoded.body.frame_number} rejected ({self.jumped} so far): {exc}",
                    )
                continue
            if self._clock_map.resyncs != resyncs:
                self.report(received_host_s, "mocap: the mocap clock jumped; stamps re-synced to the host clock")
            self._last_frame_host_s = received_host_s
            if self._lost:
                self._lost = False
                self.report(received_host_s, "mocap: stream back")
            t_out.append(stamp)
            if body.tracking_valid:
                poses.append(ground_pose(body, self.settings.up_axis))
                valid.append(True)
            else:
                poses.append((math.nan, math.nan, math.nan))
                valid.append(False)
        if t_out:
            self.on_samples(np.array(t_out), np.array(poses), np.array(valid, dtype=bool))
        last = self._last_frame_host_s
        if not self._lost and last is not None and received_host_s - last > self.settings.lost_after_s:
            self._lost = True
            self._clock_map.reset()
            self._recent_frames.clear()  # a restarted server numbers its frames from 1 again
            self.report(
                received_host_s,
                f"mocap: stream lost (no frame of rigid body {self.body_id} for {received_host_s - last:.2f} s);"
                " filtering on odometry until it comes back",
            )

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._command.close()
        if self._data is not None:
            self._data.close()


def check_safe(settings: NatNetSettings) -> None:
    """A natnet:// URL is the user naming its host; a multicast group only when given."""
    if settings.multicast_group is not None:
        try:
            socket.inet_aton(settings.multicast_group)
        except OSError:
            raise MocapError(f"bad multicast group {settings.multicast_group!r}: expected an IPv4 address") from None
        if not 224 <= int(settings.multicast_group.split(".")[0]) <= 239:
            raise MocapError(f"{settings.multicast_group} is not a multicast group (224.0.0.0–239.255.255.255)")
    if settings.interface is not None:
        try:
            is_loopback(settings.interface)
        except ValueError:
            raise UnsafeTargetError(f"bad interface address {settings.interface!r}") from None


__all__ = [
    "SIM_SOURCE",
    "ClockMap",
    "MocapError",
    "NatNetClient",
    "NatNetSettings",
    "choose_rigid_body",
    "ground_pose",
    "mocap_settings",
    "mocap_time_s",
    "parse_mocap_url",
]

"""The simulator as a Motive stand-in: its mocap samples as NatNet frames on loopback.

Like Motive: requests on the command port (connect → server info, model definitions, keep-alive,
echo; anything else → "unrecognized request"); frames sent from the data port announced in the
server info, Y up, one frame per mocap sample (120 Hz by default) at the sample's arrival time on
the wall clock. A dropout is an untracked frame. The mocap clock starts at zero when the server
starts and ticks at :data:`CLOCK_HZ`.

Paced as Motive paces them: a server given its simulator (:meth:`NatNetServer.serve_from`) wakes
at each sample's own time on the monotonic clock, has the simulator take it then, and sends it at
its arrival, one frame per period; a late wake-up sends that frame late, not a burst of frames
queued meanwhile. Frame numbers count every frame since the server started, sent or not (no
client, streaming paused), as Motive counts them: one count for every client.

Where the frames go, as Motive does it:

- unicast: to each client's own address, the one its connect request and keep-alives came from
  (OptiTrack's SDK 4 clients, its Python sample and the ``natnet`` package read frames on that
  socket; libNatNet takes frames only from the server's data port as their source);
- multicast (``multicast_group``): to the group at the data port, announced in the server info
  (Motive's default, 239.255.42.99:1511), out of the loopback interface only.
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import socket
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from rollo.errors import EndpointError
from rollo.io.link import Endpoint, bind_udp, bound_endpoint, drain
from rollo.mocap.natnet import (
    NAT_CONNECT,
    NAT_DISCONNECT,
    NAT_ECHOREQUEST,
    NAT_ECHORESPONSE,
    NAT_KEEPALIVE,
    NAT_REQUEST_MODELDEF,
    NAT_UNRECOGNIZED_REQUEST,
    Frame,
    ModelDefinitions,
    NatNetError,
    RigidBody,
    RigidBodyDescription,
    ServerInfo,
    check_multicast_group,
    encode_frame,
    encode_model_definitions,
    encode_server_info,
    message,
    split_message,
)
from rollo.sim.robot import SimSamples

CLOCK_HZ = 10_000_000
#: Motive's default multicast group (its data port: 1511).
DEFAULT_MULTICAST_GROUP = "239.255.42.99"
DEFAULT_BODY_ID = 1
DEFAULT_BODY_NAME = "Rollo"
#: Height of the rigid body's origin above the floor (m), Motive's y.
BODY_HEIGHT_M = 0.12
#: Camera readout before Motive has the data (s): received − mid-exposure.
CAMERA_LATENCY_S = 0.004
#: A unicast client not heard from (connect, keep-alive, any request) for this long is gone: its
#: frames stop (clients keep alive every second; one that quit without a word is forgotten).
CLIENT_TIMEOUT_S = 10.0
_FLOAT32 = struct.Struct("<6f")
#: How often the server looks at its command socket when no frame is due sooner (s).
REQUEST_POLL_S = 0.01


class SampleSource(Protocol):
    """Where the frames' samples come from: the simulator, asked to take each one on time."""

    def next_sample_s(self) -> float:
        """When the next sample is taken (the server's clock, s)."""
        ...

    def catch_up(self, t_s: float) -> None:
        """Take the samples due by ``t_s`` now (they come back through :meth:`NatNetServer.publish`)."""
        ...


@dataclass(frozen=True, slots=True)
class NatNetServerConfig:
    version: tuple[int, int] = (3, 0)
    body_id: int = DEFAULT_BODY_ID
    body_name: str = DEFAULT_BODY_NAME
    data_port: int = 0  # 0: the command port + 1 (Motive's 1510/1511 pattern), or any free port
    multicast_group: str | None = None  # None: unicast, as Motive's "Unicast" transmission type


def motive_body(body_id: int, x_m: float, y_m: float, theta_rad: float, valid: bool) -> RigidBody:
    """A ground pose as Motive streams it with Y up: (x, height, −y), yaw θ about +Y, in float32."""
    if not valid:
        return RigidBody(body_id, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, False)
    half = theta_rad / 2.0
    x, y, z, qy, qw, error = _FLOAT32.unpack(
        _FLOAT32.pack(x_m, BODY_HEIGHT_M, -y_m, math.sin(half), math.cos(half), 2e-4)
    )
    return RigidBody(body_id, (x, y, z), (0.0, qy, 0.0, qw), error, True)


def _free_port_pair(host: str, shared: bool) -> tuple[socket.socket, socket.socket]:
    """A command socket on an ephemeral port and a data socket on the port after it (``shared``:
    multicast listeners on this host may bind the data port too)."""
    for _ in range(50):
        command = bind_udp(Endpoint(host, 0), loopback_only=True)
        port = bound_endpoint(command).port
        if port < 65535:
            try:
                return command, bind_udp(Endpoint(host, port + 1), loopback_only=True, reuse_address=shared)
            except EndpointError:
                pass
        command.close()
    raise OSError("no free pair of UDP ports on loopback")


def _multicast_sender(sock: socket.socket, host: str) -> None:
    """Multicast out of the loopback interface only, looped back to this host's listeners."""
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(host))
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)


class NatNetServer:
    """Serves queued mocap samples to connected clients from a thread (loopback only)."""

    def __init__(
        self,
        endpoint: Endpoint,
        config: NatNetServerConfig = NatNetServerConfig(),
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.clock = clock
        group = None if config.multicast_group is None else check_multicast_group(config.multicast_group)
        if endpoint.port == 0 and config.data_port == 0:
            self._socket, self._data = _free_port_pair(endpoint.host, shared=group is not None)
        else:
            self._socket = bind_udp(endpoint, loopback_only=True)
            port = config.data_port or bound_endpoint(self._socket).port + 1
            try:
                self._data = bind_udp(
                    Endpoint(endpoint.host, port), loopback_only=True, reuse_address=group is not None
                )
            except BaseException:
                self._socket.close()
                raise
        self.data_port = bound_endpoint(self._data).port
        if group is not None:
            _multicast_sender(self._data, bound_endpoint(self._data).host)
        self.start_s = clock()
        self.info = ServerInfo("Motive", (2, 1, 0, 0), (*config.version, 0, 0), CLOCK_HZ, self.data_port,
                               group is not None, group or DEFAULT_MULTICAST_GROUP)  # fmt: skip
        self.definitions = ModelDefinitions((RigidBodyDescription(config.body_id, config.body_name, -1),), ())
        self.clients: dict[tuple[str, int], float] = {}  # command address → last heard (s)
        self._queue: deque[tuple[float, float, RigidBody]] = deque()  # (arrival, stamp, body)
        self._lock = threading.Lock()
        self._frame_number = 0
        self._paused = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._source: SampleSource | None = None
        # a sample published from another thread wakes the server's wait at once
        self._wake_read, self._wake_write = os.pipe()
        os.set_blocking(self._wake_read, False)
        os.set_blocking(self._wake_write, False)

    @property
    def endpoint(self) -> Endpoint:
        return bound_endpoint(self._socket)

    def destination(self) -> str:
        """Where the frames go, in words."""
        group = self.config.multicast_group
        return f"to multicast group {group}:{self.data_port}" if group else "to each client's own address"

    def ticks(self, t_s: float) -> int:
        return max(0, round((t_s - self.start_s) * CLOCK_HZ))

    # --- what to send -------------------------------------------------------------------------

    def publish(self, samples: SimSamples) -> None:
        """Queue the mocap samples of a simulator step (sent at their arrival times)."""
        with self._lock:
            mocap = samples.mocap
            for arrival, stamp, (x, y, th), ok in zip(
                samples.mocap_arrival_s.tolist(),
                mocap.t_s.tolist(),
                mocap.pose.tolist(),
                samples.mocap_valid.tolist(),
                strict=True,
            ):
                self._queue.append((arrival, stamp, motive_body(self.config.body_id, x, y, th, ok)))
        with contextlib.suppress(BlockingIOError):  # a wake-up already pending is enough
            os.write(self._wake_write, b"\0")

    def serve_from(self, source: SampleSource) -> None:
        """Pace the frames on ``source``'s samples: each taken at its own time (see the module)."""
        self._source = source

    def pause(self, paused: bool) -> None:
        """Stop (or resume) sending frames, as if Motive's streaming were switched off."""
        self._paused = paused

    def frame(self, stamp_s: float, body: RigidBody, transmit_s: float) -> bytes:
        self._frame_number += 1
        mid = self.ticks(stamp_s)
        transmit = max(mid, self.ticks(transmit_s))
        frame = Frame(
            self._frame_number,
            (body,),
            stamp_s - self.start_s,
            mid,
            min(mid + round(CAMERA_LATENCY_S * CLOCK_HZ), transmit),  # in order: exposure, received, sent
            transmit,
            0,
        )
        return encode_frame(frame, self.config.version)

    # --- requests -----------------------------------------------------------------------------

    def answer(self, packet: bytes, sender: tuple[str, int]) -> bytes | None:
        """The reply to one request (None for keep-alives and disconnects)."""
        try:
            message_id, payload = split_message(packet)
        except NatNetError:
            return message(NAT_UNRECOGNIZED_REQUEST)
        if message_id == NAT_CONNECT:
            self.clients[sender] = self.clock()
            return encode_server_info(self.info)
        if sender in self.clients:
            self.clients[sender] = self.clock()  # any request is a sign of life
        if message_id == NAT_REQUEST_MODELDEF:
            return encode_model_definitions(self.definitions, self.config.version)
        if message_id == NAT_KEEPALIVE:
            return None
        if message_id == NAT_DISCONNECT:
            self.clients.pop(sender, None)
            return None
        if message_id == NAT_ECHOREQUEST and len(payload) >= 8:
            return message(NAT_ECHORESPONSE, payload[:8] + struct.pack("<Q", self.ticks(self.clock())))
        return message(NAT_UNRECOGNIZED_REQUEST)

    # --- the thread ---------------------------------------------------------------------------

    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="rollo-natnet-server", daemon=True)
        self._thread.start()

    def _next_due_s(self) -> float | None:
        """The next moment there is work: a queued frame's arrival, or the next sample's time."""
        with self._lock:
            due = self._queue[0][0] if self._queue else None
        source = self._source
        if source is not None:
            taken = source.next_sample_s()
            due = taken if due is None else min(due, taken)
        return due

    def _run(self) -> None:
        while not self._stop.is_set():
            due = self._next_due_s()
            now = self.clock()
            timeout = REQUEST_POLL_S if due is None else min(REQUEST_POLL_S, max(0.0, due - now))
            requests = self._socket.fileno()
            ready, _, _ = select.select([requests, self._wake_read], [], [], timeout)
            if self._wake_read in ready:
                with contextlib.suppress(BlockingIOError):
                    os.read(self._wake_read, 4096)
            if requests in ready:
                self._serve_requests()
            now = self.clock()
            source = self._source
            if source is not None and now >= source.next_sample_s():
                source.catch_up(now)  # the sample taken now, not at the simulator's next step
            self._send_due(self.clock())

    def _serve_requests(self) -> None:
        for packet, sender in drain(self._socket, 65536):
            reply = self.answer(packet, sender[:2])
            if reply is not None:
                self._socket.sendto(reply, sender[:2])

    def _send_due(self, now_s: float) -> None:
        due: list[tuple[float, float, RigidBody]] = []
        with self._lock:
            while self._queue and self._queue[0][0] <= now_s:
                due.append(self._queue.popleft())
        gone = [client for client, heard in self.clients.items() if now_s - heard > CLIENT_TIMEOUT_S]
        for client in gone:
            del self.clients[client]
        if self._paused or (not self.clients and self.config.multicast_group is None):
            self._frame_number += len(due)  # Motive counts the frames it does not send too
            return
        group = self.config.multicast_group
        for _, stamp, body in due:
            packet = self.frame(stamp, body, now_s)
            # from the data port: libNatNet tells frames from command replies by their source port
            targets = [(group, self.data_port)] if group is not None else list(self.clients)
            for target in targets:
                with contextlib.suppress(OSError):  # a client gone: Motive keeps streaming
                    self._data.sendto(packet, target)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def close(self) -> None:
        self.stop()
        self._socket.close()
        self._data.close()
        for end in (self._wake_read, self._wake_write):
            with contextlib.suppress(OSError):
                os.close(end)


__all__ = [
    "CLOCK_HZ",
    "DEFAULT_MULTICAST_GROUP",
    "NatNetServer",
    "NatNetServerConfig",
    "SampleSource",
    "motive_body",
]

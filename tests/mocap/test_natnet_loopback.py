"""The simulator's NatNet server and rollo's client, on loopback; the frames checked by the
independent ``natnet`` package. Every loop is bounded; every socket is on 127.0.0.1."""

from __future__ import annotations

import math
import socket
import struct
import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from rollo.io.link import Endpoint
from rollo.mocap.client import (
    ClockMap,
    MocapError,
    NatNetClient,
    NatNetSettings,
    choose_rigid_body,
    ground_pose,
    parse_mocap_url,
)
from rollo.mocap.natnet import (
    NAT_KEEPALIVE,
    NAT_UNRECOGNIZED_REQUEST,
    Frame,
    ModelDefinitions,
    RigidBody,
    RigidBodyDescription,
    connect_request,
    decode_frame,
    decode_packet,
    encode_frame,
    encode_model_definitions,
    encode_server_info,
    message,
    split_message,
)
from rollo.numerics.trajectory import Trajectory
from rollo.sim.natnet_server import CLOCK_HZ, NatNetServer, NatNetServerConfig, motive_body
from rollo.sim.robot import SimSamples

natnet = pytest.importorskip("natnet")


def samples(t_s: np.ndarray, x_m: np.ndarray, valid: np.ndarray, latency_s: float = 0.0) -> SimSamples:
    n = len(t_s)
    mocap = Trajectory(t_s, np.column_stack([x_m, np.full(n, 0.5), np.full(n, 0.3)]))
    return SimSamples(mocap=mocap, mocap_arrival_s=t_s + latency_s, mocap_valid=valid)


# --- pure parts ------------------------------------------------------------------------------


def test_ground_pose_y_up_and_z_up() -> None:
    half = 0.7 / 2
    y_up = RigidBody(1, (0.4, 0.12, -0.25), (0.0, math.sin(half), 0.0, math.cos(half)), 0.0, True)
    assert ground_pose(y_up, "y") == pytest.approx((0.4, 0.25, 0.7), abs=1e-12)
    z_up = RigidBody(1, (0.4, 0.25, 0.12), (0.0, 0.0, math.sin(half), math.cos(half)), 0.0, True)
    assert ground_pose(z_up, "z") == pytest.approx((0.4, 0.25, 0.7), abs=1e-12)
    # the simulator's Motive body (float32, as streamed) inverts to the ground pose it was made from
    assert ground_pose(motive_body(3, 1.5, -2.0, -2.5, True)) == pytest.approx((1.5, -2.0, -2.5), abs=1e-7)


def test_clock_map_takes_the_smallest_transit() -> None:
    clock_map = ClockMap()

    def frame(mid_s: float, transmit_s: float) -> Frame:
        return Frame(1, (), mid_s, round(mid_s * 1e6), 0, round(transmit_s * 1e6), 0)

    # mocap clock 1000 s behind the host; transits 3 ms then 1 ms; exposure 5 ms before transmit
    assert clock_map.host_time_s(frame(10.0, 10.005), 1_000_000, 1010.008) == pytest.approx(1010.003, abs=1e-9)
    assert clock_map.host_time_s(frame(11.0, 11.005), 1_000_000, 1011.006) == pytest.approx(1011.001, abs=1e-9)
    assert clock_map.host_time_s(frame(12.0, 12.005), 1_000_000, 1012.010) == pytest.approx(1012.001, abs=1e-9)
    # without a clock frequency Motive's timestamp is the time base
    other = ClockMap()
    assert other.host_time_s(Frame(1, (), 5.0, 0, 0, 0, 0), 0, 105.002) == pytest.approx(105.002)


def test_choosing_the_rigid_body() -> None:
    defs = ModelDefinitions((RigidBodyDescription(2, "RaceQuad", -1), RigidBodyDescription(5, "Rollo", -1)), ())
    assert choose_rigid_body("Rollo", defs) == 5
    assert choose_rigid_body("2", defs) == 2
    with pytest.raises(MocapError, match=r"rigid body 'Nope' is not in the stream \(it has: 2 'RaceQuad', 5 'Rollo'\)"):
        choose_rigid_body("Nope", defs)
    with pytest.raises(MocapError, match="rigid body 9 is not in the stream"):
        choose_rigid_body("9", defs)
    with pytest.raises(MocapError, match=r"the stream has 2 rigid bodies .*choose one with --rigid-body"):
        choose_rigid_body(None, defs)
    assert choose_rigid_body(None, ModelDefinitions((RigidBodyDescription(7, "", -1),), ())) == 7


def test_mocap_urls() -> None:
    assert parse_mocap_url("natnet://127.0.0.1") == Endpoint("127.0.0.1", 1510)
    assert parse_mocap_url("natnet://127.0.0.1:4000/") == Endpoint("127.0.0.1", 4000)
    with pytest.raises(ValueError, match="expected sim or natnet://HOST"):
        parse_mocap_url("vicon://127.0.0.1")


@pytest.mark.parametrize("version", [(3, 0), (4, 0), (4, 1)])
def test_frames_round_trip_and_the_independent_parser_agrees(version: tuple[int, int]) -> None:
    from natnet.data_frame import DataFrame
    from natnet.packet_buffer import PacketBuffer
    from natnet.version import Version

    bodies = (motive_body(1, 0.25, -0.5, 1.2, True), motive_body(4, 0.0, 0.0, 0.0, False))
    frame = Frame(41, bodies, 12.5, 125_000_000, 125_040_000, 125_060_000, 0)
    packet = encode_frame(frame, version)
    assert decode_packet(packet, version).body == frame
    buffer = PacketBuffer(packet)
    assert (buffer.read_uint16(), buffer.read_uint16()) == (7, len(packet) - 4)
    theirs = DataFrame.read_from_buffer(buffer, Version(*version))
    assert theirs.prefix.frame_number == 41
    assert [(b.id_num, b.pos, b.rot, b.tracking_valid) for b in theirs.rigid_bodies] == [
        (mine.id, mine.position, mine.orientation, mine.tracking_valid) for mine in bodies
    ]
    assert theirs.suffix.timestamp == 12.5
    assert (theirs.suffix.stamp_camera_mid_exposure, theirs.suffix.stamp_transmit) == (125_000_000, 125_060_000)


def test_model_definitions_and_server_info_round_trip() -> None:
    from natnet.data_descriptions import DataDescriptions
    from natnet.packet_buffer import PacketBuffer
    from natnet.version import Version

    defs = ModelDefinitions((RigidBodyDescription(1, "Rollo", -1),), ("Rollo",))
    for version in ((3, 0), (4, 1)):
        packet = encode_model_definitions(defs, version)
        assert decode_packet(packet, version).body == defs
        buffer = PacketBuffer(packet)
        buffer.read_uint32()
        theirs = DataDescriptions.read_from_buffer(buffer, Version(*version))
        assert [(b.name, b.id_num) for b in theirs.rigid_bodies] == [("Rollo", 1)]
    server = NatNetServer(Endpoint("127.0.0.1", 0))
    try:
        assert decode_packet(encode_server_info(server.info)).body == server.info
        assert server.info.data_port == server.endpoint.port + 1
    finally:
        server.close()


# --- on loopback -----------------------------------------------------------------------------


class Collected:
    def __init__(self) -> None:
        self.t: list[np.ndarray] = []
        self.pose: list[np.ndarray] = []
        self.valid: list[np.ndarray] = []
        self.events: list[str] = []
        self.lock = threading.Lock()

    def samples(self, t: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> None:
        with self.lock:
            self.t.append(t)
            self.pose.append(xyz)
            self.valid.append(valid)

    def report(self, _t: float, text: str) -> None:
        with self.lock:
            self.events.append(text)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with self.lock:
            return np.concatenate(self.t), np.concatenate(self.pose), np.concatenate(self.valid)

    def wait(self, count: int, timeout_s: float) -> int:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                n = sum(len(t) for t in self.t)
            if n >= count:
                return n
            time.sleep(0.01)
        return n


@pytest.fixture
def server() -> Iterator[NatNetServer]:
    srv = NatNetServer(Endpoint("127.0.0.1", 0), NatNetServerConfig((4, 1), body_id=3, body_name="Rollo"))
    srv.start()
    yield srv
    srv.close()


@pytest.mark.wallclock  # the stamps' loopback transit is bounded (5 ms)
def test_stream_end_to_end_with_dropouts_loss_and_recovery(server: NatNetServer) -> None:
    got = Collected()
    client = NatNetClient(NatNetSettings(server.endpoint, rigid_body="Rollo"), time.time, got.samples, got.report)
    try:
        client.connect()
        assert client.body_id == 3 and client.info is not None and client.info.protocol == (4, 1)
        assert "NatNet 4.1, unicast" in client.describe()
        client.start()
        t0 = time.time()
        stamps = t0 + np.arange(40) / 120.0
        valid = np.ones(40, dtype=bool)
        valid[10:20] = False  # untracked frames
        server.publish(samples(stamps, np.arange(40) * 0.01, valid, latency_s=0.004))
        assert got.wait(40, 5.0) == 40
        t, xyz, ok = got.arrays()
        assert list(ok) == list(valid)
        assert np.all(np.isnan(xyz[~ok])) and not np.any(xyz[~ok] == 0.0)  # dropouts, not zeros
        assert xyz[ok] == pytest.approx(
            np.column_stack([np.arange(40) * 0.01, np.full(40, 0.5), np.full(40, 0.3)])[ok], abs=1e-6
        )
        # stamps: the mocap's exposure times back on the host clock: loopback transit, µs–ms on an
        # idle machine; 5 ms failed once with the suite beside CI, so the bound is the clock's
        # (a wrong base is seconds off), not the machine's load
        assert np.all(t - stamps >= -1e-6) and np.all(t - stamps < 0.25)
        # the stream stops: reported once, then picked up again
        server.pause(True)
        deadline = time.monotonic() + 3.0
        while not any("stream lost" in e for e in got.events) and time.monotonic() < deadline:
            time.sleep(0.02)
        server.pause(False)
        server.publish(samples(time.time() + np.arange(5) / 120.0, np.zeros(5), np.ones(5, dtype=bool)))
        assert got.wait(45, 3.0) == 45
        deadline = time.monotonic() + 2.0
        while "mocap: stream back" not in got.events and time.monotonic() < deadline:
            time.sleep(0.02)
        lost = [e for e in got.events if "stream lost" in e]
        assert len(lost) == 1 and "rigid body 3" in lost[0]
        assert "mocap: stream back" in got.events
    finally:
        client.close()


def test_a_rigid_body_not_in_the_stream(server: NatNetServer) -> None:
    client = NatNetClient(
        NatNetSettings(server.endpoint, rigid_body="Quad"), time.time, lambda *_: None, lambda *_: None
    )
    try:
        with pytest.raises(MocapError, match=r"rigid body 'Quad' is not in the stream \(it has: 3 'Rollo'\)"):
            client.connect()
    finally:
        client.close()


@pytest.mark.wallclock
def test_a_server_that_never_answers() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        settings = NatNetSettings(Endpoint("127.0.0.1", port), connect_timeout_s=0.6)
        client = NatNetClient(settings, time.time, lambda *_: None, lambda *_: None)
        start = time.monotonic()
        try:
            with pytest.raises(MocapError, match=rf"no answer from natnet://127.0.0.1:{port} within 0.6 s"):
                client.connect()
        finally:
            client.close()
        assert 0.55 < time.monotonic() - start < 2.0
        silent.setblocking(False)
        requests = []
        while True:
            try:
                requests.append(silent.recv(1024))
            except BlockingIOError:
                break
        assert len(requests) >= 2 and all(split_message(r)[0] == 0 for r in requests)  # connect, retried


def test_garbled_packets_in_the_stream_are_reported_not_fatal(server: NatNetServer) -> None:
    got = Collected()
    client = NatNetClient(NatNetSettings(server.endpoint), time.time, got.samples, got.report)
    try:
        client.connect()
        frame = encode_frame(
            Frame(1, (motive_body(3, 0.1, 0.2, 0.3, True),), 1.0, CLOCK_HZ, CLOCK_HZ, CLOCK_HZ, 0), (4, 1)
        )
        client.handle([frame[:20], struct.pack("<HH", 99, 0), frame], time.time())
        t, xyz, ok = got.arrays()
        assert len(t) == 1 and ok[0] and xyz[0] == pytest.approx((0.1, 0.2, 0.3), abs=1e-6)
        assert any("packet ignored: truncated frame of data" in e for e in got.events)
        assert any("packet ignored: unknown NatNet message id 99" in e for e in got.events)
    finally:
        client.close()


def test_the_server_answers_like_motive(server: NatNetServer) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(2.0)
        address = (server.endpoint.host, server.endpoint.port)
        sock.sendto(message(4), address)
        assert decode_packet(sock.recv(65536), (4, 1)).body == server.definitions
        sock.sendto(message(12, struct.pack("<Q", 1234)), address)
        reply = sock.recv(65536)
        assert split_message(reply)[0] == 13 and reply[4:12] == struct.pack("<Q", 1234)
        sock.sendto(message(55), address)
        assert split_message(sock.recv(65536))[0] == NAT_UNRECOGNIZED_REQUEST
        sock.sendto(b"\x01", address)
        assert split_message(sock.recv(65536))[0] == NAT_UNRECOGNIZED_REQUEST


@pytest.mark.slow
def test_a_restarted_server_is_picked_up_without_a_restart_of_the_client() -> None:
    first = NatNetServer(Endpoint("127.0.0.1", 0))
    first.start()
    endpoint = first.endpoint
    got = Collected()
    client = NatNetClient(NatNetSettings(endpoint, lost_after_s=0.3), time.time, got.samples, got.report)
    second: NatNetServer | None = None
    try:
        client.connect()
        # unicast by default: frames come to the socket the connect came from, as Motive sends them;
        # the announced data port is the server's own on this host, so no data socket is bound
        assert client._data is None
        client.start()
        first.publish(samples(time.time() + np.arange(3) / 120.0, np.zeros(3), np.ones(3, dtype=bool)))
        assert got.wait(3, 3.0) == 3
        first.close()  # Motive quits: the client only notices the silence
        deadline = time.monotonic() + 3.0
        while not any("stream lost" in e for e in got.events) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert any("stream lost" in e for e in got.events)
        second = NatNetServer(endpoint, NatNetServerConfig(data_port=first.data_port))
        second.start()
        deadline = time.monotonic() + 5.0
        while not second.clients and time.monotonic() < deadline:  # the client asks again by itself
            time.sleep(0.02)
        assert second.clients
        second.publish(samples(time.time() + np.arange(3) / 120.0, np.ones(3), np.ones(3, dtype=bool)))
        assert got.wait(6, 3.0) == 6
        _, xyz, ok = got.arrays()
        assert list(xyz[3:, 0]) == [1.0, 1.0, 1.0] and ok.all()
        deadline = time.monotonic() + 2.0
        while "mocap: stream back" not in got.events and time.monotonic() < deadline:
            time.sleep(0.02)
        assert "mocap: stream back" in got.events
    finally:
        client.close()
        if second is not None:
            second.close()


def test_the_stand_in_forgets_clients_that_went_silent() -> None:
    # issue 23, item 13: after 2000 connects from closed ports the stand-in sent to all of them
    from rollo.sim.natnet_server import CLIENT_TIMEOUT_S

    now = [1000.0]
    server = NatNetServer(Endpoint("127.0.0.1", 0), NatNetServerConfig(), clock=lambda: now[0])
    try:
        for k in range(2000):
            server.answer(connect_request(), ("127.0.0.1", 20_000 + k))
        assert len(server.clients) == 2000
        now[0] += CLIENT_TIMEOUT_S / 2
        server.answer(message(NAT_KEEPALIVE), ("127.0.0.1", 20_000))  # one keeps alive
        now[0] += CLIENT_TIMEOUT_S / 2 + 0.1
        server._send_due(now[0])
        assert list(server.clients) == [("127.0.0.1", 20_000)]
    finally:
        server.close()


# --- issue 28, item 4: Motive's pacing and frame count -------------------------------------------


def _frame_numbers(sock: socket.socket, count: int, timeout_s: float = 3.0) -> list[int]:
    numbers: list[int] = []
    deadline = time.monotonic() + timeout_s
    while len(numbers) < count and time.monotonic() < deadline:
        try:
            message_id, payload = split_message(sock.recv(65536))
        except TimeoutError:
            continue
        if message_id == 7:  # NAT_FRAMEOFDATA
            numbers.append(decode_frame(payload, (3, 0)).frame_number)
    return numbers


def test_frame_numbers_count_every_frame_since_the_start_for_every_client() -> None:
    now = [1000.0]
    server = NatNetServer(Endpoint("127.0.0.1", 0), NatNetServerConfig(), clock=lambda: now[0])
    try:
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as first,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as second,
        ):
            for sock in (first, second):
                sock.bind(("127.0.0.1", 0))
                sock.settimeout(0.5)
            t = now[0] + np.arange(9) / 120.0
            server.publish(samples(t, np.zeros(9), np.ones(9, bool)))
            now[0] = float(t[2])
            server._send_due(now[0])  # three frames with no client: counted, not sent
            server.answer(connect_request(), first.getsockname())
            now[0] = float(t[5])
            server._send_due(now[0])
            server.answer(connect_request(), second.getsockname())  # joins later
            now[0] = float(t[8])
            server._send_due(now[0])
            assert _frame_numbers(first, 6) == [4, 5, 6, 7, 8, 9]
            assert _frame_numbers(second, 3) == [7, 8, 9]  # Motive's count, not one of its own
    finally:
        server.close()


class _Grid:
    """A sample source on a 120 Hz grid, as the simulator is: each sample taken when asked."""

    def __init__(self, server: NatNetServer, start_s: float) -> None:
        self.server, self.start_s, self.k, self.asked = server, start_s, 0, 0

    def next_sample_s(self) -> float:
        return self.start_s + self.k / 120.0

    def catch_up(self, t_s: float) -> None:
        self.asked += 1
        last = math.floor((t_s - self.start_s) * 120.0 + 1e-9)
        t = self.start_s + np.arange(self.k, last + 1) / 120.0
        self.k = last + 1
        self.server.publish(samples(t, np.zeros(len(t)), np.ones(len(t), bool)))


@pytest.mark.wallclock
def test_frames_are_paced_one_per_period_from_the_sample_s_time() -> None:
    # wall-clock bound, as the issue asks (the benchmark has the idle and loaded figures):
    # every frame leaves at its sample's time, not with the next step's batch
    server = NatNetServer(Endpoint("127.0.0.1", 0), NatNetServerConfig(), clock=time.monotonic)
    grid = _Grid(server, time.monotonic() + 0.2)
    server.serve_from(grid)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.5)
        server.answer(connect_request(), sock.getsockname())
        server.start()
        try:
            arrivals: list[float] = []
            stamps: list[float] = []
            deadline = time.monotonic() + 5.0
            while len(arrivals) < 240 and time.monotonic() < deadline:
                try:
                    message_id, payload = split_message(sock.recv(65536))
                except TimeoutError:
                    continue
                if message_id == 7:
                    arrivals.append(time.monotonic())
                    stamps.append(decode_frame(payload, (3, 0)).timestamp_s)
        finally:
            server.close()
    assert len(arrivals) == 240
    assert np.allclose(np.diff(stamps), 1 / 120.0, atol=1e-9)  # every sample, once, in order
    # the structure, with a loaded CI's slack (the p99 figures are the benchmark's): no
    # bursts (the old pacing sent 18 % of frames < 1 ms after the last) and a median error < 1 ms
    # (it was 1.8 ms)
    interval = np.diff(arrivals)
    error_ms = np.abs(interval - 1 / 120.0) * 1e3
    assert np.mean(interval < 1e-3) <= 0.02, np.percentile(error_ms, [50, 90, 99, 100])
    assert np.median(error_ms) < 1.0, np.percentile(error_ms, [50, 90, 99, 100])
    assert grid.asked >= 200  # taken by the server at their times, not by another step

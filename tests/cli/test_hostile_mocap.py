"""A NatNet stream that lies: ``rollo localize`` keeps its tick and watchdog, and its filter, through
forged frames (issue 23, item 2). The Motive stand-in runs in this process, fed by the test; the
forged frames go out of its own data socket. Everything on 127.0.0.1."""

from __future__ import annotations

import signal
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rollo.io.link import Endpoint
from rollo.mocap.natnet import Frame, encode_frame
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.sim.natnet_server import NatNetServer, NatNetServerConfig, motive_body
from rollo.sim.robot import SimSamples
from tests.cli.test_drive_cli import burst_start
from tests.cli.test_output_blocked import _wait_for_file
from tests.conftest import Receiver, start_rollo

pytestmark = pytest.mark.wallclock

DRIVE = bytes.fromhex("7C 55 11")
STOP = bytes.fromhex("7B 50 10")


class Feeder:
    """120 Hz of a robot standing at (0.5, 0.2), published to the stand-in on the wall clock."""

    def __init__(self, server: NatNetServer) -> None:
        self.server = server
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        for _ in range(120 * 60):  # at most a minute
            if self._stop.is_set():
                return
            now = time.time()
            one = np.array([now])
            mocap = Trajectory(one, np.array([[0.5, 0.2, 0.3]]))
            self.server.publish(SimSamples(mocap=mocap, mocap_arrival_s=one + 0.002, mocap_valid=np.array([True])))
            time.sleep(1 / 120)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)


def forge(server: NatNetServer, mid_ahead_s: float, transmit_ahead_s: float, count: int) -> None:
    """``count`` frames whose mid-exposure and transmit stamps are this far ahead of now."""
    now = time.time()
    for k in range(count):
        frame = Frame(
            10_000_000 + k,
            (motive_body(server.config.body_id, 0.5, 0.2, 0.3, True),),
            now - server.start_s + mid_ahead_s,
            server.ticks(now + mid_ahead_s),
            0,
            server.ticks(now + transmit_ahead_s),
            0,
        )
        packet = encode_frame(frame, server.config.version)
        for client in list(server.clients):
            server._data.sendto(packet, client)


def test_forged_frames_hold_neither_the_driver_nor_the_filter(receiver: Receiver, tmp_path: Path) -> None:
    server = NatNetServer(Endpoint("127.0.0.1", 0), NatNetServerConfig())
    server.start()
    feeder = Feeder(server)
    output, ready = tmp_path / "loc.rrd", tmp_path / "port"
    process = start_rollo(
        ["localize", "--listen", "127.0.0.1:0", "--robot", f"127.0.0.1:{receiver.port}", "--em", "1",
         "--mocap", f"natnet://127.0.0.1:{server.endpoint.port}", "--ready-file", str(ready), "-o", str(output)],
        cwd=tmp_path,
    )  # fmt: skip
    try:
        port = int(_wait_for_file(ready, 30.0).rsplit(":", 1)[1])
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(DRIVE, ("127.0.0.1", port))
            assert receiver.wait_for(DRIVE, timeout_s=5.0) is not None
            # a mid-exposure 1e6 s ahead of a right transmit stamp, then ten frames that agree with
            # each other a day ahead (a re-sync), then a mid-exposure 1e9 s ahead
            forged_at = time.monotonic()
            forge(server, 1e6, 0.001, 1)
            forge(server, 86_400.0, 86_400.0, 10)
            forge(server, 1e9, 0.001, 3)
            for k in range(10):  # driving on for a second: the driver forwards it at once
                if k:
                    time.sleep(0.1)
                tx.sendto(DRIVE, ("127.0.0.1", port))
            last_command = time.monotonic()
        receiver.collect(count=10_000, timeout_s=2.0)
        after = [a for a in receiver.arrivals if a.t_s >= forged_at]
        sent_after = sum(1 for a in after if a.t_s < last_command and a.data == DRIVE)
        print(f"forged frames: {sent_after} datagrams at the robot in the second after them")
        assert sent_after >= 8
        burst = burst_start(after, last_command)
        delay = after[burst].t_s - last_command
        print(f"forged frames: watchdog's stop burst {delay:.3f} s after the last command")
        assert 0.95 <= delay <= 1.4
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=20)
    finally:
        feeder.close()
        server.close()
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=20)
    assert process.returncode == 130, err
    assert "internal error" not in err and "Traceback" not in err, err
    assert "mocap: frame" in err and "rejected" in err  # said, counted
    recording = read_recording(output)
    rows = recording.estimate_rows()
    t_est, estimate = rows.t_s, rows.pose
    epoch_now = time.time()
    assert np.all(np.abs(t_est - epoch_now) < 120)  # every estimate on the host's clock, none a day off
    assert np.all(np.abs(estimate[:, :2] - [0.5, 0.2]) < 0.01)
    # the filter went on after the forged frames: estimates in the last second of the run
    t_mocap = recording.times_s(paths.MOCAP_POSE)
    assert len(t_mocap) and np.all(np.abs(t_mocap - epoch_now) < 120)
    assert t_est.max() > t_mocap.max() - 0.5

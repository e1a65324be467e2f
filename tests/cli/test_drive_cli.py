"""``rollo drive``: commands from other programs, the emergency watchdog on the wire."""

from __future__ import annotations

import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from rollo.record import paths
from rollo.record.reader import read_recording
from tests.cli.test_sim_cli import wait_for_line
from tests.cli.test_teleop_pty import PtyTeleop
from tests.conftest import LISTEN_ANY, Arrival, Receiver, port_in, start_rollo

pytestmark = pytest.mark.wallclock

STOP = bytes.fromhex("7B 50 10")
FWD = bytes.fromhex("7C 56 25")
TICK_S = 0.1
#: Scheduling slack a loaded 2-core machine needs on top of the driver's own timing (s).
SLACK_S = 0.1


def burst_start(arrivals: list[Arrival], after_s: float) -> int:
    """Index of the first of 10 stop datagrams in a row arriving after ``after_s``."""
    for i in range(len(arrivals) - 9):
        if arrivals[i].t_s >= after_s and all(a.data == STOP for a in arrivals[i : i + 10]):
            return i
    raise AssertionError("no stop burst")


def send_commands(port: int, text: str, *, count: int, every_s: float) -> float:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for _ in range(count):
            last = time.monotonic()
            tx.sendto(text.encode(), ("127.0.0.1", port))
            time.sleep(every_s)
    return last


def start_drive(receiver: Receiver, tmp_path: Path, *extra: str) -> tuple[subprocess.Popen[str], int]:
    """``rollo drive`` to the receiver, once its ready line is out: (process, command port)."""
    process = start_rollo(
        [
            "drive",
            "--listen",
            LISTEN_ANY,
            "--robot",
            f"127.0.0.1:{receiver.port}",
            "-o",
            str(tmp_path / "drive.rrd"),
            *extra,
        ]
    )
    port = port_in(wait_for_line(process.stderr, "rollo drive: commands on udp", 30.0))
    return process, port


def test_watchdog_burst_then_resume_then_sigterm(receiver: Receiver, tmp_path: Path) -> None:
    em = 0.5
    process, port = start_drive(receiver, tmp_path, "--em", str(em))
    try:
        last = send_commands(port, "0.3 0", count=6, every_s=0.05)
        receiver.collect(count=10_000, timeout_s=em + 0.5)
        arrivals = list(receiver.arrivals)
        i = burst_start(arrivals, last)
        delay = arrivals[i].t_s - last
        assert em - 0.005 <= delay <= em + TICK_S + SLACK_S, delay
        assert arrivals[i + 9].t_s - arrivals[i].t_s < SLACK_S / 2  # a burst, not a trickle (0.9 s at the tick)
        assert FWD in [a.data for a in arrivals[:i]]
        # a new command after the soft emergency resumes driving, at once
        resumed_at = send_commands(port, '{"linear": 0.3, "angular": 0}', count=1, every_s=0.0)
        for _ in range(20):  # at most 1 s for the resumed command to arrive
            if any(a.t_s >= resumed_at and a.data == FWD for a in receiver.arrivals):
                break
            receiver.collect(count=len(receiver.arrivals) + 1, timeout_s=0.05)
        first = next(a for a in receiver.arrivals if a.t_s >= resumed_at and a.data == FWD)
        assert first.t_s - resumed_at < SLACK_S / 2  # at once, not at the next tick
        # garbage is rejected with a reason; SIGTERM well inside --em of the resume (no second
        # emergency on a loaded machine)
        send_commands(port, "fast", count=1, every_s=0.0)
        rejected = wait_for_line(process.stderr, "rejected command from 127.0.0.1", 20.0)  # told: read
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=20)
        err = rejected + err
        receiver.collect(count=10_000, timeout_s=0.3)
    finally:
        process.kill()
    assert process.returncode == 130
    assert "rejected command from 127.0.0.1" in err and 'expected "V W"' in err
    assert [a.data for a in receiver.arrivals][-10:] == [STOP] * 10
    recording = read_recording(tmp_path / "drive.rrd")
    assert recording.rows(paths.DATAGRAM) == len(receiver.arrivals)
    assert recording.scalars(paths.EMERGENCY).tolist() == [1.0, 0.0]
    texts = [row[0] for row in recording.column(paths.EVENTS, "text")]
    assert any(t.startswith("emergency stop: no command for 0.5") for t in texts)
    assert any("rejected command" in t for t in texts)
    assert recording.rows(paths.COMMAND) == 7


def test_negative_em_exits_non_zero_after_the_burst(receiver: Receiver, tmp_path: Path) -> None:
    process, port = start_drive(receiver, tmp_path, "--em", "-1")
    try:
        last = send_commands(port, "0.3 0", count=3, every_s=0.05)
        _, err = process.communicate(timeout=20)
        receiver.collect(count=10_000, timeout_s=0.3)
    finally:
        process.kill()
    assert process.returncode == 1
    arrivals = receiver.arrivals
    i = burst_start(arrivals, last)
    assert 0.995 <= arrivals[i].t_s - last <= 1.0 + TICK_S + SLACK_S
    assert len(arrivals) == i + 10  # nothing after the burst: it exited
    assert err.strip().splitlines()[-1].startswith("rollo drive: error: emergency stop: no command for 1.0")


def test_teleop_through_a_running_driver(receiver: Receiver, tmp_path: Path) -> None:
    process, port = start_drive(receiver, tmp_path, "--em", "1")
    teleop = PtyTeleop(["--driver", f"127.0.0.1:{port}", "-o", str(tmp_path / "teleop.rrd")])
    try:
        receiver.collect(count=10_000, timeout_s=1.0)  # arrival times are taken while collecting
        for key in "www":
            t = teleop.type(key)
            receiver.collect(count=10_000, timeout_s=0.3)
        quit_at = teleop.type("\x03")
        teleop.process.wait(timeout=20)
        receiver.collect(count=10_000, timeout_s=0.3)
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=20)
    finally:
        teleop.close()
        process.kill()
    changes: list[bytes] = []
    for arrival in receiver.arrivals:
        if not changes or changes[-1] != arrival.data:
            changes.append(arrival.data)
    assert [c.hex(" ").upper() for c in changes] == ["7B 50 10", "7C 50 10", "7C 55 11", "7C 56 25", "7B 50 10"]
    # teleop quitting sent "stop" to the driver at once: no emergency needed
    stop_at = next(a.t_s for a in receiver.arrivals if a.t_s > t and a.data == STOP)
    assert stop_at - quit_at < 0.05
    recording = read_recording(tmp_path / "teleop.rrd")
    assert recording.application_id == paths.APP_TELEOP
    assert [row[0] for row in recording.column(paths.KEY, "key")] == ["w", "w", "w"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--em", "0"], "--em must be a non-zero"),
        (["--rate", "0"], "--rate must be in (0, 100] Hz, got 0"),
        (["--listen", "192.168.0.5:9000"], "listens on loopback only"),
    ],
)
def test_drive_bad_input(args: list[str], message: str, tmp_path: Path) -> None:
    from tests.conftest import run_rollo

    result = run_rollo(["drive", "-o", str(tmp_path / "d.rrd"), *args])
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr

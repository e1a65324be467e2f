"""The driver's tick, its watchdog and the stop burst never wait on output (issue 23, item 1):
stderr a pipe nobody reads, a terminal whose output is stopped (``tcflow``, as Ctrl-S does), and
Ctrl-S itself in teleop (a key: stop, not a stop of the terminal)."""

from __future__ import annotations

import array
import fcntl
import os
import signal
import socket
import subprocess
import termios
import time
from pathlib import Path

import pytest

from tests.cli.test_drive_cli import burst_start
from tests.cli.test_teleop_pty import PtyTeleop
from tests.conftest import Receiver, rollo_command

pytestmark = pytest.mark.wallclock

STOP = bytes.fromhex("7B 50 10")
AT_03 = bytes.fromhex("7C 56 25")  # "0.3 0"
AT_04 = bytes.fromhex("7C 57 13")  # "0.4 0", teleop's i
#: A process whose output is blocked still ends this soon after SIGTERM (s): its queued lines
#: get a second (rollo.io.console.EXIT_DRAIN_S), then it goes. Wall-clock bound, with slack.
EXIT_BOUND_S = 4.0


def _pipe_bytes(fd: int) -> int:
    """Bytes waiting in a pipe (FIONREAD on its read end)."""
    count = array.array("i", [0])
    fcntl.ioctl(fd, termios.FIONREAD, count)
    return count[0]


def _wait_for_file(path: Path, timeout_s: float) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists():
            return path.read_text()
        time.sleep(0.02)
    raise AssertionError(f"no {path} within {timeout_s} s")


def test_drive_ticks_and_stops_while_nobody_reads_its_stderr(receiver: Receiver, tmp_path: Path) -> None:
    ready = tmp_path / "port"
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    process = subprocess.Popen(
        rollo_command(
            "drive", "--listen", "127.0.0.1:0", "--robot", f"127.0.0.1:{receiver.port}", "--em", "1",
            "--ready-file", str(ready), "-o", str(tmp_path / "drive.rrd"),
        ),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,  # never read until the process is gone
        cwd=tmp_path,
        env=env,
    )  # fmt: skip
    assert process.stderr is not None
    try:
        port = int(_wait_for_file(ready, 30.0).rsplit(":", 1)[1])
        # every change of command is a line on stderr: alternate until the pipe is full (it holds
        # 16 pages; it no longer grows while more lines come)
        full = False
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            held = -1
            for k in range(40_000):  # bounded: a 64 KiB pipe fills after ~1,500 lines
                tx.sendto(b"0.3 0" if k % 2 else b"0.4 0", ("127.0.0.1", port))
                if k % 400 == 399:
                    time.sleep(0.05)
                    now_held = _pipe_bytes(process.stderr.fileno())
                    if now_held >= 32_768 and now_held == held:
                        full = True
                        break
                    held = now_held
            assert full, f"stderr's pipe did not fill ({held} bytes)"
            for _ in range(3):
                tx.sendto(b"0.3 0", ("127.0.0.1", port))  # the last command: driving at 0.3
            last_command = time.monotonic()
        receiver.collect(count=10_000, timeout_s=2.5)
        arrivals = [a for a in receiver.arrivals if a.t_s >= last_command]
        # the tick goes on at 10 Hz with the last command, then the watchdog's burst at 1 s
        ticks = [a for a in arrivals if a.t_s < last_command + 0.9 and a.data == AT_03]
        print(f"stderr unread: {len(ticks)} ticks in the 0.9 s after the last command")
        assert len(ticks) >= 6, [a.data.hex(" ") for a in arrivals[:20]]
        burst = burst_start(arrivals, last_command)
        delay = arrivals[burst].t_s - last_command
        print(f"stderr unread: watchdog's stop burst {delay:.3f} s after the last command")
        assert 0.95 <= delay <= 1.4, delay
        # SIGTERM: the stop burst again, and the process goes though its stderr is still full
        signalled = time.monotonic()
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=EXIT_BOUND_S + 5)
        took = time.monotonic() - signalled
        print(f"stderr unread: gone {took:.3f} s after SIGTERM")
        assert took < EXIT_BOUND_S
        assert process.returncode == 130
        receiver.collect(count=10_000, timeout_s=0.3)
        burst_start(receiver.arrivals, signalled)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)
        process.stderr.close()


def _moving_ticks(receiver: Receiver, datagram: bytes, after_s: float, span_s: float) -> int:
    receiver.collect(count=10_000, timeout_s=span_s)
    return sum(1 for a in receiver.arrivals if after_s <= a.t_s < after_s + span_s and a.data == datagram)


def test_teleop_drives_stops_and_ends_while_its_terminal_is_stopped(receiver: Receiver, tmp_path: Path) -> None:
    teleop = PtyTeleop(["--robot", f"127.0.0.1:{receiver.port}", "-o", str(tmp_path / "t.rrd")])
    try:
        receiver.collect(count=2, timeout_s=30.0)  # started: the driver ticks stop
        # Ctrl-S is a key here (teleop clears IXON): any other key stops the robot
        teleop.type("i")
        assert receiver.wait_for(AT_04, timeout_s=5.0) is not None
        pressed = teleop.type("\x13")
        assert receiver.wait_for(STOP, timeout_s=1.0, after_s=pressed) is not None
        assert _moving_ticks(receiver, STOP, pressed + 0.2, 0.5) >= 3  # and stop stays, its output flows
        # the terminal's output stopped (what Ctrl-S does with IXON on): teleop redraws its status
        # line at every tick, so its writes block within a second
        termios.tcflow(teleop.slave, termios.TCOOFF)
        stopped = time.monotonic()
        receiver.collect(count=10_000, timeout_s=1.0)
        pressed = teleop.type("i")
        assert receiver.wait_for(AT_04, timeout_s=1.0, after_s=pressed) is not None
        ticks = _moving_ticks(receiver, AT_04, pressed, 2.0)
        print(f"terminal stopped: {ticks} ticks in 2 s, {pressed - stopped:.1f} s after its output stopped")
        assert ticks >= 15  # 10 Hz
        pressed = teleop.type("k")  # speed 0, turn 0: stop
        arrival = receiver.wait_for(STOP, timeout_s=1.0, after_s=pressed)
        assert arrival is not None and arrival.t_s - pressed < 0.1
        pressed = teleop.type("i")
        assert receiver.wait_for(AT_04, timeout_s=1.0, after_s=pressed) is not None
        signalled = time.monotonic()
        teleop.process.send_signal(signal.SIGTERM)
        teleop.process.wait(timeout=EXIT_BOUND_S + 5)
        took = time.monotonic() - signalled
        print(f"terminal stopped: gone {took:.3f} s after SIGTERM")
        assert took < EXIT_BOUND_S
        assert teleop.process.returncode == 130
        receiver.collect(count=10_000, timeout_s=0.3)
        burst_start(receiver.arrivals, signalled)
    finally:
        termios.tcflow(teleop.slave, termios.TCOON)
        teleop.close()

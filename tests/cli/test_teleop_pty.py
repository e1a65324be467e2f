"""``rollo teleop`` end to end through a pseudo-terminal and under tmux, against a loopback receiver."""

from __future__ import annotations

import fcntl
import itertools
import os
import shutil
import signal
import subprocess
import termios
import threading
import time
from pathlib import Path

import pytest

from rollo.record import paths
from rollo.record.reader import read_recording
from tests.conftest import Arrival, Receiver, rollo_command

pytestmark = pytest.mark.wallclock

STOP = bytes.fromhex("7B 50 10")
KEYS = [  # key, datagram it must produce (None: no change on the wire)
    ("w", "7C 50 10"),
    ("w", "7C 55 11"),
    ("w", "7C 56 25"),  # three w from rest
    ("a", "7C 56 13"),
    ("k", "7B 50 10"),
    ("*", None),  # stop again: nothing new, ticks keep sending stop
    ("\x1b[A", "7C 50 10"),  # the up arrow is one key (w), not three stops
]
GAP_S = 0.45


class PtyTeleop:
    """rollo teleop with a pseudo-terminal as its controlling terminal; output drained."""

    def __init__(self, args: list[str]) -> None:
        self.master, self.slave = os.openpty()
        self.saved = termios.tcgetattr(self.slave)
        env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
        self.process = subprocess.Popen(
            rollo_command("teleop", *args),
            stdin=self.slave,
            stdout=self.slave,
            stderr=self.slave,
            start_new_session=True,
            preexec_fn=lambda: fcntl.ioctl(0, termios.TIOCSCTTY, 0),  # noqa: PLW1509 - a test harness
            env=env,
        )
        self.output = bytearray()
        self._reader = threading.Thread(target=self._drain, daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        while True:
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            if not data:
                return
            self.output += data

    def type(self, keys: str) -> float:
        t = time.monotonic()
        os.write(self.master, keys.encode())
        return t

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=10)
        os.close(self.master)
        os.close(self.slave)


def _first_after(arrivals: list[Arrival], t: float, data: bytes) -> Arrival:
    return next(a for a in arrivals if a.t_s >= t and a.data == data)


def test_keys_to_datagrams_through_a_pty(receiver: Receiver, tmp_path: Path) -> None:
    output = tmp_path / "teleop.rrd"
    teleop = PtyTeleop(["--robot", f"127.0.0.1:{receiver.port}", "-o", str(output)])
    try:
        receiver.collect(count=2, timeout_s=30.0)  # started: the driver ticks stop
        assert [a.data for a in receiver.arrivals[:2]] == [STOP, STOP]
        pressed: list[float] = []
        for key, _ in KEYS:
            pressed.append(teleop.type(key))
            receiver.collect(count=10_000, timeout_s=GAP_S)
        quit_at = teleop.type("\x03")
        receiver.collect(count=10_000, timeout_s=1.0)
        teleop.process.wait(timeout=20)
        arrivals = list(receiver.arrivals)
        restored = termios.tcgetattr(teleop.slave)
    finally:
        teleop.close()
    screen = teleop.output.decode(errors="replace")
    assert teleop.process.returncode == 0, screen
    # each key's datagram, within 50 ms of the key (benchmarks/key_latency.py measures it: ~1 ms)
    for (key, expected), t_key in zip(KEYS, pressed, strict=True):
        if expected is None:
            continue
        arrival = _first_after(arrivals, t_key, bytes.fromhex(expected))
        assert arrival.t_s - t_key < 0.050, (key, arrival.t_s - t_key)
    # between keys the driver keeps sending the current datagram at 10 Hz
    w3 = bytes.fromhex("7C 56 25")
    held = [a.t_s for a in arrivals if pressed[2] <= a.t_s < pressed[3] and a.data == w3]
    assert len(held) >= 4
    periods = [b - a for a, b in itertools.pairwise(held[1:])]  # held[0] is the key's own send
    assert all(abs(p - 0.1) < 0.03 for p in periods), periods  # 10 Hz, give or take scheduling
    after_star = [a.data for a in arrivals if pressed[5] <= a.t_s < pressed[6]]
    assert after_star and set(after_star) == {STOP}
    # Ctrl-C: the stop burst, and the terminal as it was
    tail = [a.data for a in arrivals if a.t_s >= quit_at]
    assert tail[-10:] == [STOP] * 10
    assert restored == teleop.saved
    assert "teleop ended (quit)" in screen
    assert "speed +0.3 turn +0.1" in screen  # the status line after w w w a
    # the recording: keys with the speed/turn they gave, commands, datagrams, wheel speeds
    recording = read_recording(output)
    assert [row[0] for row in recording.column(paths.KEY, "key")] == ["w", "w", "w", "a", "k", "*", "up"]
    assert [row[0] for row in recording.column(paths.KEY, "speed")] == [0.1, 0.2, 0.3, 0.3, 0.0, 0.0, 0.1]
    assert recording.rows(paths.DATAGRAM) == len(arrivals)
    assert recording.rows(paths.WHEEL_SPEEDS) >= 25  # one per tick


def test_teleop_refuses_without_a_terminal(tmp_path: Path) -> None:
    result = subprocess.run(
        rollo_command("teleop", "-o", str(tmp_path / "x.rrd")),
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 1
    assert result.stderr.strip() == (
        "rollo teleop: error: rollo teleop needs a terminal on stdin to read keys (not a pipe or a file)"
    )
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux is not installed")
def test_same_scenario_under_tmux(receiver: Receiver, tmp_path: Path) -> None:
    session = f"rollo-test-{os.getpid()}"
    command = " ".join(rollo_command("teleop", "--robot", f"127.0.0.1:{receiver.port}", "-o", str(tmp_path / "t.rrd")))
    tmux = ["tmux", "-L", session]
    subprocess.run(
        [*tmux, "new-session", "-d", "-s", session, "-x", "200", "-y", "20", command], check=True, timeout=20
    )
    try:
        receiver.collect(count=2, timeout_s=30.0)
        for key in ["w", "w", "w", "a", "k", "Up"]:
            subprocess.run([*tmux, "send-keys", "-t", session, key], check=True, timeout=10)
            receiver.collect(count=10_000, timeout_s=0.3)
        screen = subprocess.run(
            [*tmux, "capture-pane", "-p", "-t", session], capture_output=True, text=True, check=True, timeout=10
        ).stdout
        subprocess.run([*tmux, "send-keys", "-t", session, "C-c"], check=True, timeout=10)
        receiver.collect(count=10_000, timeout_s=1.5)
    finally:
        subprocess.run([*tmux, "kill-server"], check=False, timeout=10)
    changes: list[bytes] = []
    for arrival in receiver.arrivals:
        if not changes or changes[-1] != arrival.data:
            changes.append(arrival.data)
    assert [c.hex(" ").upper() for c in changes] == [
        "7B 50 10",
        "7C 50 10",
        "7C 55 11",
        "7C 56 25",
        "7C 56 13",
        "7B 50 10",
        "7C 50 10",
        "7B 50 10",
    ]
    assert [a.data for a in receiver.arrivals][-10:] == [STOP] * 10
    assert "speed +0.1 turn +0.0" in screen


@pytest.mark.parametrize("how", ["SIGTERM", "SIGHUP", "terminal closed"])
def test_every_way_out_stops_and_restores(how: str, receiver: Receiver, tmp_path: Path) -> None:
    output = tmp_path / "out.rrd"
    teleop = PtyTeleop(["--robot", f"127.0.0.1:{receiver.port}", "-o", str(output)])
    try:
        receiver.collect(count=2, timeout_s=30.0)
        teleop.type("i")  # speed 0.4: 7C 57 13, moving
        assert receiver.wait_for(bytes.fromhex("7C 57 13"), timeout_s=10.0) is not None
        moving = len(receiver.arrivals)
        if how == "terminal closed":
            os.close(teleop.master)
            teleop.master = os.open(os.devnull, os.O_RDONLY)  # so close() has something to close
        else:
            teleop.process.send_signal(getattr(signal, how))
        teleop.process.wait(timeout=20)
        receiver.collect(count=moving + 10, timeout_s=2.0)
        # a hung-up terminal has no settings left to restore (tcgetattr fails with EIO)
        restored = teleop.saved if how == "terminal closed" else termios.tcgetattr(teleop.slave)
    finally:
        teleop.close()
    assert [a.data for a in receiver.arrivals][-10:] == [STOP] * 10
    assert bytes.fromhex("7C 57 13") in [a.data for a in receiver.arrivals]
    assert restored == teleop.saved
    # a closed terminal is a hang-up: SIGHUP (130) or end of input (0), whichever comes first
    assert teleop.process.returncode in ((0, 130) if how == "terminal closed" else (130,))
    texts = [row[0] for row in read_recording(output).column(paths.EVENTS, "text")]
    assert any(t.startswith("teleop end") and "stop sent" in t for t in texts)


def test_deadman_ramps_to_stop(receiver: Receiver, tmp_path: Path) -> None:
    teleop = PtyTeleop(["--robot", f"127.0.0.1:{receiver.port}", "--deadman", "0.3", "-o", str(tmp_path / "d.rrd")])
    try:
        receiver.collect(count=2, timeout_s=30.0)
        t_key = teleop.type("www")  # speed 0.3
        receiver.collect(count=10_000, timeout_s=1.2)
        teleop.type("\x03")
        teleop.process.wait(timeout=20)
    finally:
        teleop.close()
    after = [a for a in receiver.arrivals if a.t_s >= t_key]
    changes: list[tuple[float, str]] = []
    for arrival in after:
        if not changes or changes[-1][1] != arrival.data.hex(" ").upper():
            changes.append((arrival.t_s - t_key, arrival.data.hex(" ").upper()))
    # 0.3 → 0.2 → 0.1 → 0, one step per tick once 0.3 s passed without a key
    assert [c[1] for c in changes][:5] == ["7C 50 10", "7C 55 11", "7C 56 25", "7C 55 11", "7C 50 10"]
    assert changes[5][1] == "7B 50 10"
    assert 0.3 <= changes[3][0] <= 0.45
    assert changes[5][0] - changes[3][0] == pytest.approx(0.2, abs=0.03)


def test_teleop_on_the_simulator_records_truth_and_the_live_filter(tmp_path: Path) -> None:
    output = tmp_path / "sim-teleop.rrd"
    teleop = PtyTeleop(["-o", str(output), "--wheel-noise", "0"])
    try:
        deadline = time.monotonic() + 30.0
        while b"rollo teleop" not in teleop.output and time.monotonic() < deadline:
            time.sleep(0.05)
        teleop.type("www")
        time.sleep(2.0)
        teleop.type("\x03")
        teleop.process.wait(timeout=20)
    finally:
        teleop.close()
    assert teleop.process.returncode == 0
    recording = read_recording(output)
    assert recording.rows(paths.TRUTH_POSE) > 120 * 1.5
    estimate = recording.estimate_rows().pose
    assert len(estimate) > 25 * 1.5
    moved = estimate[:, 0]
    assert moved[-1] - moved[0] > 0.1  # 2 s at 19 %: about a quarter metre

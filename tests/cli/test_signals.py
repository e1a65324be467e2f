"""SIGINT and SIGTERM end every command within a second, in every phase of a run, with the stop
burst where a robot is driven, one line on stderr and no traceback (issue 11, item 9)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.cli.test_drive_cli import burst_start
from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import LISTEN_ANY, Receiver, invoke_rollo, port_in, rollo_command, start_rollo

pytestmark = pytest.mark.wallclock

#: From the signal to the process gone (s): the issue's "within a second".
EXIT_S = 1.0
SIGNALS = [signal.SIGINT, signal.SIGTERM]


def end_with(process: subprocess.Popen[str], sig: signal.Signals) -> tuple[float, str]:
    """Send ``sig``; (seconds until the process is gone, its stderr)."""
    sent = time.monotonic()
    process.send_signal(sig)
    _, err = process.communicate(timeout=20)
    return time.monotonic() - sent, err


def assert_clean(err: str, returncode: int) -> None:
    assert returncode == 130, (returncode, err)
    assert "Traceback" not in err, err


def end_driving_with(process: subprocess.Popen[str], sig: signal.Signals, receiver: Receiver, phase: str) -> None:
    """A driving command ends within a second of ``sig``, cleanly, after its stop burst."""
    signalled = time.monotonic()
    took, err = end_with(process, sig)
    receiver.collect(count=10_000, timeout_s=0.3)
    print(f"{sig.name} {phase}: gone after {took:.3f} s")
    assert took < EXIT_S
    assert_clean(err, process.returncode)
    burst_start(receiver.arrivals, signalled)  # raises when no burst of 10 stops came after it


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_while_waiting_for_a_silent_mocap_server(sig: signal.Signals, receiver: Receiver, tmp_path: Path) -> None:
    # the NatNet connect waits up to 3 s for an answer that never comes: the signal ends it
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        process = start_rollo(
            ["localize", "--listen", LISTEN_ANY, "--robot", f"127.0.0.1:{receiver.port}",
             "--mocap", f"natnet://127.0.0.1:{silent.getsockname()[1]}", "-o", str(tmp_path / "run.rrd")]
        )  # fmt: skip
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline:  # the connect request is the sign it is in that phase
            silent.settimeout(0.5)
            try:
                silent.recv(64)
                break
            except TimeoutError:
                continue
        took, err = end_with(process, sig)
    print(f"{sig.name} during the NatNet connect: gone after {took:.3f} s")
    assert took < EXIT_S
    assert_clean(err, process.returncode)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing was recorded: nothing left


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_while_driving(sig: signal.Signals, receiver: Receiver, tmp_path: Path) -> None:
    process = start_rollo(
        ["drive", "--listen", LISTEN_ANY, "--robot", f"127.0.0.1:{receiver.port}", "-o", str(tmp_path / "run.rrd")]
    )
    port = port_in(wait_for_line(process.stderr, "rollo drive: commands on udp", 30.0))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        tx.sendto(b"0.3 0", ("127.0.0.1", port))
    assert receiver.wait_for(bytes.fromhex("7C 56 25"), timeout_s=2.0) is not None
    end_driving_with(process, sig, receiver, "while driving")


@pytest.mark.parametrize("sig", SIGNALS, ids=lambda s: s.name)
def test_during_a_realtime_square(sig: signal.Signals, receiver: Receiver, tmp_path: Path) -> None:
    process = start_rollo(
        ["square", "--robot", f"127.0.0.1:{receiver.port}", "--forward-time", "5", "-o", str(tmp_path / "run.rrd")]
    )
    assert receiver.wait_for(bytes.fromhex("7C 55 11"), timeout_s=30.0) is not None  # the first leg
    end_driving_with(process, sig, receiver, "during a square")


@pytest.mark.parametrize("delay_s", [0.3, 0.6, 0.9, 1.2, 1.5, 1.8])
def test_during_start_up(delay_s: float, tmp_path: Path) -> None:
    # imports, the recorder, the simulator and its NatNet stand-in coming up: wherever the signal
    # lands (inside Rerun's own error handling too) the run ends at once
    process = start_rollo(
        ["square", "--realtime", "--forward-time", "1", "--turn-time", "1", "-o", str(tmp_path / "x.rrd")]
    )
    time.sleep(delay_s)
    took, err = end_with(process, signal.SIGTERM)
    print(f"SIGTERM {delay_s:.1f} s after the start: gone after {took:.3f} s, exit {process.returncode}")
    assert took < EXIT_S, err
    # -15: it came before rollo had set up its handler (nothing was open yet)
    assert process.returncode in (130, -signal.SIGTERM), (process.returncode, err)
    assert "Traceback" not in err and "RerunWarning" not in err, err


def test_a_ctrl_c_ends_calibrate_and_its_workers_with_one_line(tmp_path: Path) -> None:
    """A terminal's Ctrl-C goes to every process of the command: calibrate's workers leave it to
    calibrate, which stops them at once (not after their running share of the grid), says so on
    one line (no worker's traceback) and leaves none behind. Four copies of a square run pooled:
    a share of the grid takes the worker more than a second."""
    run = tmp_path / "square.rrd"
    assert invoke_rollo(["square", "-o", str(run)]).returncode == 0
    runs = [run]
    for k in range(3):
        runs.append(tmp_path / f"copy{k}.rrd")
        runs[-1].write_bytes(run.read_bytes())
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    for moment in ("starting", "loading", "on the grid"):
        process = subprocess.Popen(
            rollo_command("calibrate", *map(str, runs), "-o", str(tmp_path / "p.toml"), "--overwrite", "--jobs", "2"),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
            start_new_session=True,  # its own process group, as a terminal's foreground job
        )
        seen = ""
        # the status line off a terminal says when the reading and the grid start: waited for,
        # not slept on (a loaded machine reads slower, an idle one may be past it)
        if moment == "on the grid":
            seen = wait_for_line(process.stderr, r"tuning the noise .* \| 0 done", 60.0)
            time.sleep(0.3)
        elif moment == "loading":
            seen = wait_for_line(process.stderr, r"reading 4 recordings \| 1 read", 60.0)
        else:
            time.sleep(0.4)
        sent = time.monotonic()
        os.killpg(process.pid, signal.SIGINT)
        _, rest = process.communicate(timeout=30)
        took = time.monotonic() - sent
        err = seen + rest
        lines = [line for line in err.splitlines() if not line.startswith(("tuning the noise", "reading 4"))]
        assert process.returncode == 130, err
        assert lines == ["rollo calibrate: interrupted by SIGINT"], err
        assert took < EXIT_S, f"{moment}: {took:.2f} s, the workers' running tasks waited for"
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            try:
                os.killpg(process.pid, 0)
            except ProcessLookupError:
                break  # the group is empty: no worker left behind
            time.sleep(0.05)
        else:
            pytest.fail("a worker outlived calibrate")


def test_a_signal_python_wrapped_while_making_a_class_is_an_interrupt() -> None:
    # a SIGTERM during start-up that landed in a dataclass's creation ended as "internal error:
    # RuntimeError: Error calling __set_name__ on 'Field' instance 't' in '_Rows'"
    from rollo.cli.main import _wrapped_interrupt

    class Landing:
        def __set_name__(self, owner: type, name: str) -> None:
            raise KeyboardInterrupt

    with pytest.raises(RuntimeError) as raised:
        type("Made", (), {"t": Landing()})
    assert isinstance(_wrapped_interrupt(raised.value), KeyboardInterrupt)
    assert _wrapped_interrupt(RuntimeError("a real one")) is None


_DROPPED = """
import os, signal, sys
import rollo.run.check as checking
from rollo.cli.main import main

class Dropped:
    def __del__(self) -> None:
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(100_000):  # the handler runs here, in __del__: Python drops its Interrupted
            pass

read = checking.check_recording

def check_recording(*args, **kwargs):
    Dropped()
    print("dropped", file=sys.stderr, flush=True)
    return read(*args, **kwargs)

checking.check_recording = check_recording
sys.argv = ["rollo", *sys.argv[1:]]
main()
"""


def test_a_signal_python_dropped_in_a_del_still_ends_the_command_as_interrupted(tmp_path: Path) -> None:
    """A Ctrl-C that lands while Python runs a __del__ (a file object's, an arrow buffer's) raises
    where Python drops the exception: it is latched, and a command that then returns exits 130,
    not 0 (a calibrate under load once ran its whole grid after Ctrl-C and exited 0)."""
    from tests.test_check import write_run

    run = write_run(tmp_path / "run.rrd")
    done = subprocess.run(
        [sys.executable, "-c", _DROPPED, "check", str(run)], capture_output=True, text=True, timeout=60, check=False
    )
    assert done.stderr.splitlines() == ["dropped", "rollo check: interrupted by SIGINT"], done.stderr
    assert done.returncode == 130


def test_a_latched_signal_ends_a_long_command_at_its_next_step(monkeypatch: pytest.MonkeyPatch) -> None:
    from rollo.cli.common import StatusLine
    from rollo.errors import Interrupted
    from rollo.robot import safety

    status = StatusLine()
    status("reading 4 recordings | 1 read")  # nothing latched: a line
    monkeypatch.setattr(safety, "_early_signals", ["SIGINT"])
    with pytest.raises(Interrupted, match="SIGINT"):
        status("reading 4 recordings | 2 read")

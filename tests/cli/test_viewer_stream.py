"""A live run's viewer may lose data, never hold the run or its exit (issue 23, item 3): a peer that
accepts the connection and never answers, and a real Rerun gRPC server (``rerun --save``, in a
private network namespace: nothing it does can leave the machine) that gets what the file gets."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.run.check import check_recording, passed, report_text
from tests.cli.test_drive_cli import burst_start
from tests.conftest import ROOT, Receiver, marked_env, processes_marked, rollo_command

#: The run's end with a viewer that never answers: its process is killed after
#: rollo.run.viewer_relay.EXIT_WAIT_S (2 s). Wall-clock bound, with a loaded machine's slack.
EXIT_BOUND_S = 5.0


class SilentViewer:
    """A TCP port on 127.0.0.1 that accepts every connection and never reads or writes."""

    def __init__(self) -> None:
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(50)
        self.url = f"rerun+http://127.0.0.1:{self.sock.getsockname()[1]}/proxy"
        self.accepted: list[socket.socket] = []
        self._thread = threading.Thread(target=self._accept, daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        for _ in range(100):  # bounded
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.accepted.append(conn)

    def close(self) -> None:
        for conn in self.accepted:
            conn.close()
        self.sock.close()


@pytest.fixture
def silent_viewer() -> Iterator[SilentViewer]:
    viewer = SilentViewer()
    yield viewer
    viewer.close()


@pytest.mark.wallclock
def test_a_silent_viewer_holds_neither_the_square_nor_its_exit(silent_viewer: SilentViewer, tmp_path: Path) -> None:
    output = tmp_path / "sq.rrd"
    env, mark = marked_env()
    started = time.monotonic()
    done = subprocess.run(
        rollo_command("square", "--order", "1", "-o", str(output), "--connect", silent_viewer.url),
        capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env, check=False,
    )  # fmt: skip
    took = time.monotonic() - started
    print(f"silent viewer: the square (virtual clock) ended in {took:.2f} s, exit {done.returncode}")
    assert done.returncode == 0, done.stderr
    assert silent_viewer.accepted  # it did connect
    _, checks = check_recording(output)
    assert passed(checks), report_text(output, "square", checks)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sq.rbl", "sq.rrd"]  # no partial file
    assert processes_marked(mark) == []  # the viewer's process did not outlive the run


@pytest.mark.wallclock
def test_sigterm_ends_a_realtime_square_at_once_with_a_silent_viewer(
    silent_viewer: SilentViewer, receiver: Receiver, tmp_path: Path
) -> None:
    output = tmp_path / "rt.rrd"
    env, mark = marked_env()
    process = subprocess.Popen(
        rollo_command("square", "--robot", f"127.0.0.1:{receiver.port}", "--forward-time", "5", "-o", str(output),
                      "--connect", silent_viewer.url),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env,
    )  # fmt: skip
    try:
        assert receiver.wait_for(bytes.fromhex("7C 55 11"), timeout_s=30.0) is not None  # the first leg
        signalled = time.monotonic()
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=60)
        took = time.monotonic() - signalled
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=20)
    print(f"silent viewer: gone {took:.2f} s after SIGTERM")
    assert took < EXIT_BOUND_S
    assert process.returncode == 130, err
    receiver.collect(count=10_000, timeout_s=0.3)
    burst_start(receiver.arrivals, signalled)
    assert read_recording(output).rows(paths.DATAGRAM) >= 1 + 10  # what was sent, and the stop burst
    assert processes_marked(mark) == []


_VIEWER_SCRIPT = """
import json, os, subprocess, sys, time
rerun, save, output, port = sys.argv[1:5]
server = subprocess.Popen([rerun, "--save", save, "--bind", "127.0.0.1", "--port", port],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
deadline = time.monotonic() + 30
while time.monotonic() < deadline:
    line = server.stderr.readline()
    if "Listening for gRPC connections" in line or not line:
        break
done = subprocess.run([sys.executable, "-m", "rollo", "square", "--order", "1", "-o", output,
                       "--connect", f"rerun+http://127.0.0.1:{port}/proxy"], capture_output=True, text=True,
                      timeout=120)
from rollo.errors import RecordingError
from rollo.record import paths
from rollo.record.reader import read_recording

from pathlib import Path

COMPARED = [paths.TRUTH_POSE, paths.MOCAP_POSE, paths.ESTIMATE_POSE, paths.DATAGRAM, paths.EVENTS]

def rows(path):
    try:
        recording = read_recording(Path(path), COMPARED) if os.path.exists(path) else None
    except RecordingError:
        return None
    return None if recording is None else [recording.rows(entity) for entity in COMPARED]

# the server writes what it gets as it gets it: wait until it holds the file's last stream
deadline = time.monotonic() + 60
wanted = rows(output) if done.returncode == 0 else None
while wanted is not None and time.monotonic() < deadline and rows(save) != wanted:
    time.sleep(0.05)
server.send_signal(2)
try:
    server.wait(timeout=30)
except subprocess.TimeoutExpired:  # a loaded machine: Rerun's own shutdown may not come; what it got is written
    server.kill()
    server.wait(timeout=30)
print(json.dumps({"returncode": done.returncode, "stderr": done.stderr[-2000:]}))
"""


@pytest.mark.slow
def test_a_real_viewer_gets_what_the_file_gets(tmp_path: Path) -> None:
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if rerun is None:
        pytest.skip("the rerun binary (rerun-sdk's) is not on the PATH")
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.skip("needs unshare and ip (util-linux, iproute2) to make a private network namespace")
    trial = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True, check=False)
    if trial.returncode:
        pytest.skip(f"cannot make a private network namespace here: {trial.stderr.strip() or 'unshare -n failed'}")
    saved, output = tmp_path / "viewer.rrd", tmp_path / "run.rrd"
    script = tmp_path / "viewer_run.py"
    script.write_text(_VIEWER_SCRIPT)
    # the server's own files (settings, analytics) in the test's folder, its packets on a private lo
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env |= {"HOME": str(tmp_path), "XDG_CONFIG_HOME": str(tmp_path / "config"), "XDG_DATA_HOME": str(tmp_path / "data"),
            "PYTHONPATH": str(ROOT)}  # fmt: skip
    done = subprocess.run(
        ["unshare", "-n", "sh", "-c", 'ip link set lo up && exec "$@"', "sh",
         sys.executable, str(script), rerun, str(saved), str(output), "9876"],
        capture_output=True, text=True, timeout=240, cwd=tmp_path, env=env, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert '"returncode": 0' in done.stdout, done.stdout
    ours, theirs = read_recording(output), read_recording(saved)
    assert theirs.application_id == ours.application_id == paths.APP_SQUARE
    assert theirs.recording_id == ours.recording_id  # one recording, in the file and in the viewer
    for entity in (paths.TRUTH_POSE, paths.MOCAP_POSE, paths.ESTIMATE_POSE, paths.DATAGRAM, paths.EVENTS):
        assert theirs.rows(entity) == ours.rows(entity) > 0, entity
    # the suite's CI=1 (tests/conftest.py) keeps the Rerun binary's analytics off: it wrote nothing
    assert not [
        p for p in (tmp_path / "config", tmp_path / "data", tmp_path / ".config", tmp_path / ".local") if p.exists()
    ]


class _CallLog:
    """A stand-in for the viewer's relay: the calls a live recorder hands it."""

    def __init__(self) -> None:
        self.names: list[str] = []

    def call(self, name: str, args: tuple[object, ...], kwargs: dict[str, object]) -> None:
        self.names.append(name)

    def close(self, final_blueprint: object) -> None:
        pass


def test_the_viewer_is_handed_each_mocap_pose_once(tmp_path: Path) -> None:
    """NatNet poses reach the viewer as one call: the file's mocap, not drawn twice."""
    import numpy as np

    from rollo.record.sink import RecordingSink
    from rollo.run.recording import Recorder

    relay = _CallLog()
    recorder = Recorder(RecordingSink(tmp_path / "m.rrd", "rollo_localize", None), 0.0, live=True, relay=relay)  # type: ignore[arg-type]
    recorder.mocap(Trajectory(np.array([0.1, 0.2]), np.zeros((2, 3))), np.array([True, True]))
    recorder.close()
    assert relay.names == ["mocap"]
    assert read_recording(tmp_path / "m.rrd").rows(paths.MOCAP_POSE) == 2

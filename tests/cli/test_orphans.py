"""No orphans (issue 23, items 6 and 7): a command killed with SIGKILL takes its workers with it
(a worker that outlives it holds its stdout and stderr: a pipe read to its end, as a CI step
reads one, would wait forever), and a batch eval stopped by SIGTERM leaves no partial series.

``ROLLO_KILL_TRIALS`` sets the trials per case (the issue's figure: 20; the suite runs 3)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

from tests.conftest import rollo_command, run_rollo

pytestmark = [pytest.mark.slow, pytest.mark.wallclock]

TRIALS = int(os.environ.get("ROLLO_KILL_TRIALS", "3"))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Four recordings of a short simulated square (calibrate pools them; eval takes each)."""
    folder = tmp_path_factory.mktemp("orphans")
    first = folder / "run0.rrd"
    done = run_rollo(["square", "--order", "1", "--forward-time", "5", "--turn-time", "3", "-o", str(first)])
    assert done.returncode == 0, done.stderr
    copies = [first]
    for k in range(1, 4):
        copies.append(folder / f"run{k}.rrd")
        shutil.copy(first, copies[-1])
    return copies


def _marked(mark: str) -> list[int]:
    """Live processes whose environment carries the mark (the command and whatever it started)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if f"ROLLO_TEST_MARK={mark}".encode() in environ and state != "Z":
            found.append(int(entry.name))
    return found


def _kill_when_working(args: list[str], cwd: Path, delay_s: float) -> tuple[int, int]:
    """Start ``rollo ARGS``; once it has started a worker, wait ``delay_s`` and SIGKILL it.
    Returns (processes it had, processes left 5 s after the kill)."""
    mark = uuid.uuid4().hex
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["ROLLO_TEST_MARK"] = mark
    process = subprocess.Popen(rollo_command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd, env=env)
    try:
        deadline = time.monotonic() + 60.0
        while len(_marked(mark)) < 2 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.02)
        had = len(_marked(mark))
        time.sleep(delay_s)
        process.kill()
        # the pipes end when every process holding them is gone
        process.communicate(timeout=20)
        deadline = time.monotonic() + 5.0
        while _marked(mark) and time.monotonic() < deadline:
            time.sleep(0.05)
        return had, len(_marked(mark))
    finally:
        for pid in _marked(mark):
            os.kill(pid, signal.SIGKILL)


@pytest.mark.parametrize("command", ["calibrate", "eval"])
def test_a_sigkilled_command_leaves_no_worker(command: str, runs: list[Path], tmp_path: Path) -> None:
    left_total = 0
    for k in range(TRIALS):
        if command == "calibrate":
            args = ["calibrate", *map(str, runs), "-o", str(tmp_path / f"p{k}.toml"), "--jobs", "2"]
        else:
            args = ["eval", *map(str, runs), "--jobs", "2", "--no-series"]
        had, left = _kill_when_working(args, tmp_path, 0.1 + 0.3 * (k % 4))
        assert had >= 2  # it had started its worker(s)
        left_total += left
    print(f"{command}: {TRIALS} SIGKILLs, {left_total} processes left behind")
    assert left_total == 0


def test_a_batch_eval_stopped_by_sigterm_leaves_no_partial_series(runs: list[Path], tmp_path: Path) -> None:
    folder = runs[0].parent
    for k in range(8):  # the signal at 8 moments: reading, evaluating, writing the series
        process = subprocess.Popen(
            rollo_command("eval", *map(str, runs), "--jobs", "2", "--overwrite"),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        )  # fmt: skip
        time.sleep(1.0 + 0.3 * k)
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=30)
        assert process.returncode in (0, 1, 130), err
        assert "Traceback" not in err, err
        left = sorted(p.name for p in folder.iterdir() if ".partial-" in p.name)
        assert left == [], (k, left)

"""No orphans (issue 23, item 7): a command killed with SIGKILL takes its workers with it (a
worker that outlives it holds its stdout and stderr: a pipe read to its end, as a CI step reads
one, would wait forever). That a worker stopped at once leaves no partial output is
``tests/test_eval.py``'s.

``ROLLO_KILL_TRIALS`` sets the trials per case (the issue's figure: 20; the suite runs 2)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

from tests.conftest import invoke_rollo, marked_env, processes_marked, rollo_command

pytestmark = pytest.mark.slow

TRIALS = int(os.environ.get("ROLLO_KILL_TRIALS", "2"))


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Four recordings of a short simulated square (calibrate pools them; eval takes each)."""
    folder = tmp_path_factory.mktemp("orphans")
    first = folder / "run0.rrd"
    done = invoke_rollo(["square", "--order", "1", "--forward-time", "5", "--turn-time", "3", "-o", str(first)])
    assert done.returncode == 0, done.stderr
    copies = [first]
    for k in range(1, 4):
        copies.append(folder / f"run{k}.rrd")
        shutil.copy(first, copies[-1])
    return copies


def _kill_when_working(args: list[str], cwd: Path, delay_s: float) -> tuple[int, int]:
    """Start ``rollo ARGS``; once it has started a worker, wait ``delay_s`` and SIGKILL it.
    Returns (processes it had, processes left 5 s after the kill)."""
    env, mark = marked_env()
    process = subprocess.Popen(rollo_command(*args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=cwd, env=env)
    try:
        deadline = time.monotonic() + 60.0
        while len(processes_marked(mark)) < 2 and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.02)
        had = len(processes_marked(mark))
        time.sleep(delay_s)
        process.kill()
        # the pipes end when every process holding them is gone
        process.communicate(timeout=20)
        deadline = time.monotonic() + 5.0
        while processes_marked(mark) and time.monotonic() < deadline:
            time.sleep(0.05)
        return had, len(processes_marked(mark))
    finally:
        for pid in processes_marked(mark):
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

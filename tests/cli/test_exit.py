"""How the ``rollo`` process ends after a command that returned: with the atexit handlers run,
its output whole and its exit code; a thread that is not a daemon is still waited for (Python's
own exit: the ``os._exit`` that skipped the teardown bought 2 % beside ``gc.freeze``, issue 24)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from benchmarks.filter_speed import inputs, write_hour

_MAIN = """
import atexit, sys, threading, time
from rollo.cli.main import main
atexit.register(lambda: print("atexit ran", file=sys.stderr))
if sys.argv[1] == "thread":
    threading.Thread(target=lambda: (time.sleep(0.3), print("thread joined", file=sys.stderr))).start()
sys.argv = ["rollo", *sys.argv[2:]]
main()

"""


def _rollo(tmp_path: Path, how: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", _MAIN, how, *args],
        check=False,
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )


@pytest.mark.slow
def test_a_command_that_returned_ends_with_its_output_and_atexit_handlers(tmp_path: Path) -> None:
    write_hour(tmp_path / "run.rrd", *inputs(400))
    ended = _rollo(tmp_path, "plain", "replay", "run.rrd", "--format", "rrd", "-o", "out.rrd")
    assert ended.returncode == 0, ended.stderr
    assert ended.stdout.splitlines() == [
        "run: 101 rows, timing ordered, q 0.1/0.1/0.1, r 0.1/0.1/0.1, init first; 0 measurements rejected",
        "the filter is mistuned (NIS mean 0.00, 0.0 % inside its 95 % band): fit its noise with"
        " `rollo calibrate out.rrd -o params.toml`, then run with `--params params.toml`",
        "recording: out.rrd",
    ]
    assert ended.stderr == "atexit ran\n"
    assert (tmp_path / "out.rrd").is_file() and (tmp_path / "out.rbl").is_file()
    # a thread that is not a daemon: Python's own exit, which waits for it
    waited = _rollo(tmp_path, "thread", "replay", "run.rrd", "--format", "rrd")
    assert waited.returncode == 0 and waited.stderr.splitlines()[-2:] == ["thread joined", "atexit ran"]
    # an error: the exit code the command gave (Python's own exit)
    failed = _rollo(tmp_path, "plain", "replay", "missing.rrd", "--format", "rrd")
    assert failed.returncode == 2 and failed.stderr.splitlines()[-1] == "atexit ran"

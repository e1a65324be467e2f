"""A command's wall time and its own peak RSS, measured from a small process.

Linux carries a process's peak RSS across ``exec``, and a child spawned by a large process (a
benchmark holding FilterPy's run, say) starts with its parent's peak: ``wait4`` would report the
benchmark's memory, not the command's. So a small helper interpreter forks the command and reports
the peak the command itself reached (its reading child's included, as ``wait4`` counts them).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

_HELPER = """
import os, sys, time
start = time.perf_counter()
pid = os.fork()
if pid == 0:
    os.execvp(sys.argv[1], sys.argv[1:])
_, status, usage = os.wait4(pid, 0)
seconds = time.perf_counter() - start
sys.stderr.write(f"\\n{os.waitstatus_to_exitcode(status)} {usage.ru_maxrss} {seconds!r}\\n")
"""


def measured(command: list[str], cwd: Path | None = None) -> tuple[float, float, int, str]:
    """(wall seconds, peak RSS MB, exit code, stderr) of ``command``, timed by the helper from
    its fork to the command's exit (the helper's own start is not counted)."""
    done = subprocess.run(
        [sys.executable, "-S", "-c", _HELPER, *command],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        check=False,
    )
    stderr, _, last = done.stderr.rstrip("\n").rpartition("\n")
    code, peak_kb, seconds = last.split()
    return float(seconds), int(peak_kb) / 1024, int(code), stderr

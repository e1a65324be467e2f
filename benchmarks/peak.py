"""A command's wall time and its own peak RSS, measured from a small process.

Linux carries a process's peak RSS across ``exec``, and a child spawned by a large process (a
benchmark holding FilterPy's run, say) starts with its parent's peak: ``wait4`` would report the
benchmark's memory, not the command's. So a small helper interpreter forks the command and reports
the peak the command itself reached: that of its largest process (``wait4`` gives the largest
of a process and its waited-for children, not their sum).

What all of a command's processes hold at once (a replay's filter worker and reading children beside
it) is :func:`tree_peak`: their Rss and Pss summed, sampled every few ms from /proc in a run of
its own (the sampling takes CPU, so that run is not timed).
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
    (code, peak_kb, seconds), stderr = _helped(_HELPER, command, cwd)
    return float(seconds), int(peak_kb) / 1024, int(code), stderr


def _helped(helper: str, command: list[str], cwd: Path | None) -> tuple[list[str], str]:
    """``command`` run by the ``helper`` script: the words of the helper's last line, and the
    command's standard error before it."""
    done = subprocess.run(
        [sys.executable, "-S", "-c", helper, *command],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        check=False,
    )
    stderr, _, last = done.stderr.rstrip("\n").rpartition("\n")
    return last.split(), stderr


_SAMPLER = """
import os, sys, time
pid = os.fork()
if pid == 0:
    os.execvp(sys.argv[1], sys.argv[1:])

def tree():
    children = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as stat:
                    parent = int(stat.read().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
            children.setdefault(parent, []).append(int(name))
    found = [pid]
    for p in found:
        found.extend(children.get(p, ()))
    return found

peak_rss = peak_pss = 0
while True:
    done, status = os.waitpid(pid, os.WNOHANG)
    if done:
        break
    rss = pss = 0
    for p in tree():
        try:
            with open(f"/proc/{p}/smaps_rollup") as rollup:
                for line in rollup:
                    if line.startswith("Rss:"):
                        rss += int(line.split()[1])
                    elif line.startswith("Pss:"):
                        pss += int(line.split()[1])
        except OSError:
            pass
    peak_rss, peak_pss = max(peak_rss, rss), max(peak_pss, pss)
    time.sleep(0.003)
sys.stderr.write(f"\\n{os.waitstatus_to_exitcode(status)} {peak_rss} {peak_pss}\\n")
"""


def tree_peak(command: list[str], cwd: Path | None = None) -> tuple[float, float]:
    """(peak Σ Rss MB, peak Σ Pss MB) over ``command``'s process and its descendants at once,
    sampled every ~3 ms (Rss counts pages a forked child shares with its parent in both; Pss
    shares them out). A sampled peak: a spike shorter than a sample can be missed. RuntimeError
    if the command fails."""
    (code, rss_kb, pss_kb), stderr = _helped(_SAMPLER, command, cwd)
    if int(code):
        raise RuntimeError(f"{' '.join(command)} failed ({code}): {stderr}")
    return int(rss_kb) / 1024, int(pss_kb) / 1024

"""The hour-long synthetic replay's recording: its size and the replay's peak memory.

An hour of 100 Hz odometry and 25 Hz mocap (the input of ``benchmarks/filter_speed.py``) is
written as a rollo recording, then ``rollo replay hour.rrd --format rrd -o out.rrd`` runs as a
process. Printed side by side: the input's size, the recording's size, their ratio, and the
replay's peak RSS (``getrusage`` of the child). Target (issue 13): the recording below 40 MB.

``--root DIR`` runs another checkout's rollo on the same input (e.g. a ``git worktree`` of an
older commit), to print the figures before and after a change in one run.

Run: ``python benchmarks/replay_size.py [--hour-s 3600] [--root OTHER_CHECKOUT]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.filter_speed import ODOMETRY_HZ, inputs, write_hour  # noqa: E402

TARGET_MB = 40.0


def replay(root: Path, hour: Path, output: Path) -> tuple[float, float, float]:
    """(seconds, recording MB, peak RSS MB) of one replay by the rollo of ``root``."""
    command = [sys.executable, "-c", "from rollo.cli.main import main; main()", "replay", str(hour)]
    command += ["--format", "rrd", "--mocap-rate", "25", "-o", str(output), "--overwrite"]
    env = {**os.environ, "PYTHONPATH": str(root)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False, env=env, cwd=root)
    seconds = time.perf_counter() - start
    if done.returncode:
        print(done.stderr)
        sys.exit(1)
    peak_kib = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    if peak_kib <= before:
        print(f"note: the peak RSS of {root} is not above an earlier child's ({before / 1024:.0f} MB)")
    return seconds, output.stat().st_size / 1e6, peak_kib / 1024


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hour-s", type=float, default=3600.0)
    parser.add_argument("--root", type=Path, action="append", default=[], help="another checkout to run too")
    args = parser.parse_args()
    odometry, meas = inputs(int(args.hour_s * ODOMETRY_HZ), seed=2)
    with tempfile.TemporaryDirectory() as folder:
        hour = Path(folder) / "hour.rrd"
        write_hour(hour, odometry, meas)
        input_mb = hour.stat().st_size / 1e6
        print(f"input: {args.hour_s:g} s of 100 Hz odometry and 25 Hz mocap, {input_mb:.1f} MB")
        print(f"{'rollo of':<40}{'seconds':>9}{'.rrd MB':>10}{'x input':>9}{'peak RSS MB':>13}")
        # the other checkouts first: a child's peak RSS is the largest so far (getrusage)
        rows = [*args.root, ROOT]
        results = []
        for root in rows:
            seconds, size_mb, rss_mb = replay(root.resolve(), hour, Path(folder) / f"out-{len(results)}.rrd")
            results.append(size_mb)
            name = "this checkout" if root == ROOT else str(root)
            print(f"{name:<40}{seconds:>9.2f}{size_mb:>10.1f}{size_mb / input_mb:>9.1f}{rss_mb:>13.0f}")
    verdict = "met" if results[-1] < TARGET_MB else "NOT met"
    print(f"target: the recording below {TARGET_MB:g} MB: {verdict} ({results[-1]:.1f} MB)")


if __name__ == "__main__":
    main()

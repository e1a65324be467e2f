"""Stress: realtime squares on a loaded machine, each checked with ``rollo check``.

Live recordings must keep time order whatever the threads do (the NatNet thread shows the dead
reckoning while the driver adds odometry). This runs ``--runs`` short realtime squares,
``--parallel`` at a time, beside ``--load`` busy-looping processes, and prints how many pass
``rollo check``. Loopback only; every run is bounded in time.

    python benchmarks/realtime_squares.py --runs 50
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.busy import busy_loops  # noqa: E402

SQUARE = ["square", "--realtime", "--forward-time", "1", "--turn-time", "0.5"]


def one(k: int, folder: Path) -> tuple[int, bool, str]:
    rollo = [sys.executable, "-m", "rollo"]
    output = folder / f"square-{k}.rrd"
    ran = subprocess.run([*rollo, *SQUARE, "-o", str(output)], capture_output=True, text=True, timeout=120, check=False)
    if ran.returncode != 0:
        return k, False, ran.stderr.strip().splitlines()[-1] if ran.stderr.strip() else f"exit {ran.returncode}"
    checked = subprocess.run([*rollo, "check", str(output)], capture_output=True, text=True, timeout=120, check=False)
    failed = [line for line in checked.stdout.splitlines() if line.lstrip().startswith("FAIL")]
    return k, checked.returncode == 0, "; ".join(failed) or checked.stderr.strip()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=50)
    parser.add_argument("--parallel", type=int, default=2)
    parser.add_argument("--load", type=int, default=2, help="busy-looping processes beside the runs")
    args = parser.parse_args()
    started = time.monotonic()
    with (
        busy_loops(args.load, 3600.0),
        tempfile.TemporaryDirectory() as scratch,
        ThreadPoolExecutor(args.parallel) as pool,
    ):
        results = list(pool.map(lambda k: one(k, Path(scratch)), range(args.runs)))
    passed = [r for r in results if r[1]]
    for k, ok, detail in results:
        if not ok:
            print(f"run {k}: {detail}")
    print(
        f"{len(passed)}/{len(results)} realtime squares pass rollo check ({args.parallel} at a time beside"
        f" {args.load} busy processes, {time.monotonic() - started:.0f} s)"
    )
    sys.exit(0 if len(passed) == len(results) else 1)


if __name__ == "__main__":
    main()

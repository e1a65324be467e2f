"""``rollo export`` of one MRCLAM robot's ``--smooth`` replay, as a process, to each bag format.

The run: ``rollo replay MRCLAM_Dataset6 --format mrclam --smooth --vicon-noise 0.02,2
--vicon-outage 60,10 -o run.rrd`` (robot 1: 27 268 filter rows, 49 241 truth rows; the bag holds
about 300 000 messages with the smoothed topic, /tf and the paths). Each export is timed as a process, best of
``--repeats``; ``--python`` times another install's rollo too (an older commit's wheel in a venv
of its own), so before and after print in one run. Issue 28's target: ≤ 2 s.

Run: ``python benchmarks/export_speed.py [--repeats 3] [--python OTHER_VENV/bin/python]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.calibrate_speed import DATASET, timed  # noqa: E402

TARGET_S = 2.0
OUTPUTS = ("run.bag", "run.mcap", "run_folder")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--python", action="append", default=[], help="also time the rollo of this interpreter")
    parser.add_argument("--dataset", type=Path, default=DATASET)
    args = parser.parse_args()
    if not args.dataset.is_dir():
        raise SystemExit(f"MRCLAM Dataset 6 not found at {args.dataset}")
    pythons = [sys.executable, *args.python]
    with tempfile.TemporaryDirectory() as folder:
        run = Path(folder) / "run.rrd"
        timed([sys.executable, "-m", "rollo", "replay", str(args.dataset), "--format", "mrclam", "--smooth",
               "--vicon-noise", "0.02,2", "--vicon-outage", "60,10", "-o", str(run)], Path(folder))  # fmt: skip
        print(f"{'rollo of':<44}" + "".join(f"{name:>12}" for name in OUTPUTS))
        for python in pythons:
            best = []
            for name in OUTPUTS:
                output = Path(folder) / name
                command = [python, "-m", "rollo", "export", str(run), "-o", str(output), "--overwrite"]
                best.append(min(timed(command, Path(folder)) for _ in range(args.repeats)))
            label = "this checkout" if python == sys.executable else python
            print(f"{label[:43]:<44}" + "".join(f"{seconds:>11.2f}s" for seconds in best))
    print(f"target: ≤ {TARGET_S:g} s each; best of {args.repeats}, each export a process")


if __name__ == "__main__":
    main()

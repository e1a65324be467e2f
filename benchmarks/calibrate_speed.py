"""``rollo calibrate`` against ``rollo replay`` of the same MRCLAM data, as processes, side by side.

For each robot: ``rollo replay MRCLAM --format mrclam --robot-id K --mocap-rate 1 --mocap-noise
0.01,1 --vicon-outage 30,10 -o run.rrd`` (read the dataset, filter, write the recording) and then
``rollo calibrate run.rrd -o p.toml`` (read it back, fit the odometry, tune the noise on its grid
of 882 filter runs). The two alternate ``--repeats`` times and the best of each is kept, so both see
the same machine load. Issue 16's target: calibrate ≤ 3× replay (it was about 15×, 20–40 s).

Run: ``python benchmarks/calibrate_speed.py [--robots 1,2,3,4,5] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DATASET = ROOT.parent / "shared" / "datasets" / "MRCLAM" / "MRCLAM_Dataset6"


def timed(command: list[str], cwd: Path | None = None) -> float:
    """Seconds of a command (run in ``cwd``: outside this checkout, ``-m rollo`` of another
    interpreter would import this checkout's source); a failure ends the benchmark."""
    start = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False, cwd=cwd)
    seconds = time.perf_counter() - start
    if done.returncode:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr}")
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="1,2,3,4,5")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--dataset", type=Path, default=DATASET)
    args = parser.parse_args()
    if not args.dataset.is_dir():
        raise SystemExit(f"MRCLAM Dataset 6 not found at {args.dataset}")
    rollo = [sys.executable, "-m", "rollo"]
    print(f"{'robot':>5}  {'replay':>8}  {'calibrate':>9}  {'calibrate / replay':>18}")
    ratios = []
    with tempfile.TemporaryDirectory() as folder:
        for robot in [int(r) for r in args.robots.split(",")]:
            run, params = Path(folder) / f"r{robot}.rrd", Path(folder) / f"p{robot}.toml"
            replay = [*rollo, "replay", str(args.dataset), "--format", "mrclam", "--robot-id", str(robot),
                      "--mocap-rate", "1", "--vicon-noise", "0.01,1", "--vicon-outage", "30,10", "--overwrite",
                      "-o", str(run)]  # fmt: skip
            calibrate = [*rollo, "calibrate", str(run), "-o", str(params), "--overwrite"]
            replay_s, calibrate_s = [], []
            for _ in range(args.repeats):
                replay_s.append(timed(replay))
                calibrate_s.append(timed(calibrate))
            ratio = min(calibrate_s) / min(replay_s)
            ratios.append(ratio)
            print(f"{robot:>5}  {min(replay_s):>7.2f}s  {min(calibrate_s):>8.2f}s  {ratio:>17.2f}×")
    worst = max(ratios)
    print(f"worst calibrate / replay: {worst:.2f}× (target ≤ 3×; best of {args.repeats}, as processes)")


if __name__ == "__main__":
    main()

"""The closed-loop square against the timed square on the built-in simulator, as processes.

``rollo square --order 2 -o t.rrd`` (timed legs) beside ``rollo square --order 2 --turn-angle 90
-o c.rrd`` (closed loop on dead reckoning, legs of what the timed leg drives in the model: the
same square), and both again with a fitted ``--params`` file (calibrated on the timed run). They
alternate ``--repeats`` times and the best of each is kept, so both see the same machine load.
Issue 26's target: the closed loop within 1.5× the timed square's time.

Run: ``python benchmarks/square_speed.py [--order 2] [--repeats 5]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.calibrate_speed import timed  # noqa: E402

TARGET_RATIO = 1.5


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--order", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rollo = [sys.executable, "-m", "rollo"]
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder)
        square = [*rollo, "square", "--order", str(args.order), "--overwrite"]
        timed([*square, "-o", str(out / "warm.rrd")])  # the kernels compiled, the files cached
        params = out / "p.toml"
        timed([*rollo, "calibrate", str(out / "warm.rrd"), "-o", str(params)])
        print(f"{'square':<28}  {'timed':>7}  {'closed loop':>11}  {'closed / timed':>14}")
        worst = 0.0
        for name, extra in (("nominal model", []), ("--params (fitted)", ["--params", str(params)])):
            plain = [*square, *extra, "-o", str(out / "t.rrd")]
            closed = [*square, *extra, "--turn-angle", "90", "-o", str(out / "c.rrd")]
            plain_s, closed_s = [], []
            for _ in range(args.repeats):
                plain_s.append(timed(plain))
                closed_s.append(timed(closed))
            ratio = min(closed_s) / min(plain_s)
            worst = max(worst, ratio)
            print(f"{name:<28}  {min(plain_s):>6.2f}s  {min(closed_s):>10.2f}s  {ratio:>13.2f}×")
    print(f"worst closed / timed: {worst:.2f}× (target ≤ {TARGET_RATIO}×; best of {args.repeats}, as processes)")


if __name__ == "__main__":
    main()

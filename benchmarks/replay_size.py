"""The hour-long synthetic replay's recording: its size and the replay's peak memory.

An hour of 100 Hz odometry and 25 Hz mocap (the input of ``benchmarks/filter_speed.py``) is
written as a rollo recording, then ``rollo replay hour.rrd --format rrd -o out.rrd`` runs as a
process. Printed side by side: the input's size, the recording's size, their ratio, and the
replay's peak RSS (from a small helper: ``benchmarks/peak.py``). Target (issue 13): the recording below 40 MB.

``--other PYTHON`` runs the rollo installed for another interpreter on the same input (a venv
with an older commit installed), to print the figures before and after a change in one run.

Run: ``python benchmarks/replay_size.py [--hour-s 3600] [--other OTHER_VENV/bin/python]``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.filter_speed import ODOMETRY_HZ, inputs, replay, write_hour

TARGET_MB = 40.0


def replay_sized(python: str, hour: Path, output: Path) -> tuple[float, float, float]:
    """(seconds, recording MB, peak RSS MB) of one replay by the rollo of ``python``."""
    seconds, peak_mb = replay(python, hour, output)
    return seconds, output.stat().st_size / 1e6, peak_mb


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hour-s", type=float, default=3600.0)
    parser.add_argument("--other", action="append", default=[], help="another interpreter's rollo to run too")
    args = parser.parse_args()
    odometry, meas = inputs(int(args.hour_s * ODOMETRY_HZ), seed=2)
    with tempfile.TemporaryDirectory() as folder:
        hour = Path(folder) / "hour.rrd"
        write_hour(hour, odometry, meas)
        input_mb = hour.stat().st_size / 1e6
        print(f"input: {args.hour_s:g} s of 100 Hz odometry and 25 Hz mocap, {input_mb:.1f} MB")
        print(f"{'rollo of':<40}{'seconds':>9}{'.rrd MB':>10}{'x input':>9}{'peak RSS MB':>13}")
        results: list[float] = []
        for python in [*args.other, sys.executable]:
            seconds, size_mb, rss_mb = replay_sized(python, hour, Path(folder) / f"out-{len(results)}.rrd")
            results.append(size_mb)
            name = "this checkout" if python == sys.executable else python
            print(f"{name:<40}{seconds:>9.2f}{size_mb:>10.1f}{size_mb / input_mb:>9.1f}{rss_mb:>13.0f}")
    verdict = "met" if results[-1] < TARGET_MB else "NOT met"
    print(f"target: the recording below {TARGET_MB:g} MB: {verdict} ({results[-1]:.1f} MB)")


if __name__ == "__main__":
    main()

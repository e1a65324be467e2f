"""An hour as MRCLAM data carries it, replayed as a user runs it, beside FilterPy's filter loop.

Issue 27, item 8: the hour of ``benchmarks/filter_speed.py`` is a recording without a truth,
which hid what a real run costs. This one is written as MRCLAM text, as the UTIAS dataset
carries it: ``Robot1_Odometry.dat`` (t, v, w) at 100 Hz and ``Robot1_Groundtruth.dat`` (t, x, y,
θ) at 100 Hz; ``rollo replay HOUR --format mrclam --mocap-rate 25 -o hour.rrd`` decimates the
truth to 25 Hz mocap, filters, and records it all (the truth included). It is timed as a process
with its peak RSS and the .rrd's size, beside FilterPy's filter loop alone on the same odometry
and 25 Hz poses (no I/O, already imported); they alternate ``--repeats`` times, best of each.

Issue 27's targets: the replay ≥ 5× FilterPy's loop, peak RSS ≤ 300 MB, the .rrd ≤ 40 MB (and,
in the viewer, the first frame within 60 s and a cursor move within 10 s: viewer-shot's timing).

Run: ``python benchmarks/hour_mrclam.py [--hour-s 3600] [--repeats 3] [--python USER_VENV/bin/python]``:
``--python`` times another install's rollo too (a venv with the wheel alone, as a user has it; a
venv where pandas is importable, as evo makes this one, pays pyarrow's import of it: 0.2 s, 47 MB).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.filter_speed import MOCAP_EVERY, ODOMETRY_HZ, driven, filterpy_loop, inputs  # noqa: E402
from benchmarks.peak import measured  # noqa: E402
from rollo.numerics.angles import wrap_angle  # noqa: E402
from rollo.numerics.timeseries import Odometry  # noqa: E402
from rollo.numerics.trajectory import Trajectory  # noqa: E402
from rollo.robot.kinematics import unicycle_of_wheel_speeds  # noqa: E402

TARGET_RATIO, TARGET_RSS_MB, TARGET_RRD_MB = 5.0, 300.0, 40.0
EPOCH_S = 1.248e9  # MRCLAM's stamps are seconds since 1970 (2009)
_HEADER = "# UTIAS Multi-Robot Cooperative Localization and Mapping Dataset\n# (an hour written by rollo's benchmark)\n"


def truth_of(odometry: Odometry) -> Trajectory:
    """The poses the odometry drives (the same model as the filter's): the 100 Hz truth."""
    x, y, theta = driven(odometry)
    return Trajectory(odometry.t_s, np.column_stack([x, y, wrap_angle(theta)]))


def write_mrclam(folder: Path, odometry: Odometry, truth: Trajectory) -> None:
    """Robot1's odometry (v, w) and groundtruth (x, y, θ) as MRCLAM's text tables."""
    folder.mkdir(parents=True, exist_ok=True)
    v, w = unicycle_of_wheel_speeds(odometry.left_rad_s, odometry.right_rad_s)
    table = np.column_stack([odometry.t_s + EPOCH_S, v, w])
    header = _HEADER + "# Odometry Data Format:\n# Time [s]    forward velocity [m/s]    angular velocity[rad/s]"
    np.savetxt(folder / "Robot1_Odometry.dat", table, fmt=["%.3f", "%.3f", "%.3f"], header=header, comments="")
    table = np.column_stack([truth.t_s + EPOCH_S, truth.pose])
    header = _HEADER + "# Robot Groundtruth Data Format:\n# Time [s]    x [m]    y [m]    orientation [rad]"
    np.savetxt(
        folder / "Robot1_Groundtruth.dat", table, fmt=["%.3f", "%.8f", "%.8f", "%.8f"], header=header, comments=""
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hour-s", type=float, default=3600.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--python",
        action="append",
        default=[],
        help="also time the rollo installed for this interpreter (a user's venv: the wheel alone)",
    )
    args = parser.parse_args()
    steps = int(args.hour_s * ODOMETRY_HZ)
    odometry, _ = inputs(steps)
    truth = truth_of(odometry)
    k = np.arange(0, len(truth), MOCAP_EVERY)
    poses = Trajectory(truth.t_s[k], truth.pose[k])  # FilterPy's 25 Hz poses: the replay's decimation
    pythons = [sys.executable, *args.python]
    with tempfile.TemporaryDirectory() as folder:
        hour = Path(folder) / "hour"
        write_mrclam(hour, odometry, truth)
        output = Path(folder) / "hour.rrd"
        replay_s: dict[str, list[float]] = {python: [] for python in pythons}
        rss_mb: dict[str, list[float]] = {python: [] for python in pythons}
        size_mb: dict[str, float] = {}
        filterpy_s = []
        for _ in range(args.repeats):
            for python in pythons:
                command = [python, "-m", "rollo", "replay", str(hour), "--format", "mrclam", "--mocap-rate", "25"]
                command += ["-o", str(output), "--overwrite"]
                seconds, peak_mb, code, err = measured(command, Path(folder))
                if code:
                    raise SystemExit(f"the replay failed:\n{err}")
                replay_s[python].append(seconds)
                rss_mb[python].append(peak_mb)
                size_mb[python] = output.stat().st_size / 1e6
            start = time.perf_counter()
            filterpy_loop(odometry, poses)
            filterpy_s.append(time.perf_counter() - start)
    peer = min(filterpy_s)
    print(f"an hour as MRCLAM text: {len(odometry.t_s)} odometry rows and {len(truth)} truth rows at 100 Hz")
    print(f"{'':<52}{'seconds':>9}{'×':>7}{'peak RSS':>11}{'.rrd':>9}")
    print(f"{'FilterPy filter loop alone (no I/O)':<52}{peer:>8.2f}s")
    for python in pythons:
        name = "rollo replay, this checkout" if python == sys.executable else f"rollo replay, {python}"
        best = min(replay_s[python])
        figures = f"{best:>8.2f}s{peer / best:>6.2f}×{min(rss_mb[python]):>8.0f} MB{size_mb[python]:>6.1f} MB"
        print(f"{name[:51]:<52}{figures}")
    print(
        f"targets: FilterPy / replay ≥ {TARGET_RATIO:g}×, peak RSS ≤ {TARGET_RSS_MB:g} MB, .rrd ≤ {TARGET_RRD_MB:g} MB;"
        f" best of {args.repeats}, each replay a process"
    )


if __name__ == "__main__":
    main()

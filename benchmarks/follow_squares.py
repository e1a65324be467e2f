"""Three ways to drive the same square on the same simulator seed: timed, closed loop on dead
reckoning, and ``rollo follow`` closed loop on the live fused estimate.

* ``rollo square`` (timed: 25 s legs, 6 s turns, as the original);
* ``rollo square --turn-angle 90`` (closed loop on the model's dead reckoning, legs of what 25 s
  drives in the model);
* ``rollo follow --square LEG`` (the same legs, on the estimate).

Each run is scored by ``rollo.run.follow.follow_result`` (the function ``rollo follow`` prints)
against the simulator's truth: the end's distance from the path's end and its heading error,
and the largest distance from the path: the true square from the truth's start pose (the
squares plan from there), and for ``follow`` also its own plan (from its first estimate).
Issue 29, item 2: follow's return error ≤ 20 mm and 2° on the default noise and mocap.

Run: ``python benchmarks/follow_squares.py [--seeds 0,1,2] [--order 1]``. Loopback only.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rollo.numerics.trajectory import Trajectory  # noqa: E402
from rollo.record import paths  # noqa: E402
from rollo.record.reader import Recording, read_recording  # noqa: E402
from rollo.robot.follow import path_corners, square_path  # noqa: E402
from rollo.robot.kinematics import OdometryParams  # noqa: E402
from rollo.robot.protocol import Mode, encode  # noqa: E402
from rollo.robot.square import DEFAULT_FORWARD_TIME_S, DEFAULT_SPEED  # noqa: E402
from rollo.robot.steering import Pose, motion_of  # noqa: E402
from rollo.run.follow import FollowResult, follow_result  # noqa: E402


def leg_m() -> float:
    """The closed-loop square's default leg: what the timed leg drives in the model."""
    speed = motion_of(encode(Mode.FORWARD, *DEFAULT_SPEED), OdometryParams()).v_m_s
    return round(DEFAULT_FORWARD_TIME_S * speed, 3)


def _truth(recording: Recording) -> Trajectory:
    t = recording.times_s(paths.TRUTH_POSE)
    xy = recording.vectors(paths.TRUTH_POSE, "positions")[:, :2]
    return Trajectory(t, np.column_stack([xy, recording.scalars(paths.TRUTH_POSE)]))


def _own_plan(recording: Recording) -> np.ndarray:
    strips = [row for row in recording.column(paths.PLAN, "strips") if row]
    return np.array(strips[-1][0], dtype=np.float64)[:, :2]


def score(output: Path, leg: float, order: int, follow: bool) -> tuple[FollowResult, FollowResult | None]:
    recording = read_recording(output)
    truth = _truth(recording)
    start_s = float(truth.t_s[0])
    if follow:
        texts = [row[0] if row else "" for row in recording.column(paths.EVENTS, "text")]
        first = next(k for k, text in enumerate(texts) if text.startswith("follow start"))
        start_s = float(recording.times_s(paths.EVENTS)[first])
    at = int(np.searchsorted(truth.t_s, start_s))
    start = Pose(*truth.pose[at].tolist())
    path = square_path(start, leg, order)
    end_s, goal_rad = float(truth.t_s[-1]), path[-1].heading_rad
    true_square = follow_result(truth, "simulator", start_s, end_s, path_corners(start, path), goal_rad)
    assert true_square is not None
    own = None
    if follow:
        own = follow_result(truth, "simulator", start_s, end_s, _own_plan(recording), goal_rad)
    return true_square, own


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--order", type=int, default=1)
    args = parser.parse_args()
    leg = leg_m()
    runs = {
        "timed square": ["square"],
        "closed loop on dead reckoning": ["square", "--turn-angle", "90"],
        "follow on the estimate": ["follow", "--square", f"{leg:g}"],
    }
    print(f"squares of order {args.order}, {leg:g} m legs, on the built-in simulator (default noise and mocap)")
    header = f"{'':<32}{'seed':>5}{'end (mm)':>10}{'heading (°)':>13}"
    print(f"{header}{'largest from the square (mm)':>30}{'from its plan':>15}")
    with tempfile.TemporaryDirectory() as folder:
        for seed in [int(s) for s in args.seeds.split(",")]:
            for name, command in runs.items():
                output = Path(folder) / f"{seed}-{command[0]}-{len(command)}.rrd"
                full = [sys.executable, "-m", "rollo", *command, "--order", str(args.order), "--sim-seed", str(seed),
                        "-o", str(output), "--overwrite"]  # fmt: skip
                done = subprocess.run(full, cwd=folder, capture_output=True, text=True, timeout=600, check=False)
                if done.returncode:
                    raise SystemExit(f"{' '.join(command)} failed: {done.stderr.strip().splitlines()[-1:]}")
                true_square, own = score(output, leg, args.order, command[0] == "follow")
                own_text = "" if own is None else f"{own.max_path_distance_m * 1e3:>15.1f}"
                heading = np.degrees(true_square.heading_error_rad)
                print(
                    f"{name:<32}{seed:>5}{true_square.return_error_m * 1e3:>10.1f}{heading:>+13.2f}"
                    f"{true_square.max_path_distance_m * 1e3:>30.1f}{own_text}"
                )
    print("target (follow): end ≤ 20 mm and ≤ 2° from the path's end")


if __name__ == "__main__":
    main()

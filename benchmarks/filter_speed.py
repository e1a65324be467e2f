"""rollo's offline filter against FilterPy's ExtendedKalmanFilter, same model, same inputs.

Part 1, the filter alone: N odometry steps at 100 Hz (wheel speeds wandering as a robot's do)
with a measurement every 4th step (25 Hz). FilterPy is written the way its users write an EKF:
``predict()`` at every odometry step with F and the state set from the seed model, ``update()``
with H = I at every measurement (FilterPy's update is the Joseph form, so rollo runs with the
Joseph form too, no angle wrapping, no gate, no timeout: the same filter). The estimates must
agree to 1e-9; the throughputs are printed side by side.

Part 2, end to end: an hour of 100 Hz odometry and 25 Hz mocap written as a rollo recording,
then ``rollo replay hour.rrd --format rrd -o out.rrd`` timed as a process (file → filter → .rrd:
the imports, reading, filtering, recording, all of it) with its peak RSS, beside FilterPy's filter
loop alone on the same inputs (no I/O at all, FilterPy already imported); they alternate
``--repeats`` times and the best of each is kept, so both see the same machine load.

Which FilterPy loop: the leanest one its API allows, so that the ratio is not flattered. FilterPy's
own EKF example (the book's ``RobotEKF``) subclasses the filter and evaluates sympy Jacobians at
every step, which is two orders of magnitude slower; here ``predict_x`` is replaced by the model
in numpy and F is set from two closed-form entries, the documented way to give FilterPy a
nonlinear motion model, and ``update`` is FilterPy's own (it copies the prior and posterior as it
always does). ``--python OTHER/bin/python`` replays with another interpreter's rollo as well, side
by side: a user's install (``python -m venv v && v/bin/pip install rollo-*.whl``) holds rollo's
dependencies only, where this benchmark's environment also holds pandas and scipy (FilterPy's and
evo's), which pyarrow and numba import when present.

The RTS smoother's backward pass (``rollo replay --smooth``) is timed beside the forward filter on
part 1's run: its cost is at most 2× the forward filter's (issue 15).

Run: ``python benchmarks/filter_speed.py [--steps 100000] [--hour-s 3600] [--repeats 3] [--python PY]``.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rerun as rr

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.peak import measured, tree_peak  # noqa: E402
from rollo.filter.batch import run_batch, run_batch_predicted  # noqa: E402
from rollo.filter.model import Noise  # noqa: E402
from rollo.filter.smoother import rts_smooth  # noqa: E402
from rollo.filter.types import FilterConfig  # noqa: E402
from rollo.numerics.timeseries import Odometry  # noqa: E402
from rollo.numerics.trajectory import Trajectory  # noqa: E402
from rollo.record import paths  # noqa: E402
from rollo.robot.kinematics import control  # noqa: E402

ODOMETRY_HZ, MOCAP_EVERY = 100.0, 4
#: Issue 16's targets for the hour end to end.
TARGET_RATIO, TARGET_RSS_MB = 5.0, 300.0


def driven(odometry: Odometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, θ unwrapped) where the odometry drives from the origin, by the filter's own model."""
    ds, dtheta = control(np.diff(odometry.t_s), odometry.left_rad_s[:-1], odometry.right_rad_s[:-1])
    theta = np.concatenate([[0.0], -np.cumsum(dtheta)])
    heading = theta[:-1] - dtheta / 2
    x = np.concatenate([[0.0], np.cumsum(ds * np.cos(heading))])
    y = np.concatenate([[0.0], np.cumsum(ds * np.sin(heading))])
    return x, y, theta


def inputs(steps: int, seed: int = 1) -> tuple[Odometry, Trajectory]:
    rng = np.random.default_rng(seed)
    t = np.arange(steps + 1) / ODOMETRY_HZ
    mean = np.clip(15.0 + np.cumsum(rng.normal(0, 0.2, steps + 1)), 0.0, 32.0)
    diff = np.clip(np.cumsum(rng.normal(0, 0.05, steps + 1)), -3.0, 3.0)
    odometry = Odometry(t, mean - diff / 2, mean + diff / 2)
    # truth by the same model (any path will do); measurements = truth + noise, on odometry stamps
    x, y, theta = driven(odometry)
    k = np.arange(0, steps + 1, MOCAP_EVERY)
    z = np.column_stack([x[k], y[k], theta[k]]) + rng.normal(0, [0.002, 0.002, 0.004], (len(k), 3))
    return odometry, Trajectory(t[k], z)


CONFIG = FilterConfig(noise=Noise.uniform(0.05, 0.01), gate_probability=None, timeout_s=1e9, wrap=False, joseph=True)


def filterpy_loop(odometry: Odometry, meas: Trajectory) -> np.ndarray:
    from filterpy.kalman import ExtendedKalmanFilter

    ekf = ExtendedKalmanFilter(dim_x=3, dim_z=3)
    ekf.x = meas.pose[0].copy()
    ekf.P = np.eye(3)
    ekf.Q = CONFIG.noise.Q
    ekf.R = CONFIG.noise.R
    identity = np.eye(3)

    def h_jacobian(_x: np.ndarray) -> np.ndarray:
        return identity

    def hx(x: np.ndarray) -> np.ndarray:
        return x

    state: dict[str, float] = {}

    def predict_x(u: object = 0) -> None:
        ds, dtheta = state["ds"], state["dtheta"]
        h = ekf.x[2] - dtheta / 2.0
        ekf.x = ekf.x + np.array([ds * np.cos(h), ds * np.sin(h), -dtheta])

    ekf.predict_x = predict_x
    t, left, right = odometry.t_s, odometry.left_rad_s, odometry.right_rad_s
    out = np.empty((len(meas.t_s), 3))
    out[0] = ekf.x
    m = 1
    for j in range(len(t) - 1):
        ds, dtheta = control(t[j + 1] - t[j], left[j], right[j])
        state["ds"], state["dtheta"] = float(ds), float(dtheta)
        h = ekf.x[2] - dtheta / 2.0
        jacobian = np.eye(3)
        jacobian[0, 2] = -ds * np.sin(h)
        jacobian[1, 2] = ds * np.cos(h)
        ekf.F = jacobian
        ekf.predict()
        if (j + 1) % MOCAP_EVERY == 0:
            ekf.update(meas.pose[m], h_jacobian, hx)
            out[m] = ekf.x
            m += 1
    return out


def best_of(repeats: int, func, *args):  # type: ignore[no-untyped-def]
    best, value = np.inf, None
    for _ in range(repeats):
        start = time.perf_counter()
        value = func(*args)
        best = min(best, time.perf_counter() - start)
    return best, value


def write_hour(path: Path, odometry: Odometry, meas: Trajectory) -> None:
    rec = rr.RecordingStream(paths.APP_SQUARE)
    rec.save(str(path))
    epoch = 1.8e9
    t_odo = [rr.TimeColumn(paths.TIMELINE, timestamp=odometry.t_s + epoch)]
    speeds = np.column_stack([odometry.left_rad_s, odometry.right_rad_s])
    rec.send_columns(paths.WHEEL_SPEEDS, indexes=t_odo, columns=rr.Scalars.columns(scalars=speeds))
    t_m = [rr.TimeColumn(paths.TIMELINE, timestamp=meas.t_s + epoch)]
    xyz = np.column_stack([meas.pose[:, :2], np.zeros(len(meas.t_s))])
    poses = [*rr.Points3D.columns(positions=xyz), *rr.Scalars.columns(scalars=meas.pose[:, 2])]
    rec.send_columns(paths.MOCAP_POSE, indexes=t_m, columns=poses)  # position and heading a row, as rollo's
    rec.flush()
    rec.disconnect()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--hour-s", type=float, default=3600.0)
    parser.add_argument("--repeats", type=int, default=3, help="end-to-end runs of each side (best is kept)")
    parser.add_argument(
        "--python",
        action="append",
        default=[],
        help="another interpreter whose rollo replays too, side by side (a user's install: a venv with the wheel)",
    )
    args = parser.parse_args()

    odometry, meas = inputs(args.steps)
    rollo_s, (result, _) = best_of(3, run_batch, odometry, meas, CONFIG)
    filterpy_s, reference = best_of(1, filterpy_loop, odometry, meas)
    agree = float(np.abs(result.x - reference).max())
    print(f"filter alone: {args.steps} odometry steps at 100 Hz, {len(meas.t_s)} measurements at 25 Hz")
    print(f"{'':<34}{'seconds':>10}{'steps/s':>14}")
    print(f"{'FilterPy ExtendedKalmanFilter':<34}{filterpy_s:>10.3f}{args.steps / filterpy_s:>14,.0f}")
    print(f"{'rollo run_batch (ordered)':<34}{rollo_s:>10.3f}{args.steps / rollo_s:>14,.0f}")
    print(f"ratio rollo / FilterPy: {filterpy_s / rollo_s:.1f}x   max |estimate difference|: {agree:.2e}")
    # the RTS smoother over the same run: its backward pass beside the forward filter's cost
    forward_s, (forward, _, prediction) = best_of(3, run_batch_predicted, odometry, meas, CONFIG)
    backward_s, _ = best_of(3, rts_smooth, forward, prediction, False)
    print(f"{'rollo forward (with predictions)':<34}{forward_s:>10.3f}{args.steps / forward_s:>14,.0f}")
    print(f"{'rollo RTS smoother (backward)':<34}{backward_s:>10.3f}{args.steps / backward_s:>14,.0f}")
    print(f"smoother / forward filter: {backward_s / forward_s:.2f}x (target ≤ 2x)")
    if agree > 1e-9:
        print("ERROR: the estimates disagree by more than 1e-9")
        sys.exit(1)

    steps = int(args.hour_s * ODOMETRY_HZ)
    odometry, meas = inputs(steps, seed=2)
    pythons = [sys.executable, *args.python]
    replay_s = dict.fromkeys(pythons, np.inf)
    replay_mb = dict.fromkeys(pythons, 0.0)
    loop_s = np.inf
    with tempfile.TemporaryDirectory() as folder:
        hour = Path(folder) / "hour.rrd"
        write_hour(hour, odometry, meas)
        for python in pythons:  # a first run each: numba compiles into its cache on a fresh install
            replay(python, hour, Path(folder) / "out.rrd")
        # interleaved, best of each: every side sees the same machine load
        for _ in range(args.repeats):
            for python in pythons:
                seconds, rss_mb = replay(python, hour, Path(folder) / "out.rrd")
                replay_s[python] = min(replay_s[python], seconds)
                replay_mb[python] = max(replay_mb[python], rss_mb)
            loop_s = min(loop_s, best_of(1, filterpy_loop, odometry, meas)[0])
        # all of a replay's processes at once (its filter worker and reading children), untimed
        out = Path(folder) / "out.rrd"
        together = {python: tree_peak(_replay_command(python, hour, out), out.parent) for python in pythons}
    samples = steps + len(meas.t_s)
    print()
    print(f"end to end: {args.hour_s:g} s of 100 Hz odometry and 25 Hz mocap ({samples:,} samples)")
    header = f"{'':<48}{'seconds':>9}{'x real time':>13}{'peak RSS MB':>13}{'Σ RSS MB':>10}{'Σ PSS MB':>10}"
    print(f"{header}{'FilterPy/it':>13}")
    name = "FilterPy filter loop alone (no I/O)"
    print(f"{name:<48}{loop_s:>9.2f}{args.hour_s / loop_s:>13.0f}{'':>33}{1.0:>12.2f}x")
    for python in pythons:
        name = "rollo replay, file → filter → .rrd" + ("" if python == sys.executable else " (--python)")
        seconds = replay_s[python]
        ratio = loop_s / seconds
        rss_mb, pss_mb = together[python]
        row = f"{name:<48}{seconds:>9.2f}{args.hour_s / seconds:>13.0f}{replay_mb[python]:>13.0f}"
        print(f"{row}{rss_mb:>10.0f}{pss_mb:>10.0f}{ratio:>12.2f}x")
        print(f"  {_environment(python)}")
    print(f"best of {args.repeats} each; targets: FilterPy/rollo ≥ {TARGET_RATIO:g}x, peak RSS ≤ {TARGET_RSS_MB:g} MB")
    print("peak RSS: the largest process's (wait4); Σ: all of the replay's processes at once, sampled (shared pages")
    print("count in each process's RSS, shared out in PSS)")


def _replay_command(python: str, hour: Path, output: Path) -> list[str]:
    command = [python, "-m", "rollo", "replay", str(hour), "--format", "rrd", "--mocap-rate", "25"]
    return [*command, "-o", str(output), "--overwrite"]  # the same output every repeat


def replay(python: str, hour: Path, output: Path) -> tuple[float, float]:
    """(seconds, peak RSS MB) of ``python -m rollo replay hour.rrd -o output`` (the rollo of that
    interpreter), as a process (see :mod:`benchmarks.peak`)."""
    seconds, peak_mb, code, err = measured(_replay_command(python, hour, output), output.parent)
    if code:
        print(err)
        sys.exit(1)
    return seconds, peak_mb


def _environment(python: str) -> str:
    """What the interpreter's environment holds that the replay imports without needing it:
    pyarrow imports pandas on its first conversion, numba imports scipy (+0.4 s together)."""
    code = "import importlib.util as u; print(*(m for m in ('pandas', 'scipy') if u.find_spec(m)))"
    found = subprocess.run([python, "-c", code], capture_output=True, text=True, check=False).stdout.split()
    return f"{python}: " + (f"with {' and '.join(found)} installed" if found else "rollo's own dependencies only")


if __name__ == "__main__":
    main()

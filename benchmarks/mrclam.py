"""MRCLAM Dataset 6, robots 1–5: how well each localizer does with sparse mocap and outages.

Mocap: the Vicon poses decimated to 1 Hz with σ 1 cm and 1°, withheld for 10 s in the middle of
every 30 s (``--vicon-outage 30,10``). Each run is scored on its second half, on a 10 Hz grid, against
the full-rate Vicon truth: position and heading RMSE overall and inside the outages, and NEES
(mean, and the fraction inside the χ²(3) 95 % band).

* dead reckoning: the commands integrated from the true pose at the start of the second half;
* plain EKF: FilterPy's ``ExtendedKalmanFilter`` written the way its users write one: unicycle
  model on the commands, predict at every command, a fixed Q per step, R from the mocap's σ;
* rollo uncalibrated: rollo's filter on the same inputs with the same Q (per step) and R;
* rollo calibrated: ``rollo calibrate``'s fit (speed scale and speed lost in curves, turn-rate
  scale and curve, lag; Q and R per axis, heading noise per radian turned, position per metre)
  on the first half of the run, then the whole run filtered with it and scored on the second half.

* oracle (calibrated / nominal): no filter; at the start of every outage the *true* pose, then the
  commands (with the calibrated fit, or as logged) integrated through the outage. Scored inside the
  outages only: no causal estimator on these inputs starts an outage better than at the true pose,
  so this is the floor for the in-outage RMSE that the commands allow.

Then ``rollo replay`` of one robot into a recording, timed end to end against real time.

Run: ``python benchmarks/mrclam.py [--robots 1,2,3,4,5]`` (needs ``filterpy``, in the test extra).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rollo.filter.batch import run_batch, run_batch_predicted  # noqa: E402
from rollo.filter.model import Noise  # noqa: E402
from rollo.filter.smoother import smooth_run  # noqa: E402
from rollo.filter.types import FilterConfig, Init, QMode  # noqa: E402
from rollo.formats.inputs import InputFormat, outage_mask  # noqa: E402
from rollo.metrics.association import interpolate  # noqa: E402
from rollo.metrics.consistency import band, nees  # noqa: E402
from rollo.numerics.angles import wrap_angle  # noqa: E402
from rollo.numerics.timeseries import Odometry  # noqa: E402
from rollo.numerics.trajectory import Trajectory  # noqa: E402
from rollo.run.calibrate import Calibration, calibrate_arrays, for_smoothing  # noqa: E402
from rollo.run.eval import dead_reckoning_from  # noqa: E402
from rollo.run.replay import ReplaySettings, mrclam_replay_input, replay_config  # noqa: E402

DATASET = ROOT.parent / "shared" / "datasets" / "MRCLAM" / "MRCLAM_Dataset6"
MOCAP_HZ, SIGMA_M, SIGMA_DEG, OUTAGE = 1.0, 0.01, 1.0, (30.0, 10.0)
GRID_S = 0.1
#: The plain EKF's fixed process noise per predict step (std x, y, θ), as a user would set it.
PLAIN_Q_STEP = (0.002, 0.002, 0.004)


@dataclass
class Score:
    rmse_m: float
    rmse_outage_m: float
    rmse_rad: float
    rmse_outage_rad: float
    nees_mean: float
    nees_inside: float


def score(t: np.ndarray, x: np.ndarray, cov: np.ndarray | None, truth: Trajectory, outage: np.ndarray) -> Score:
    true = interpolate(truth, t)
    position = np.hypot(x[:, 0] - true[:, 0], x[:, 1] - true[:, 1])
    heading = np.abs(wrap_angle(x[:, 2] - true[:, 2]))

    def rms(v: np.ndarray) -> float:
        return float(np.sqrt(np.mean(v * v))) if len(v) else float("nan")

    nees_mean = nees_inside = float("nan")
    if cov is not None:
        values = nees(x, cov, true)
        low, high = band(3)
        nees_mean, nees_inside = float(values.mean()), float(np.mean((values >= low) & (values <= high)))
    return Score(rms(position), rms(position[outage]), rms(heading), rms(heading[outage]), nees_mean, nees_inside)


def on_grid(t: np.ndarray) -> np.ndarray:
    k = np.round(t / GRID_S)
    on: np.ndarray = np.abs(t - k * GRID_S) < 1e-6
    return on


def plain_ekf(odometry: Odometry, meas_t: np.ndarray, meas: np.ndarray, grid: np.ndarray, x0: np.ndarray):  # type: ignore[no-untyped-def]
    """FilterPy's EKF as its users write it: predict per command, update per fix; the estimate is
    read at the grid times (extrapolated from the last predict along the current command)."""
    from filterpy.kalman import ExtendedKalmanFilter

    from rollo.robot.kinematics import unicycle_of_wheel_speeds

    v_all, w_all = unicycle_of_wheel_speeds(odometry.left_rad_s, odometry.right_rad_s)
    ekf = ExtendedKalmanFilter(dim_x=3, dim_z=3)
    ekf.x = x0.copy()
    ekf.P = np.diag([SIGMA_M**2, SIGMA_M**2, math.radians(SIGMA_DEG) ** 2])
    ekf.Q = np.diag(np.square(PLAIN_Q_STEP))
    ekf.R = np.diag([SIGMA_M**2, SIGMA_M**2, math.radians(SIGMA_DEG) ** 2])
    step = {"v": 0.0, "w": 0.0, "dt": 0.0}

    def predict_x(u: object = 0) -> None:
        th = ekf.x[2]
        dt = step["dt"]
        ekf.x = ekf.x + np.array([step["v"] * dt * math.cos(th), step["v"] * dt * math.sin(th), step["w"] * dt])

    ekf.predict_x = predict_x

    def h_jacobian(_x: np.ndarray) -> np.ndarray:
        return np.eye(3)

    def residual(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        d: np.ndarray = a - b
        d[2] = wrap_angle(d[2])
        return d

    events = sorted(
        [(float(t), 0, k) for k, t in enumerate(odometry.t_s)]
        + [(float(t), 1, k) for k, t in enumerate(meas_t)]
        + [(float(t), 2, k) for k, t in enumerate(grid)]
    )
    out_x = np.full((len(grid), 3), np.nan)
    out_p = np.full((len(grid), 3, 3), np.nan)
    t_now = events[0][0]
    v = w = 0.0
    for t, kind, k in events:
        if t < meas_t[0]:
            if kind == 0:
                v, w = float(v_all[k]), float(w_all[k])
            t_now = t
            continue
        if kind == 0:
            dt = t - t_now
            if dt > 0:
                step.update(v=v, w=w, dt=dt)
                th = ekf.x[2]
                ekf.F = np.array([[1, 0, -v * dt * math.sin(th)], [0, 1, v * dt * math.cos(th)], [0, 0, 1]])
                ekf.predict()
                t_now = t
            v, w = float(v_all[k]), float(w_all[k])
        elif kind == 1:
            ekf.update(meas[k], h_jacobian, lambda x: x, residual=residual)
            ekf.x[2] = wrap_angle(ekf.x[2])
        else:
            dt = t - t_now
            th = ekf.x[2]
            out_x[k] = ekf.x + np.array([v * dt * math.cos(th), v * dt * math.sin(th), w * dt])
            out_p[k] = ekf.P
    return out_x, out_p


@dataclass(frozen=True)
class RobotRun:
    """One MRCLAM robot's replay input, its truth, and the scoring grid of its second half."""

    settings: ReplaySettings
    truth: Trajectory
    odometry: Odometry
    measurements: Trajectory
    t_start: float
    half: float
    grid: np.ndarray  # the second half at GRID_S
    outage: np.ndarray  # grid rows inside an outage


def robot_run(robot_id: int, rate_hz: float, outage: tuple[float, float] | None, seed: int) -> RobotRun:
    settings = ReplaySettings(
        input=DATASET,
        format=InputFormat.MRCLAM,
        robot_id=robot_id,
        mocap_rate_hz=rate_hz,
        mocap_noise=(SIGMA_M, math.radians(SIGMA_DEG)),
        outage=outage,
        seed=seed,
        init=Init.FIRST,
    )
    data = mrclam_replay_input(settings)
    assert data.truth is not None
    truth = Trajectory.of(data.truth.t_s, data.truth.pose)
    odometry = data.odometry
    t_start, t_end = float(odometry.t_s[0]), float(min(odometry.t_s[-1], truth.t_s[-1]))
    half = (t_start + t_end) / 2.0
    grid = np.arange(math.ceil(half / GRID_S) * GRID_S, t_end, GRID_S)
    inside = outage_mask(grid, t_start, *outage) if outage is not None else np.zeros(len(grid), dtype=bool)
    return RobotRun(settings, truth, odometry, data.measurements, t_start, half, grid, inside)


def calibrated_config(fitted: Calibration, timeout_s: float, r: tuple[float, float, float]) -> FilterConfig:
    """The filter of ``rollo replay --params`` with a calibration's noise, on the 10 Hz grid."""
    assert fitted.params.noise is not None
    return FilterConfig(
        noise=fitted.params.noise,
        q_mode=QMode.TIME,
        q_turn=fitted.params.q_turn,
        q_drive=fitted.params.q_drive,
        timeout_s=timeout_s,
        grid_s=GRID_S,
        initial_variance=tuple(np.square(r)),
    )


def robot(robot_id: int) -> dict[str, Score]:
    run = robot_run(robot_id, MOCAP_HZ, OUTAGE, robot_id)
    settings, truth, odometry, meas = run.settings, run.truth, run.odometry, run.measurements
    t_start, half, grid, outage = run.t_start, run.half, run.grid, run.outage
    results: dict[str, Score] = {}

    # dead reckoning from the true pose at the half
    start_pose = interpolate(truth, np.array([half]))[0]
    results["dead reckoning"] = score(
        grid, interpolate(dead_reckoning_from(odometry, start_pose, half), grid), None, truth, outage
    )

    x0 = meas.pose[0]
    px, pp = plain_ekf(odometry, meas.t_s, meas.pose, grid, x0)
    results["plain EKF (FilterPy)"] = score(grid, px, pp, truth, outage)

    r = (SIGMA_M, SIGMA_M, math.radians(SIGMA_DEG))
    base = replay_config(settings, Noise(PLAIN_Q_STEP, r))
    uncalibrated = FilterConfig(
        noise=base.noise,
        q_mode=QMode.STEP,
        timeout_s=base.timeout_s,
        grid_s=GRID_S,
        initial_variance=tuple(np.square(r)),
    )
    result, _ = run_batch(odometry, meas, uncalibrated)
    rows = on_grid(result.t_s) & (result.t_s >= grid[0]) & (result.t_s <= grid[-1] + 1e-9)
    results["rollo uncalibrated"] = rollo_score(result, rows, grid, truth, outage)

    fitted = calibrate_arrays(odometry, meas, truth, (t_start, half), uncalibrated)
    calibrated_odometry = fitted.params.odometry.apply(odometry)
    assert fitted.params.noise is not None
    calibrated = calibrated_config(fitted, base.timeout_s, r)
    result, _, prediction = run_batch_predicted(calibrated_odometry, meas, calibrated)
    rows = on_grid(result.t_s) & (result.t_s >= grid[0]) & (result.t_s <= grid[-1] + 1e-9)
    results["rollo calibrated"] = rollo_score(result, rows, grid, truth, outage)
    # the same run, smoothed afterwards (rollo replay --smooth): the measurements after each
    # outage carried back into it
    smoothed, _ = smooth_run(calibrated_odometry, meas, calibrated, (result, prediction))
    results["rollo calibrated, smoothed"] = rollo_score(
        dataclasses.replace(result, estimate=smoothed), rows, grid, truth, outage
    )
    # calibrate --smooth: Q refined for the smoother on the same first half, then replay --smooth
    corrected = Trajectory(meas.t_s, meas.pose + np.array([0.0, 0.0, fitted.params.odometry.heading_offset_rad]))
    for_smoother = for_smoothing(fitted, calibrated_odometry, corrected, truth, calibrated)
    assert for_smoother.params.noise is not None
    tuned = dataclasses.replace(calibrated, noise=for_smoother.params.noise, q_turn=for_smoother.params.q_turn)
    result, _, prediction = run_batch_predicted(calibrated_odometry, meas, tuned)
    smoothed, _ = smooth_run(calibrated_odometry, meas, tuned, (result, prediction))
    results["rollo calibrated --smooth, smoothed"] = rollo_score(
        dataclasses.replace(result, estimate=smoothed), rows, grid, truth, outage
    )
    results["oracle, calibrated"] = oracle(calibrated_odometry, truth, grid, outage)
    results["oracle, nominal"] = oracle(odometry, truth, grid, outage)
    return results


def oracle(odometry: Odometry, truth: Trajectory, grid: np.ndarray, outage: np.ndarray) -> Score:
    """Dead reckoning restarted from the true pose at the first grid time of every outage run,
    scored at the outage's grid times."""
    x = np.full((len(grid), 3), np.nan)
    starts = np.flatnonzero(outage & ~np.concatenate([[False], outage[:-1]]))
    for start in starts:
        stop = start + int(np.argmin(outage[start:])) if not outage[start:].all() else len(grid)
        t0 = float(grid[start])
        pose = interpolate(truth, np.array([t0]))[0]
        x[start:stop] = interpolate(dead_reckoning_from(odometry, pose, t0), grid[start:stop])
    inside = score(grid[outage], x[outage], None, truth, np.ones(int(outage.sum()), bool))
    return Score(float("nan"), inside.rmse_outage_m, float("nan"), inside.rmse_outage_rad, float("nan"), float("nan"))


def rollo_score(result, rows, grid, truth, outage) -> Score:  # type: ignore[no-untyped-def]
    t = result.t_s[rows]
    k = np.round((t - grid[0]) / GRID_S).astype(int)
    return score(t, result.x[rows], result.P[rows], truth, outage[np.clip(k, 0, len(grid) - 1)])


def replay_speed(robot_id: int) -> tuple[float, float]:
    with tempfile.TemporaryDirectory() as folder:
        command = [sys.executable, "-m", "rollo", "replay", str(DATASET), "--format", "mrclam", "--robot-id",
                   str(robot_id), "--mocap-rate", "1", "--vicon-noise", "0.01,1", "--vicon-outage", "30,10",
                   "-o", str(Path(folder) / "run.rrd")]  # fmt: skip
        start = time.perf_counter()
        done = subprocess.run(command, capture_output=True, text=True, check=False)
        seconds = time.perf_counter() - start
        if done.returncode:
            raise SystemExit(done.stderr)
    settings = ReplaySettings(input=DATASET, format=InputFormat.MRCLAM, robot_id=robot_id)
    data = mrclam_replay_input(settings)
    return seconds, float(data.odometry.t_s[-1] - data.odometry.t_s[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="1,2,3,4,5")
    parser.add_argument("--dataset", type=Path, default=DATASET)
    args = parser.parse_args()
    if not args.dataset.is_dir():
        raise SystemExit(f"MRCLAM Dataset 6 not found at {args.dataset}")
    robots = [int(r) for r in args.robots.split(",")]
    names = ["dead reckoning", "plain EKF (FilterPy)", "rollo uncalibrated", "rollo calibrated",
             "rollo calibrated, smoothed", "rollo calibrated --smooth, smoothed", "oracle, calibrated",
             "oracle, nominal"]  # fmt: skip
    table: dict[str, list[Score]] = {n: [] for n in names}
    for robot_id in robots:
        for name, s in robot(robot_id).items():
            table[name].append(s)
    print(f"MRCLAM Dataset 6, robots {args.robots}: mocap {MOCAP_HZ:g} Hz, σ {SIGMA_M * 100:g} cm / {SIGMA_DEG:g}°,")
    print("outage 30,10; scored on each run's second half at 10 Hz (mean over robots)")
    header = f"{'':<38}{'pos RMSE':>10}{'in outage':>11}{'θ RMSE':>9}{'in outage':>11}{'NEES':>8}{'in band':>9}"
    print(header)
    for name in names:
        rows = table[name]

        def mean(field: str, rows: list[Score] = rows) -> float:
            return float(np.mean([getattr(r, field) for r in rows]))

        def cell(value: float, form: str, unit: str, width: int) -> str:
            return ("—" if math.isnan(value) else format(value, form) + unit).rjust(width)

        print(
            f"{name:<38}{cell(mean('rmse_m') * 1e3, '.1f', 'mm', 10)}"
            f"{cell(mean('rmse_outage_m') * 1e3, '.1f', 'mm', 11)}"
            f"{cell(math.degrees(mean('rmse_rad')), '.2f', '°', 9)}"
            f"{cell(math.degrees(mean('rmse_outage_rad')), '.2f', '°', 11)}"
            f"{cell(mean('nees_mean'), '.2f', '', 8)}{cell(mean('nees_inside') * 100, '.1f', ' %', 9)}"
        )
    plain, calibrated = table["plain EKF (FilterPy)"], table["rollo calibrated"]
    gain = 1.0 - np.mean([c.rmse_outage_m for c in calibrated]) / np.mean([p.rmse_outage_m for p in plain])
    print(f"rollo calibrated vs plain EKF, position RMSE inside outages: {gain * 100:.0f} % lower (target ≥ 30 %)")
    goal_m = 0.7 * np.mean([p.rmse_outage_m for p in plain])
    floor = [o.rmse_outage_m for o in table["oracle, calibrated"]]
    print(
        f"30 % below the plain EKF is {goal_m * 1e3:.1f} mm; the oracle (true pose at every outage start, calibrated"
        f" commands) has {np.mean(floor) * 1e3:.1f} mm (per robot {', '.join(f'{f * 1e3:.0f}' for f in floor)} mm)"
    )
    per_robot = [
        f"{r}: {c.rmse_outage_m * 1e3:.0f} vs {p.rmse_outage_m * 1e3:.0f} mm, NEES {c.nees_mean:.2f}"
        f" {c.nees_inside * 100:.0f} %"
        for r, c, p in zip(robots, calibrated, plain, strict=True)
    ]
    print("per robot, rollo calibrated vs plain EKF inside outages: " + "; ".join(per_robot))
    for name in ("rollo calibrated, smoothed", "rollo calibrated --smooth, smoothed"):
        _smoothed_line(name, table[name], calibrated, robots)
    seconds, span = replay_speed(robots[0])
    print(
        f"rollo replay of robot {robots[0]} ({span:.0f} s of data) into a recording: {seconds:.2f} s end to end,"
        f" {span / seconds:.0f}× real time (target ≥ 300×)"
    )


def _smoothed_line(name: str, smoothed: list[Score], calibrated: list[Score], robots: list[int]) -> None:
    ratio = np.mean([s.rmse_outage_m for s in smoothed]) / np.mean([c.rmse_outage_m for c in calibrated])
    in_band = np.mean([s.nees_inside for s in smoothed])
    print(
        f"{name} vs calibrated filter inside outages: {ratio:.3f}× (target ≤ 0.5×), NEES in band"
        f" {in_band * 100:.1f} % (target ≥ 90 %); per robot "
        + "; ".join(
            f"{r}: {s.rmse_outage_m * 1e3:.1f} vs {c.rmse_outage_m * 1e3:.1f} mm, {s.nees_inside * 100:.0f} %"
            for r, s, c in zip(robots, smoothed, calibrated, strict=True)
        )
    )


if __name__ == "__main__":
    main()

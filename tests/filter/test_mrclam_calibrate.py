"""MRCLAM replay (commands through the unicycle mapping, decimated and noised Vicon, outages),
calibration and parameter files, the gate's recovery after repeated rejections."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from rollo.filter.batch import run_batch
from rollo.filter.model import Noise
from rollo.filter.ordered import run_ordered
from rollo.filter.params import Params, ParamsError, read_params, write_params
from rollo.filter.types import FilterConfig, QMode, Status
from rollo.formats.inputs import SyntheticMocap, mrclam_input, outage_mask
from rollo.formats.mrclam import read_groundtruth, read_odometry
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.robot.kinematics import OdometryParams, control, unicycle_of_wheel_speeds, unicycle_wheel_speeds
from tests.conftest import DATASETS, invoke_rollo, run_rollo

pytestmark = pytest.mark.slow

MRCLAM = DATASETS / "MRCLAM" / "MRCLAM_Dataset6"
needs_mrclam = pytest.mark.skipif(not MRCLAM.is_dir(), reason=f"MRCLAM Dataset 6 not found at {MRCLAM}")


def test_the_unicycle_mapping_is_exact_through_rollos_model() -> None:
    v, w = np.array([0.086, 0.0, -0.05, 0.2]), np.array([-0.398, 0.408, 0.0, 1.5])
    left, right = unicycle_wheel_speeds(v, w)
    ds, dtheta = control(0.01, left, right)
    assert ds == pytest.approx(v * 0.01, abs=1e-15)
    assert -dtheta == pytest.approx(w * 0.01, abs=1e-15)  # Rollo's θ −= Δθ: counter-clockwise w
    back_v, back_w = unicycle_of_wheel_speeds(left, right)
    assert back_v == pytest.approx(v, abs=1e-15) and back_w == pytest.approx(w, abs=1e-15)


def test_odometry_params_scale_and_delay() -> None:
    left, right = unicycle_wheel_speeds(np.array([0.1]), np.array([0.4]))
    moved = OdometryParams(0.9, 0.75, 0.2).apply(Odometry(np.array([5.0]), left, right))
    v, w = unicycle_of_wheel_speeds(moved.left_rad_s, moved.right_rad_s)
    assert moved.t_s[0] == 5.2 and v[0] == pytest.approx(0.09, abs=1e-15) and w[0] == pytest.approx(0.3, abs=1e-15)


def test_odometry_params_slow_down_in_curves_and_never_reverse() -> None:
    v, w = np.array([0.1, 0.1, -0.1, 0.01, 0.0, 0.1]), np.array([0.0, 0.5, -0.5, 0.5, 0.5, -1.0])
    left, right = unicycle_wheel_speeds(v, w)
    moved = OdometryParams(1.1, 1.0, speed_per_turn=-0.06).apply(Odometry(np.arange(6.0), left, right))
    back_v, back_w = unicycle_of_wheel_speeds(moved.left_rad_s, moved.right_rad_s)
    # 1.1·|v| − 0.06·|w|, with v's sign, clipped at 0; the turn rate untouched
    assert back_v == pytest.approx([0.11, 0.08, -0.08, 0.0, 0.0, 0.05], abs=1e-15)
    assert back_w == pytest.approx(w, abs=1e-15)


def test_the_odometry_fit_recovers_a_known_robot() -> None:
    """Commands like MRCLAM's (straight legs, curves, stops) executed by a robot that is 7 %
    faster, loses 80 mm/s per rad/s in curves, turns at 0.92, curves 0.05 rad/m and lags 0.25 s."""
    from rollo.filter.fit import fit_odometry

    rng = np.random.default_rng(7)
    segment = (np.arange(30_000) * 0.02 // 2.5).astype(int)  # 600 s at 50 Hz, a command every 2.5 s
    level_v = rng.choice([0.0, 0.04, 0.067, 0.086], size=segment[-1] + 1, p=[0.1, 0.2, 0.4, 0.3])
    level_w = rng.choice([0.0, 0.0, -0.4, 0.4, 0.2], size=segment[-1] + 1)
    robot = OdometryParams(1.07, 0.92, 0.25, 0.0, 0.05, -0.08)
    commands, truth = _executed(robot, level_v[segment], level_w[segment])
    fit = fit_odometry(commands, truth, (1.0, 590.0)).params
    assert fit.speed_scale == pytest.approx(1.07, abs=2e-3) and fit.speed_per_turn == pytest.approx(-0.08, abs=2e-3)
    assert fit.turn_scale == pytest.approx(0.92, abs=2e-3) and fit.turn_per_m == pytest.approx(0.05, abs=5e-3)
    assert fit.lag_s == pytest.approx(0.25, abs=0.01)


def _executed(robot: OdometryParams, v: np.ndarray, w: np.ndarray, dt_s: float = 0.02) -> tuple[Odometry, Trajectory]:
    """Commands (v, w) every dt_s, and the truth of a robot that executes them as ``robot``."""
    from rollo.run.eval import dead_reckoning_from

    t = np.arange(len(v)) * dt_s
    commands = Odometry(t, *unicycle_wheel_speeds(v, w))
    return commands, dead_reckoning_from(robot.apply(commands), np.zeros(3), 0.0)


def test_the_fit_leaves_what_a_run_cannot_show_at_its_default() -> None:
    from rollo.filter.fit import fit_odometry

    n = 3000  # 60 s
    robot = OdometryParams(1.1, 0.9, 0.0, 0.0, 0.05, -0.08)
    # one constant curve: turn scale, curve and speed lost in curves are not told apart
    commands, truth = _executed(robot, np.full(n, 0.08), np.full(n, 0.3))
    fit = fit_odometry(commands, truth, (1.0, 59.0)).params
    assert (fit.turn_per_m, fit.speed_per_turn) == (0.0, 0.0)
    assert fit.speed_scale == pytest.approx((1.1 * 0.08 - 0.08 * 0.3) / 0.08, rel=1e-5)  # all in the scale
    assert fit.turn_scale == pytest.approx((0.9 * 0.3 + 0.05 * 0.08) / 0.3, rel=1e-5)
    # straight only: no turn to see the turn-rate scale in; the curve per metre is fitted
    commands, truth = _executed(robot, np.full(n, 0.08), np.zeros(n))
    fit = fit_odometry(commands, truth, (1.0, 59.0)).params
    assert fit.turn_scale == 1.0 and fit.speed_per_turn == 0.0
    assert fit.turn_per_m == pytest.approx(0.05, rel=1e-5)  # rad per commanded metre
    assert fit.speed_scale == pytest.approx(1.1, rel=1e-5)


def test_the_fit_refuses_a_robot_that_did_not_move() -> None:
    from rollo.filter.fit import fit_odometry
    from rollo.metrics.association import MetricsError

    commands, _ = _executed(OdometryParams(), np.full(1000, 0.08), np.zeros(1000))
    still = Trajectory.of(commands.t_s, np.zeros((1000, 3)))
    with pytest.raises(MetricsError, match="the reference moved 0 mm where the commands ask for 1360 mm"):
        fit_odometry(commands, still, (1.0, 19.0))


def test_outages_are_centred_in_each_period() -> None:
    t = 100.0 + np.array([0.0, 9.99, 10.0, 19.99, 20.0, 40.0, 49.99, 50.0])
    assert outage_mask(t, 100.0, 30.0, 10.0).tolist() == [False, False, True, True, False, True, True, False]


def test_params_files_round_trip_and_refuse_nonsense(tmp_path: Path) -> None:
    params = Params(
        OdometryParams(0.95, 0.9, 0.23, math.radians(1.5), 0.02, -0.07),
        Noise((0.01, 0.01, 0.03), (0.01, 0.01, 0.02)),
        QMode.TIME,
        0.06,
        0.02,
    )
    path = tmp_path / "p.toml"
    write_params(path, params, "fitted\non robot 1")
    back = read_params(path)
    assert back.odometry.lag_s == pytest.approx(0.23) and back.odometry.heading_offset_rad == pytest.approx(
        math.radians(1.5)
    )
    assert back.noise == params.noise and back.q_mode == "time"
    assert (back.q_turn, back.q_drive, back.odometry.turn_per_m, back.odometry.speed_per_turn) == (
        0.06,
        0.02,
        0.02,
        -0.07,
    )
    bad = tmp_path / "bad.toml"
    bad.write_text("[odometry]\nspeed = 1\n")
    with pytest.raises(
        ParamsError,
        match=r"\[odometry\] takes heading_offset_deg, lag_s, speed_per_turn, speed_scale, turn_per_m, turn_scale",
    ):
        read_params(bad)
    bad.write_text("[filter]\nq = [1, 2]\n")
    with pytest.raises(ParamsError, match="q must be a positive number at most 1000, or a list of three"):
        read_params(bad)


def test_the_gate_gives_way_to_measurements_that_agree_with_each_other() -> None:
    # still robot; the mocap jumps by 1 m at t = 2 s and stays there (the estimate, not the sensor, is wrong)
    odometry = Odometry(np.array([0.0]), np.array([0.0]), np.array([0.0]))
    t = np.arange(0.0, 5.0, 0.1)
    z = np.zeros((len(t), 3))
    z[t >= 2.0, 0] = 1.0
    config = FilterConfig(noise=Noise.uniform(0.001, 0.01))
    for run in (run_batch, run_ordered):
        result, events = run(odometry, Trajectory(t, z), config)
        jump = int(np.flatnonzero(t >= 2.0)[0])
        assert result.status[jump : jump + 3].tolist() == [Status.REJECTED, Status.REJECTED, Status.RESET]
        assert result.x[jump + 2, 0] == 1.0 and result.x[-1, 0] == pytest.approx(1.0, abs=1e-9)
        assert any("re-started at the measurement after 3 rejections" in e.text for e in events)
    never = FilterConfig(noise=Noise.uniform(0.001, 0.01), reset_after=0)
    result, _ = run_batch(odometry, Trajectory(t, z), never)
    assert result.x[-1, 0] == pytest.approx(0.0, abs=1e-9)  # without it the filter stays lost


@needs_mrclam
def test_mrclam_replay_inputs() -> None:
    mocap = SyntheticMocap(rate_hz=1.0, noise=(0.01, math.radians(1.0)), outage=(30.0, 10.0), seed=4)
    data = mrclam_input(MRCLAM, 3, mocap)
    t_cmd, v, w = read_odometry(MRCLAM / "Robot3_Odometry.dat")
    assert len(np.unique(t_cmd)) == len(t_cmd)  # duplicate stamps dropped
    back_v, back_w = unicycle_of_wheel_speeds(data.odometry.left_rad_s, data.odometry.right_rad_s)
    assert back_v == pytest.approx(v, abs=1e-12) and back_w == pytest.approx(w, abs=1e-12)
    meas = data.measurements
    assert not outage_mask(meas.t_s, float(t_cmd[0]), 30.0, 10.0).any()
    steps = np.diff(meas.t_s)
    assert np.median(steps) == pytest.approx(1.0, abs=0.02)  # decimated to 1 Hz
    truth = data.truth
    assert truth is not None
    true = np.column_stack([np.interp(meas.t_s, truth.t_s, truth.pose[:, i]) for i in range(2)])
    error = meas.pose[:, :2] - true
    assert error.std() == pytest.approx(0.01, rel=0.1)  # σ 1 cm
    again = mrclam_input(MRCLAM, 3, mocap)
    assert np.array_equal(again.measurements.pose, meas.pose)  # seeded


@needs_mrclam
def test_mrclam_replay_calibrate_and_replay_with_the_params(tmp_path: Path) -> None:
    run, fitted, calibrated = tmp_path / "r1.rrd", tmp_path / "p.toml", tmp_path / "r1c.rrd"
    common = [
        str(MRCLAM),
        "--format",
        "mrclam",
        "--robot-id",
        "1",
        "--mocap-rate",
        "1",
        "--vicon-noise",
        "0.01,1",
        "--vicon-outage",
        "30,10",
    ]
    result = invoke_rollo(["replay", *common, "-o", str(run)])
    assert result.returncode == 0, result.stderr
    recording = read_recording(run)
    t_true = read_groundtruth(MRCLAM / "Robot1_Groundtruth.dat").t_s
    assert recording.rows(paths.TRUTH_POSE) == len(t_true)  # the full-rate Vicon kept as the truth
    assert recording.rows(paths.WHEEL_SPEEDS) == len(read_odometry(MRCLAM / "Robot1_Odometry.dat")[0])
    # clipped and whole ellipses alternate in this run: their rows must still be in time order;
    # q = r = 0.1 on 1 cm mocap is mistuned, and check says so (its one failure) and names the fix
    assert "the filter is mistuned (NEES mean" in result.stdout
    checked = invoke_rollo(["check", str(run)])
    assert checked.returncode == 1 and " 1 failed" in checked.stdout.splitlines()[0], checked.stdout
    failed = [line for line in checked.stdout.splitlines() if line.lstrip().startswith("FAIL")]
    assert len(failed) == 1 and failed[0].split()[1:3] == ["nis", "band"], failed
    assert f"fit its noise with `rollo calibrate {run} -o params.toml`" in failed[0]
    result = invoke_rollo(["calibrate", str(run), "-o", str(fitted), "--fraction", "0.5"])
    assert result.returncode == 0, result.stderr
    params = read_params(fitted)
    assert 0.15 < params.odometry.lag_s < 0.35  # the robots lag their commands by about 0.2 s
    assert 0.85 < params.odometry.turn_scale < 1.0 and 0.95 < params.odometry.speed_scale < 1.1
    assert -0.1 < params.odometry.speed_per_turn < -0.04  # about 70 mm/s slower per rad/s of turn
    assert abs(params.odometry.heading_offset_rad) < math.radians(0.3)  # Vicon is the mocap here
    assert params.noise is not None and params.noise.r[0] == pytest.approx(0.01, rel=0.15)
    assert "consistency (NEES), the given Q → fitted: mean" in result.stdout
    result = invoke_rollo(["replay", *common, "--params", str(fitted), "-o", str(calibrated)])
    assert result.returncode == 0, result.stderr
    assert "mistuned" not in result.stdout  # calibrated: NEES and NIS inside their bands
    checked = invoke_rollo(["check", str(calibrated)])
    assert checked.returncode == 0 and " 0 failed" in checked.stdout.splitlines()[0], checked.stdout
    before = invoke_rollo(["eval", str(run), "--json", "--no-series"])
    after = invoke_rollo(["eval", str(calibrated), "--json", "--no-series"])
    import json

    def ape(report: str, part: str) -> float:
        rows = json.loads(report)["errors"]
        return float(
            next(r["rmse"] for r in rows if (r["subject"], r["metric"], r["part"]) == ("estimate", "ape", part))
        )

    # robot 1, fitted on the first half: about 37 → 21 mm and 2.9° → 2.5° rms over the whole run
    assert ape(after.stdout, "translation_m") < 0.7 * ape(before.stdout, "translation_m")
    assert ape(after.stdout, "rotation_rad") < 0.9 * ape(before.stdout, "rotation_rad")


def test_calibrate_recovers_rollos_umbmark_errors_from_a_square_run(tmp_path: Path) -> None:
    run, fitted = tmp_path / "square.rrd", tmp_path / "p.toml"
    made = invoke_rollo(
        [
            "square",
            "--order",
            "2",
            "--radius-ratio",
            "1.02",
            "--axle-length",
            "0.022",
            "--wheel-noise",
            "0",
            "-o",
            str(run),
        ]
    )
    assert made.returncode == 0, made.stderr
    result = invoke_rollo(["calibrate", str(run), "-o", str(fitted)])
    assert result.returncode == 0, result.stderr
    params = read_params(fitted)
    ratio, axle = params.odometry.rollo_wheels()
    assert ratio == pytest.approx(1.02, abs=2e-4) and axle == pytest.approx(0.022, abs=2e-5)
    assert params.odometry.speed_scale == pytest.approx(1.0, abs=1e-3) and abs(params.odometry.lag_s) < 0.005
    assert abs(params.odometry.speed_per_turn) < 1e-4  # the simulated Rollo loses no speed in turns
    assert "wheel radius ratio E_d 1.0200, effective axle length 22.00 mm" in result.stdout
    assert result.stderr.splitlines() == [  # off a terminal: the progress once, then the final count
        "tuning the noise (882 filter runs) | 0 done",
        "tuning the noise (882 filter runs) | 882 done",
    ]


EKF_RUNS = DATASETS / "rollo_2016" / "ekf_runs_280216"


@pytest.mark.skipif(not EKF_RUNS.is_dir(), reason=f"the 2016 EKF runs not found at {EKF_RUNS}")
def test_calibrate_on_a_2016_run_where_the_robot_stood_still_is_a_one_line_error(tmp_path: Path) -> None:
    run = tmp_path / "03.rrd"
    made = invoke_rollo(["replay", str(EKF_RUNS / "03fL12R19-EKF-q0-1-r100wrttime.csv"), "-o", str(run)])
    assert made.returncode == 0, made.stderr
    result = invoke_rollo(["calibrate", str(run), "-o", str(tmp_path / "p.toml")])
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        "rollo calibrate: error: the reference moved 0 mm where the commands ask for 723 mm: the robot did not move"
        " (or the mocap is not on it), nothing to fit"
    ]
    assert not (tmp_path / "p.toml").exists()


def test_calibrate_with_a_truth_file_it_cannot_read_is_an_error(tmp_path: Path) -> None:
    run, truth = tmp_path / "square.rrd", tmp_path / "one.tum"
    assert invoke_rollo(["square", "--forward-time", "2", "--turn-time", "1", "-o", str(run)]).returncode == 0
    truth.write_text("1 2 3 4 5 6 7 8\n")
    result = invoke_rollo(["calibrate", str(run), "-o", str(tmp_path / "p.toml"), "--truth", str(truth)])
    assert result.returncode == 1  # not a fit against the mocap instead
    assert result.stderr.strip() == (
        f"rollo calibrate: error: cannot read the truth file {truth}: a trajectory needs at least 2 poses,"
        " this file has 1"
    )


def test_the_mocap_noise_from_its_own_jitter() -> None:
    """Without a truth R comes from second differences of the mocap: a 0.1 m/s circle sampled at
    25 Hz with σ 0.5 mm / 0.2° and 10 % of the samples lost gives it back within 5 %."""
    from rollo.filter.fit import measurement_noise_from_jitter

    rng = np.random.default_rng(3)
    t = np.arange(0.0, 120.0, 0.04)
    heading = 0.3 * t
    true = np.column_stack([np.sin(heading) / 3.0, (1.0 - np.cos(heading)) / 3.0, heading])
    sigma = np.array([0.0005, 0.0005, math.radians(0.2)])
    noisy = true + rng.normal(size=true.shape) * sigma
    kept = rng.random(len(t)) > 0.1
    assert measurement_noise_from_jitter(Trajectory(t[kept], noisy[kept])) == pytest.approx(sigma, rel=0.05)


def test_calibrate_without_a_truth_takes_r_from_the_mocap(tmp_path: Path) -> None:
    """A square run calibrated against its mocap alone (as in the lab): R is the simulator's
    mocap noise (0.5 mm, 0.2°, the defaults), not the filter's default 0.1."""
    from rollo.mocap.preprocess import preprocess
    from rollo.record.inputs import recorded_mocap, recorded_odometry
    from rollo.run.calibrate import calibrate_arrays

    run = tmp_path / "square.rrd"
    assert invoke_rollo(["square", "--order", "1", "-o", str(run)]).returncode == 0
    recording = read_recording(run)
    odometry, mocap = recorded_odometry(recording), recorded_mocap(recording)
    assert odometry is not None and mocap is not None
    measurements = preprocess(mocap.t_s, mocap.pose, rate_hz=25.0)
    window = (float(measurements.t_s[0]), float(measurements.t_s[-1]))
    base = FilterConfig(noise=Noise.uniform(0.1, 0.1), grid_s=0.1)
    result = calibrate_arrays(odometry, measurements, None, window, base, "the mocap")
    assert result.params.noise is not None
    assert result.params.noise.r == pytest.approx((0.0005, 0.0005, math.radians(0.2)), rel=0.15)
    assert "R (std, from the mocap's jitter): x 0.5 mm" in result.report()


def test_calibrate_smooth_refines_q_for_the_smoother_and_writes_it(tmp_path: Path) -> None:
    run, fitted = tmp_path / "gaps.rrd", tmp_path / "p.toml"
    made = invoke_rollo(
        [
            "square",
            "--leg-length",
            "0.5",
            "--radius-ratio",
            "1.02",
            "--mocap-outage",
            "5,4",
            "--mocap-noise",
            "0.005",
            "-o",
            str(run),
        ]
    )
    assert made.returncode == 0, made.stderr
    result = invoke_rollo(["calibrate", str(run), "--smooth", "-o", str(fitted)])
    assert result.returncode == 0, result.stderr
    line = next(x for x in result.stdout.splitlines() if x.startswith("  for the smoother: "))
    found = re.fullmatch(
        r"  for the smoother: Q x/y ([0-9.]+) mm per √s, per √rad turned ([0-9.]+)°; smoothed position RMSE in the"
        r" mocap's gaps \(([0-9]+) rows\) ([0-9.]+) → ([0-9.]+) mm, NEES inside the band ([0-9.]+) → ([0-9.]+) %"
        r" \(15 smoother runs\)",
        line,
    )
    assert found is not None, line
    q_mm, q_turn_deg, gap_rows, before_mm, after_mm, _, inside_after = map(float, found.groups())
    assert gap_rows > 50  # 4 s at the 25 Hz preprocessor rate, less the timeout
    assert after_mm <= before_mm and inside_after >= 90.0
    params = read_params(fitted)
    assert params.noise is not None
    assert params.noise.q[0] * 1e3 == pytest.approx(q_mm, abs=0.05)
    assert math.degrees(params.q_turn) == pytest.approx(q_turn_deg, abs=0.005)
    assert "(fraction 1, --smooth)" in fitted.read_text()


def test_calibrate_smooth_without_a_truth_is_a_one_line_error() -> None:
    from rollo.run.calibrate import CalibrationError, calibrate_arrays

    t = np.arange(0.0, 20.0, 0.04)
    odometry = Odometry(t, np.full(len(t), 9.53), np.full(len(t), 9.53))
    v = 9.53 * 0.0076
    measurements = Trajectory(t, np.column_stack([v * t, np.zeros(len(t)), np.zeros(len(t))]))
    with pytest.raises(CalibrationError, match=r"^--smooth tunes Q against a truth, and this run has none"):
        calibrate_arrays(
            odometry, measurements, None, (0.0, 20.0), FilterConfig(noise=Noise.uniform(0.1, 0.1)), smooth=True
        )


def test_calibrate_pools_several_runs_of_one_robot(tmp_path: Path) -> None:
    """Two closed-loop squares of one simulated Rollo (E_d 1.02, 22 mm axle), one each way, fitted
    together: its two UMBmark errors come back."""
    robot = ["--radius-ratio", "1.02", "--axle-length", "0.022", "--wheel-noise", "0"]
    runs = tmp_path / "runs"
    runs.mkdir()
    for order, seed in ((1, 1), (2, 2)):
        square = ["square", "--order", str(order), "--leg-length", "0.6", *robot, "--sim-seed", str(seed)]
        made = invoke_rollo([*square, "-o", str(runs / f"square{order}.rrd")])
        assert made.returncode == 0, made.stderr
    pooled = invoke_rollo(["calibrate", str(runs), "-o", str(tmp_path / "pooled.toml")])
    assert pooled.returncode == 0, pooled.stderr
    ratio, axle = read_params(tmp_path / "pooled.toml").odometry.rollo_wheels()
    assert ratio == pytest.approx(1.02, abs=2e-4) and axle == pytest.approx(0.022, abs=2e-5)
    lines = pooled.stdout.splitlines()
    assert "against the recorded truth (2 runs pooled)" in lines[0]
    each = lines[lines.index("  each run under the pooled fit (2 runs):") + 1 :][:2]
    assert [line.split()[0] for line in each] == [str(runs / "square1.rrd"), str(runs / "square2.rrd")]
    assert all(
        re.search(r"windows, residual forward [0-9.]+ → [0-9.]+ mm, heading [0-9.]+ → [0-9.]+°$", x) for x in each
    )
    assert (
        pooled.stderr.splitlines()[-1] == "tuning the noise (882 filter runs × 2 recordings) | 882 done"
    )  # the final count
    refused = invoke_rollo(["calibrate", str(runs), "--smooth", "-o", str(tmp_path / "p.toml")])
    assert refused.returncode == 2 and "--smooth tunes one run's smoother" in refused.stderr


@needs_mrclam
def test_a_run_pooled_with_a_copy_of_itself_fits_what_it_fits_alone(tmp_path: Path) -> None:
    """The same least squares twice over and the same NEES samples twice over: the same
    parameters (MRCLAM robot 1, whose commands excite every term well past its threshold)."""
    run, copy = tmp_path / "r1.rrd", tmp_path / "copy.rrd"
    replay = ["replay", str(MRCLAM), "--format", "mrclam", "--robot-id", "1", "--mocap-rate", "1", "-o", str(run)]
    assert invoke_rollo(replay).returncode == 0
    copy.write_bytes(run.read_bytes())
    alone = invoke_rollo(["calibrate", str(run), "-o", str(tmp_path / "alone.toml")])
    twice = invoke_rollo(["calibrate", str(run), str(copy), "-o", str(tmp_path / "twice.toml")])
    assert alone.returncode == 0 and twice.returncode == 0, twice.stderr

    def values(path: Path) -> list[str]:
        return [line for line in path.read_text().splitlines() if line and not line.startswith("#")]

    assert values(tmp_path / "twice.toml") == values(tmp_path / "alone.toml")
    assert "(2 runs pooled)" in twice.stdout


def test_calibrate_on_two_processes_fits_the_same(tmp_path: Path) -> None:
    run = tmp_path / "square.rrd"
    made = invoke_rollo(["square", "--leg-length", "0.4", "--radius-ratio", "1.02", "-o", str(run)])
    assert made.returncode == 0, made.stderr
    one = invoke_rollo(["calibrate", str(run), "-o", str(tmp_path / "one.toml"), "-j", "1"])  # no worker: in process
    two = run_rollo(["calibrate", str(run), "-o", str(tmp_path / "two.toml"), "--jobs", "2"])
    assert one.returncode == 0 and two.returncode == 0, two.stderr
    assert one.stdout.replace("one.toml", "X") == two.stdout.replace("two.toml", "X")
    assert (tmp_path / "one.toml").read_text() == (tmp_path / "two.toml").read_text()
    # pooled, the grid over both runs: this process and a worker started while the runs are read
    second = tmp_path / "square2.rrd"
    made = invoke_rollo(
        ["square", "--leg-length", "0.4", "--radius-ratio", "1.02", "--sim-seed", "2", "-o", str(second)]
    )
    assert made.returncode == 0, made.stderr
    pooled_one = invoke_rollo(["calibrate", str(run), str(second), "-o", str(tmp_path / "p1.toml"), "-j", "1"])
    pooled_two = run_rollo(["calibrate", str(run), str(second), "-o", str(tmp_path / "p2.toml"), "--jobs", "2"])
    assert pooled_one.returncode == 0 and pooled_two.returncode == 0, pooled_two.stderr
    assert "(2 runs pooled)" in pooled_one.stdout
    assert pooled_one.stdout.replace("p1.toml", "X") == pooled_two.stdout.replace("p2.toml", "X")
    assert (tmp_path / "p1.toml").read_text().replace("p1.toml", "X") == (tmp_path / "p2.toml").read_text().replace(
        "p2.toml", "X"
    )
    both = invoke_rollo(
        ["calibrate", str(run), "-o", str(tmp_path / "p.toml"), "-j", "2", "--scheduler", "tcp://127.0.0.1:9"]
    )
    assert both.returncode == 2 and "give --jobs or --scheduler, not both" in both.stderr


def test_calibrate_on_a_dask_cluster_on_loopback_fits_the_same(tmp_path: Path) -> None:
    """The noise grid's jobs on a two-worker LocalCluster (127.0.0.1): the same report and file
    as one process."""
    distributed = pytest.importorskip("distributed", reason="--scheduler needs Dask's distributed (the test extra)")
    run = tmp_path / "square.rrd"
    made = invoke_rollo(["square", "--leg-length", "0.4", "--radius-ratio", "1.02", "-o", str(run)])
    assert made.returncode == 0, made.stderr
    local = invoke_rollo(["calibrate", str(run), "-o", str(tmp_path / "local.toml")])
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        remote = run_rollo(
            ["calibrate", str(run), "-o", str(tmp_path / "remote.toml"), "--scheduler", address], timeout_s=180.0
        )
    assert local.returncode == 0 and remote.returncode == 0, remote.stderr
    assert remote.stdout.replace("remote.toml", "X") == local.stdout.replace("local.toml", "X")
    assert (tmp_path / "remote.toml").read_text() == (tmp_path / "local.toml").read_text()

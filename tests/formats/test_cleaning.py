"""No silent wrong results from bad input (issue 23, items 9 and 10): rows that are not numbers and
stamps far from the rest are dropped and told, clocks that do not meet are refused, noise past
any robot's is a one-line error, and no work grows with a span a bad stamp makes up."""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from rollo.formats.cleaning import clean_stream, finite_rows, overlap_s, stamp_outliers, usable_covariances
from rollo.formats.rosbag import PoseStream, TwistStream, write_bag
from rollo.formats.tum import read_tum
from rollo.mocap.preprocess import preprocess
from rollo.numerics.trajectory import Trajectory
from rollo.record.reader import read_recording
from tests.conftest import DATASETS, invoke_rollo

EKF_RUN = DATASETS / "rollo_2016" / "ekf_runs_280216" / "01F19-EKF-q0-1-r0-1wrttime.csv"
START_S = 1.7e9  # a bag's clock: seconds since the epoch


def test_rows_that_are_not_numbers_and_covariances_that_are_not_ones() -> None:
    t = np.array([0.0, 1.0, np.nan, 3.0, 4.0])
    pose = np.array([[0, 0, 0], [1, np.inf, 0], [2, 0, 0], [3, 0, 0], [4, 0, np.nan]], dtype=float)
    assert finite_rows(t, pose).tolist() == [True, False, False, True, False]
    good = np.eye(3) * 1e-4
    covariances = np.stack([good, good * np.nan, -good, good * 1e11, good])
    assert usable_covariances(covariances).tolist() == [True, False, False, False, True]


def test_a_stamp_far_from_the_rest_is_an_outlier_and_a_block_of_them_too() -> None:
    t = 1000.0 + np.arange(900) / 10.0  # a 90 s stream
    year = 365 * 86_400.0
    bad = t.copy()
    bad[-1] += year  # a line a year late
    bad[100] = 0.0  # a stamp of 0
    bad[200:400] += 4000.0  # a block of 200 (22 %) an hour off
    outliers = stamp_outliers(bad)
    assert np.flatnonzero(outliers).tolist() == [100, *range(200, 400), 899]
    assert not stamp_outliers(t).any()  # a clean stream keeps everything
    keep, dropped = clean_stream("measurements", bad, np.zeros((900, 3)))
    assert keep.sum() == 900 - 202 and dropped.far_stamps == 202
    assert overlap_s(np.array([0.0, 10.0]), np.array([20.0, 30.0])) == -10.0


def test_the_preprocessor_works_in_the_samples_not_in_the_span_a_stamp_makes_up() -> None:
    t = 1000.0 + np.arange(1200) / 120.0
    t[-1] += 1e6  # eleven days late: a tick grid over them is 25 million ticks
    poses = np.zeros((len(t), 3))
    tracemalloc.start()
    try:
        out = preprocess(t, poses)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    print(f"preprocessor with a stamp 1e6 s late: peak {peak / 1e6:.2f} MB")
    assert peak < 5e6
    assert len(out.t_s) == 251 and out.t_s[-1] < 1010.0  # 10 s at 25 Hz; no tick falls on the late one


def _bag(folder: Path, name: str, pose_t: np.ndarray, covariance: np.ndarray | None, spoil: int | None) -> Path:
    """A straight drive at 0.1 m/s for 5 s: control at 20 Hz, 50 poses (with covariance when
    given); ``spoil``: that pose is NaN."""
    t_cmd = START_S + np.arange(100) * 0.05
    x = 0.1 * (pose_t - START_S)
    pose = np.column_stack([x, np.zeros_like(x), np.zeros_like(x)])
    if spoil is not None:
        pose[spoil, 0] = np.nan
    bag = folder / name
    write_bag(
        bag,
        [
            TwistStream("/cmd_vel", t_cmd, np.full(100, 0.1), np.zeros(100)),
            PoseStream("/pose", Trajectory(pose_t, pose, covariance)),
        ],
    )
    return bag


@pytest.mark.parametrize("spoilt", ["nan pose", "nan covariance", "huge covariance"])
def test_one_bad_measurement_among_fifty_spoils_no_estimate(tmp_path: Path, spoilt: str) -> None:
    pose_t = START_S + 0.05 + np.arange(50) * 0.1
    covariance = np.repeat((np.eye(3) * 1e-4)[None], 50, axis=0)
    if spoilt == "nan covariance":
        covariance[20, 0, 0] = np.nan
    if spoilt == "huge covariance":
        covariance[20] *= 1e300
    bag = _bag(tmp_path, "b.bag", pose_t, covariance, 20 if spoilt == "nan pose" else None)
    out, tum = tmp_path / "out.rrd", tmp_path / "out.tum"
    done = invoke_rollo(
        ["replay", str(bag), "--control", "/cmd_vel", "--pose", "/pose", "-o", str(out), "--tum", str(tum)]
    )
    assert done.returncode == 0, done.stderr
    assert "b.bag: dropped 1 not finite numbers (NaN, inf, or a covariance that is not one) of 50 measurements" in (
        done.stderr + done.stdout
    )
    estimate = read_recording(out).estimate_rows().pose
    nan_rows = int(np.isnan(estimate).any(axis=1).sum())
    print(f"{spoilt}: {nan_rows} NaN rows of {len(estimate)}")
    assert nan_rows == 0 and len(estimate) > 40
    assert np.isfinite(read_tum(tum).pose).all()


@pytest.mark.slow
@pytest.mark.skipif(not EKF_RUN.exists(), reason=f"the dataset is not at {EKF_RUN}")
def test_one_nan_in_a_2016_run_is_dropped_and_told(tmp_path: Path) -> None:
    lines = EKF_RUN.read_text().splitlines()
    first_meas = next(i for i, line in enumerate(lines) if line.startswith("meas,"))
    fields = lines[first_meas + 10].split(",")
    fields[2] = "nan"
    lines[first_meas + 10] = ",".join(fields)
    spoilt = tmp_path / EKF_RUN.name
    spoilt.write_text("\n".join(lines) + "\n")
    tum = tmp_path / "est.tum"
    done = invoke_rollo(["replay", str(spoilt), "--tum", str(tum)])
    assert done.returncode == 0, done.stderr
    said = done.stdout + done.stderr
    assert "dropped 1 not finite numbers (NaN, inf, or a covariance that is not one) of 231 measurements" in said
    assert "nan mm" not in said
    assert np.isfinite(read_tum(tum).pose).all()


def test_clocks_that_do_not_meet_are_refused(tmp_path: Path) -> None:
    # every pose stamped 0 (a bag recorded without its clock), the control on the epoch
    bag = _bag(tmp_path, "zero.bag", np.zeros(50), None, None)
    done = invoke_rollo(["replay", str(bag), "--control", "/cmd_vel", "--pose", "/pose"])
    assert done.returncode == 1
    (line,) = done.stderr.strip().splitlines()
    assert line.startswith("rollo replay: error: zero.bag: the measurements (stamps 0..0 s) and the wheel speeds")
    assert line.endswith("do not meet in time: their clocks disagree")
    # the pose clock 4000 s after the control's
    bag = _bag(tmp_path, "apart.bag", START_S + 4000.0 + np.arange(50) * 0.1, None, None)
    done = invoke_rollo(["replay", str(bag), "--control", "/cmd_vel", "--pose", "/pose"])
    assert done.returncode == 1 and "do not meet in time: their clocks disagree" in done.stderr


def test_noise_past_any_robots_is_a_one_line_error(tmp_path: Path) -> None:
    done = invoke_rollo(["replay", str(EKF_RUN), "--q", "1e300"])
    assert done.returncode == 2
    assert "expected one or three positive numbers at most 1000, got '1e300'" in done.stderr
    params = tmp_path / "p.toml"
    params.write_text("[filter]\nq = 0.1\nr = 1e308\n")
    done = invoke_rollo(["replay", str(EKF_RUN), "--params", str(params)])
    assert done.returncode != 0 and done.stderr.count("\n") == 1, done.stderr
    assert "[filter] r must be a positive number at most 1000, or a list of three" in done.stderr
    assert math.isfinite(1e308)  # a finite number all the same: the bound is the point


MOCAP_LOG = DATASETS / "rollo_2016" / "mocap_logs" / "ros.T02V12.F1.230216.234303.csv"
MRCLAM = DATASETS / "MRCLAM" / "MRCLAM_Dataset6"


@pytest.mark.skipif(not MOCAP_LOG.exists(), reason=f"the dataset is not at {MOCAP_LOG}")
def test_a_stamp_of_0_in_a_2016_mocap_log_is_dropped_and_told(tmp_path: Path) -> None:
    # it tried to allocate 271 GiB: a tick grid from 1970 to 2016
    lines = MOCAP_LOG.read_text().splitlines()
    fields = lines[50].split(",")
    fields[0] = "0"
    lines[50] = ",".join(fields)
    spoilt = tmp_path / MOCAP_LOG.name
    spoilt.write_text("\n".join(lines) + "\n")
    done = invoke_rollo(["replay", str(spoilt)])
    assert done.returncode == 0, done.stderr
    said = done.stdout + done.stderr
    assert "dropped 1 stamped far from the rest (up to 16855 days off) of 1962 measurements" in said


@pytest.mark.slow
@pytest.mark.skipif(not MRCLAM.exists(), reason=f"the dataset is not at {MRCLAM}")
def test_a_truth_line_a_year_late_is_dropped_by_replay_and_eval(tmp_path: Path) -> None:
    folder = tmp_path / "mrclam"
    folder.mkdir()
    for source in MRCLAM.glob("Robot1_*.dat"):
        (folder / source.name).write_bytes(source.read_bytes())
    truth = folder / "Robot1_Groundtruth.dat"
    last = truth.read_text().rstrip("\n").splitlines()[-1].split()
    late = f"{float(last[0]) + 365 * 86_400:.3f} \t {' '.join(last[1:])}\n"
    truth.write_text(truth.read_text() + late)
    run = tmp_path / "run.rrd"
    done = invoke_rollo(["replay", str(folder), "-o", str(run)])
    assert done.returncode == 0, done.stderr
    line = "dropped 1 stamped far from the rest (up to 365 days off) of 49242 Vicon truth poses"
    assert line in done.stdout + done.stderr
    done = invoke_rollo(["eval", str(run), "--truth", str(truth), "--no-series"])
    assert done.returncode == 0, done.stderr
    assert "(dropped 1 stamped far from the rest (up to 365 days off) of 49242 poses)" in done.stdout

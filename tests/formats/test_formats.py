"""The 2016 EKF-run reader, wheel speeds worked back from odom, TUM files, ellipses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rollo.formats.rollo2016 import FormatError, noise_from_name, odometry_from_odom, read_ekf_run
from rollo.formats.tum import read_tum, write_tum
from rollo.numerics.trajectory import Trajectory
from rollo.record.ellipse import ellipse_polygons
from tests.conftest import DATASETS

EKF_RUNS = DATASETS / "rollo_2016" / "ekf_runs_280216"
needs_runs = pytest.mark.skipif(not EKF_RUNS.is_dir(), reason=f"2016 EKF runs not found at {EKF_RUNS}")


@pytest.mark.parametrize(
    ("name", "q", "r"),
    [
        ("01F19-EKF-q0-1-r0-1wrttime.csv", 0.1, 0.1),
        ("03fL12R19-EKF-q0-1-r100wrttime.csv", 0.1, 100.0),
        ("05fL12R19-EKF-q1-r10wrttime.csv", 1.0, 10.0),
        ("05fL19R12-EKF-q-1-0-r10wrttime.csv", 1.0, 10.0),
        ("07fL12R19-EKF-q100-r10wrttime.csv", 100.0, 10.0),
        ("run.csv", None, None),
    ],
)
def test_noise_from_name(name: str, q: float | None, r: float | None) -> None:
    assert noise_from_name(name) == (q, r)


@needs_runs
@pytest.mark.parametrize(
    ("stem", "left", "right"),
    [
        ("05fL12R19-EKF-q1-r10wrttime", 11.77803783, 11.99827796),
        ("05fL19R12-EKF-q-1-0-r10wrttime", 11.97782072, 11.7195477),
    ],
)
def test_wheel_speeds_from_odom_are_the_lookup_table(stem: str, left: float, right: float) -> None:
    odometry = odometry_from_odom(read_ekf_run(EKF_RUNS / f"{stem}.csv").odom)
    assert np.median(odometry.left_rad_s) == pytest.approx(left, abs=2e-3)
    assert np.median(odometry.right_rad_s) == pytest.approx(right, abs=2e-3)


def test_odometry_inverts_the_prediction() -> None:
    # drive a known arc with the seed prediction, then work the wheel speeds back
    t = np.arange(6) * 0.1
    theta = 3.0 - 0.2 * np.arange(6)  # crosses +π: the reader unwraps
    theta_wrapped = np.remainder(theta + np.pi, 2 * np.pi) - np.pi
    x = np.cumsum(np.r_[0, 0.01 * np.cos(theta[:-1] - 0.1)])
    y = np.cumsum(np.r_[0, 0.01 * np.sin(theta[:-1] - 0.1)])
    odometry = odometry_from_odom(Trajectory(t, np.column_stack([x, y, theta_wrapped])))
    assert np.allclose(odometry.left_rad_s - odometry.right_rad_s, 0.2 * 0.0205 / (0.1 * 0.0076))
    assert np.allclose((odometry.left_rad_s + odometry.right_rad_s) / 2, 0.01 / (0.1 * 0.0076))


def test_bad_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(FormatError, match="not a rollo-ekf-run file"):
        read_ekf_run(bad)
    bad.write_text("series,t_rel_s,x_m,y_m,theta_rad\nekf,0,1,2,x\n")
    with pytest.raises(FormatError, match=r"bad.csv:2: not a number"):
        read_ekf_run(bad)


def test_tum_round_trip(tmp_path: Path) -> None:
    t = np.array([0.5, 0.6, 0.7])
    theta = np.array([0.1, 3.1, -2.0])
    write_tum(tmp_path / "est.txt", Trajectory(t, np.column_stack([[1.0, 2.0, 3.0], [-1.0, 0.0, 1.0], theta])))
    line = (tmp_path / "est.txt").read_text().splitlines()[0].split()
    assert len(line) == 8 and line[3:6] == ["0.000000000"] * 3
    written = read_tum(tmp_path / "est.txt")
    t2, x2, y2, th2 = written.t_s, written.pose[:, 0], written.pose[:, 1], written.theta
    assert t2 == pytest.approx(t) and x2 == pytest.approx([1, 2, 3]) and y2 == pytest.approx([-1, 0, 1])
    assert th2 == pytest.approx(theta, abs=1e-8)


def test_ellipse_polygons() -> None:
    centres = np.array([[1.0, 2.0], [0.0, 0.0]])
    cov = np.array([[[0.04, 0.0], [0.0, 0.04]], [[0.09, 0.0], [0.0, 0.01]]])
    polygons = ellipse_polygons(centres, cov, k_sigma=2.0, points=8)
    assert polygons.shape == (2, 9, 2)
    assert np.allclose(np.hypot(*(polygons[0] - centres[0]).T), 0.4)  # 2σ of σ = 0.2
    assert np.allclose(polygons[0, 0], polygons[0, -1])  # closed
    assert np.abs(polygons[1, :, 0]).max() == pytest.approx(0.6)  # 2 × 0.3 along x
    assert np.abs(polygons[1, :, 1]).max() == pytest.approx(0.2, abs=1e-9)  # 2 × 0.1 along y


MOCAP_LOGS = DATASETS / "rollo_2016" / "mocap_logs"


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("ros.T02V12.F1.230216.234303", "7C 55 11"),
        ("ros.T31V56.B9.240216.055807", "7D 62 24"),
        ("ros.T07R.R0.230216.235520", "7F 50 10"),
        ("ros.T10L.L0.230216.235846", "7E 50 10"),
        ("ros.T41VL31VR38.f5-4.240216.060346", "7C 5F 1A"),  # the suffix wins: 38/31
        ("ros.T20VL12VR19.f1-2.240216.055158", "7C 55 25"),
        ("16.02.12_OSR1v1CW", None),
    ],
)
def test_command_from_a_mocap_log_name(name: str, expected: str | None) -> None:
    from rollo.formats.rollo2016 import command_from_name

    command = command_from_name(name)
    assert (command.hex(" ").upper() if command else None) == expected


def test_parse_command() -> None:
    from rollo.formats.rollo2016 import parse_command

    assert parse_command("forward:12/19") == bytes.fromhex("7C 55 25")
    assert parse_command("backward:56") == bytes.fromhex("7D 62 24")
    assert parse_command("left") == bytes.fromhex("7E 50 10")
    with pytest.raises(FormatError, match="bad command"):
        parse_command("sideways")
    with pytest.raises(FormatError, match="13 % is not a Rollo speed level"):
        parse_command("forward:13")


@pytest.mark.slow
@pytest.mark.skipif(not MOCAP_LOGS.is_dir(), reason=f"2016 mocap logs not found at {MOCAP_LOGS}")
def test_replay_a_mocap_log(tmp_path: Path) -> None:
    from tests.conftest import invoke_rollo

    log = MOCAP_LOGS / "ros.T02V12.F1.230216.234303.csv"
    tum = tmp_path / "est.txt"
    result = invoke_rollo(
        ["replay", str(log), "--format", "rollo-mocap-log", "--mocap-yaw-offset", "159", "--tum", str(tum)]
    )
    assert result.returncode == 0, result.stderr
    assert "timing ordered" in result.stdout
    written = read_tum(tum)
    t, x, y = written.t_s, written.pose[:, 0], written.pose[:, 1]
    assert len(t) > 1000 and np.all(np.diff(t) > 0)
    table = np.loadtxt(log, delimiter=",", skiprows=1)
    # the estimate stays with the mocap (r = 0.1 m is loose, so within a few centimetres)
    near = np.hypot(x - np.interp(t, table[:, 0], table[:, 1]), y - np.interp(t, table[:, 0], table[:, 2]))
    assert np.median(near) < 0.05
    bad = invoke_rollo(["replay", str(MOCAP_LOGS / "16.02.12_OSR1v1CW.csv"), "--format", "rollo-mocap-log"])
    assert bad.returncode == 1 and len(bad.stderr.strip().splitlines()) == 1


@needs_runs
def test_a_2016_input_holds_its_wheel_speeds_once_and_restamps_them_for_the_seed_policy() -> None:
    """One copy of the speeds, held from their stamps; the seed policy's copy (stamped at the
    end of each interval, as the original's loop read them) is the same speeds at the odom's
    later stamps, bit for bit; the reference is the logged estimate, typed as such."""
    from rollo.formats.inputs import ekf_run_input

    path = EKF_RUNS / "05fL12R19-EKF-q1-r10wrttime.csv"
    run, data = read_ekf_run(path), ekf_run_input(path)
    at_end = odometry_from_odom(run.odom)
    assert np.array_equal(data.odometry.t_s, run.odom.t_s[:-1])
    assert np.array_equal(data.odometry.left_rad_s, at_end.left_rad_s)
    restamped = data.odometry_at_end()
    assert np.array_equal(restamped.t_s, at_end.t_s)
    assert np.array_equal(restamped.left_rad_s, at_end.left_rad_s)
    assert np.array_equal(restamped.right_rad_s, at_end.right_rad_s)
    assert data.reference is not None and data.reference.logged_estimate
    assert data.logged_estimate is not None and data.truth is None
    assert np.array_equal(data.logged_estimate.pose, run.ekf.pose)


def test_an_input_without_an_interval_end_gives_the_seed_policy_its_speeds_as_held() -> None:
    from rollo.formats.inputs import Reference, ReplayInput
    from rollo.numerics.timeseries import Odometry

    odometry = Odometry(np.array([0.0, 0.5]), np.array([1.0, 2.0]), np.array([1.0, 2.0]))
    truth = Trajectory(np.array([0.0, 1.0]), np.zeros((2, 3)))
    data = ReplayInput("x", odometry, truth, Reference(truth, "Vicon truth"))
    assert data.odometry_at_end() is odometry
    assert data.truth is truth and data.logged_estimate is None

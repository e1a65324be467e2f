"""The 2016 EKF-run reader, wheel speeds worked back from odom, TUM files, ellipses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rollo.formats.rollo2016 import FormatError, Series, noise_from_name, odometry_from_odom, read_ekf_run
from rollo.formats.tum import read_tum, write_tum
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
    odometry = odometry_from_odom(Series(t, np.column_stack([x, y, theta_wrapped])))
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
    write_tum(tmp_path / "est.txt", t, np.array([1.0, 2.0, 3.0]), np.array([-1.0, 0.0, 1.0]), theta)
    line = (tmp_path / "est.txt").read_text().splitlines()[0].split()
    assert len(line) == 8 and line[3:6] == ["0.000000000"] * 3
    t2, x2, y2, th2 = read_tum(tmp_path / "est.txt")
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

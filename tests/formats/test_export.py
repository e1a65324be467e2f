"""``rollo export`` (issue 14, item 4): a run as a ROS bag, read back with rosbags and with evo's
bag reader, against the run itself and its TUM export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2

from rollo.formats.rosbag import list_topics, read_control, read_poses
from rollo.formats.tum import read_tum
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.run.export import COMMAND, ESTIMATE, MOCAP, ODOMETRY, TRUTH
from tests.conftest import invoke_rollo, run_rollo


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A simulated square (its live estimate, truth, mocap), and its replay with a TUM export."""
    folder = tmp_path_factory.mktemp("export")
    square = folder / "sq.rrd"
    done = run_rollo(["square", "--order", "1", "--forward-time", "3", "--turn-time", "2", "-o", str(square)])
    assert done.returncode == 0
    run, tum = folder / "run.rrd", folder / "est.tum"
    done = run_rollo(["replay", str(square), "--format", "rrd", "-o", str(run), "--tum", str(tum)])
    assert done.returncode == 0, done.stderr
    return square, run, tum


@pytest.mark.parametrize("name", ["run.bag", "run.mcap", "run_bag"])
def test_a_run_exported_reads_back_as_the_run(replayed: tuple[Path, Path, Path], tmp_path: Path, name: str) -> None:
    run, _, _ = replayed
    bag = tmp_path / name
    done = invoke_rollo(["export", str(run), "-o", str(bag)])
    assert done.returncode == 0, done.stderr
    recording = read_recording(run)
    t_est, estimate = recording.estimate_rows()
    topics = {t.name: (t.msgtype, t.count) for t in list_topics(bag)}
    assert topics[ESTIMATE] == ("geometry_msgs/msg/PoseWithCovarianceStamped", len(t_est))
    assert topics[MOCAP][0] == topics[TRUTH][0] == "geometry_msgs/msg/PoseStamped"
    assert topics[COMMAND][0] == "geometry_msgs/msg/TwistStamped"
    # dead reckoning at the estimate's stamps while wheel speeds were recorded
    assert topics[ODOMETRY][0] == "nav_msgs/msg/Odometry" and 0.9 * len(t_est) < topics[ODOMETRY][1] <= len(t_est)
    back = read_poses(bag, ESTIMATE)
    assert back.t_s == pytest.approx(t_est, abs=1e-9)  # header stamps, to the nanosecond
    assert back.pose[:, :2] == pytest.approx(estimate[:, :2], abs=1e-12)
    assert np.allclose(np.angle(np.exp(1j * (back.pose[:, 2] - estimate[:, 2]))), 0.0, atol=1e-12)
    covariance = recording.scalar_rows(paths.ESTIMATE_COVARIANCE, 6)
    assert back.covariance is not None
    assert back.covariance[:, 0, 0] == pytest.approx(covariance[:, 0]) and back.covariance[:, 1, 2] == pytest.approx(
        covariance[:, 4]
    )
    t_cmd, v, _ = read_control(bag, COMMAND)
    assert len(t_cmd) == recording.rows(paths.WHEEL_SPEED_LEFT) and v.max() > 0.0
    assert invoke_rollo(["export", str(run), "-o", str(bag)]).returncode == 1  # exists: not replaced


def test_evo_reads_the_exported_estimate_as_the_tum_export(replayed: tuple[Path, Path, Path], tmp_path: Path) -> None:
    from evo.tools import file_interface

    _, run, tum = replayed
    t_tum, x_tum, y_tum, _ = read_tum(tum)
    for name, reader_type in (("run.bag", Reader1), ("run_bag", Reader2)):
        bag = tmp_path / name
        assert invoke_rollo(["export", str(run), "-o", str(bag)]).returncode == 0
        with reader_type(bag) as reader:
            trajectory = file_interface.read_bag_trajectory(reader, ESTIMATE)
        assert trajectory.timestamps == pytest.approx(t_tum, abs=1e-6)  # TUM keeps microseconds
        assert trajectory.positions_xyz[:, 0] == pytest.approx(x_tum, abs=1e-6)
        assert trajectory.positions_xyz[:, 1] == pytest.approx(y_tum, abs=1e-6)


def test_export_refuses_what_it_cannot_write(replayed: tuple[Path, Path, Path], tmp_path: Path) -> None:
    run, _, _ = replayed
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "run.txt")])
    assert done.returncode == 1 and "a bag is a .bag, a .mcap or a folder" in done.stderr
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "nowhere" / "run.bag")])
    assert done.returncode == 1 and "does not exist" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []

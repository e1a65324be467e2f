"""ROS bags in (issue 14, item 3): ROS 1 and ROS 2 bags through rosbags, the control mapped onto
the wheel model as MRCLAM's is, header stamps as the time, one-line errors."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from rollo.formats.mrclam import read_groundtruth, read_odometry, robot_files
from rollo.formats.rosbag import RosbagError, list_topics, read_control, read_poses
from rollo.mocap.preprocess import preprocess
from rollo.record import paths
from rollo.record.reader import read_recording
from tests.conftest import DATASETS, invoke_rollo

BAGS = DATASETS / "ros_bags"
MRCLAM = DATASETS / "MRCLAM" / "MRCLAM_Dataset6"
STORE = get_typestore(Stores.ROS2_HUMBLE)
#: The part of MRCLAM robot 1 written as a bag (s from its first command): enough to drive, fast to write.
BAG_SPAN_S = 120.0


def _needs(path: Path) -> None:
    if not path.exists():
        pytest.skip(f"the dataset is not at {path}")


def _header(t_s: float, frame: str) -> Any:
    sec = math.floor(t_s)
    stamp = STORE.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=round((t_s - sec) * 1e9) % 1_000_000_000)
    return STORE.types["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)


def _pose_stamped(t_s: float, x: float, y: float, yaw: float) -> Any:
    types = STORE.types
    pose = types["geometry_msgs/msg/Pose"](
        position=types["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
        orientation=types["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2)),
    )
    return types["geometry_msgs/msg/PoseStamped"](header=_header(t_s, "world"), pose=pose)


def _twist_stamped(t_s: float, v: float, w: float) -> Any:
    types = STORE.types
    vector = types["geometry_msgs/msg/Vector3"]
    twist = types["geometry_msgs/msg/Twist"](linear=vector(x=v, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=w))
    return types["geometry_msgs/msg/TwistStamped"](header=_header(t_s, "base_link"), twist=twist)


def write_mrclam_bag(folder: Path, robot_id: int = 1) -> Path:
    """MRCLAM robot ``robot_id``'s first :data:`BAG_SPAN_S` as a ROS 2 bag: the commands as
    TwistStamped, its Vicon decimated to 1 Hz as PoseStamped (the measurements), the full-rate
    Vicon as PoseStamped (the truth); receive times 0.2 s after the header stamps."""
    odometry_file, truth_file = robot_files(MRCLAM, robot_id)
    t, v, w = read_odometry(odometry_file)
    truth_rows = read_groundtruth(truth_file)
    t_true, truth = truth_rows.t_s, truth_rows.pose
    end = float(t[0]) + BAG_SPAN_S
    one_hz = preprocess(t_true, truth, rate_hz=1.0)
    bag = folder / "mrclam_bag"
    with Writer2(bag, version=9) as writer:
        topics = {
            "/cmd_vel": "geometry_msgs/msg/TwistStamped",
            "/mocap/pose": "geometry_msgs/msg/PoseStamped",
            "/vicon/pose": "geometry_msgs/msg/PoseStamped",
        }
        connections = {name: writer.add_connection(name, kind, typestore=STORE) for name, kind in topics.items()}
        rows: list[tuple[float, str, object]] = []
        rows += [(ti, "/cmd_vel", _twist_stamped(ti, vi, wi)) for ti, vi, wi in zip(t, v, w, strict=True) if ti < end]
        rows += [
            (ti, "/mocap/pose", _pose_stamped(ti, *p))
            for ti, p in zip(one_hz.t_s, one_hz.pose, strict=True)
            if ti < end
        ]
        rows += [(ti, "/vicon/pose", _pose_stamped(ti, *p)) for ti, p in zip(t_true, truth, strict=True) if ti < end]
        for t_s, topic, msg in sorted(rows, key=lambda row: row[0]):
            kind = topics[topic]
            writer.write(connections[topic], round((t_s + 0.2) * 1e9), STORE.serialize_cdr(msg, kind))
    return bag


@pytest.mark.slow
def test_a_bag_of_mrclam_gives_the_mrclam_estimate(tmp_path: Path) -> None:
    _needs(MRCLAM)
    bag = write_mrclam_bag(tmp_path)
    from_bag, from_folder = tmp_path / "bag.rrd", tmp_path / "folder.rrd"
    done = invoke_rollo(["replay", str(bag), "--control", "/cmd_vel", "--pose", "/mocap/pose", "--truth", "/vicon/pose",
                      "--mocap-rate", "1", "-o", str(from_bag)])  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "against the truth (/vicon/pose)" in done.stdout
    done = invoke_rollo(["replay", str(MRCLAM), "--format", "mrclam", "--mocap-rate", "1", "-o", str(from_folder)])
    assert done.returncode == 0, done.stderr
    rows = read_recording(from_bag).estimate_rows()
    t_bag, x_bag = rows.t_s, rows.pose
    rows = read_recording(from_folder).estimate_rows()
    t_mr, x_mr = rows.t_s, rows.pose
    common, in_bag, in_mr = np.intersect1d(np.round(t_bag, 6), np.round(t_mr, 6), return_indices=True)
    assert len(common) > 10 * (BAG_SPAN_S - 5)  # the 0.1 s grid over the bag's span
    position = np.hypot(*(x_bag[in_bag, :2] - x_mr[in_mr, :2]).T)
    print(f"bag vs mrclam: {len(common)} rows, largest position difference {position.max() * 1e3:.2e} mm")
    assert position.max() < 1e-3  # within 1 mm (header stamps at ns: they agree to far below)


@pytest.mark.slow
def test_the_turtlebot_run_replays_on_its_odometry_and_amcl(tmp_path: Path) -> None:
    bag = BAGS / "nav2_turtlebot.mcap"
    _needs(bag)
    listed = invoke_rollo(["replay", str(bag), "--list"])
    assert listed.returncode == 0
    assert "/amcl_pose  geometry_msgs/msg/PoseWithCovarianceStamped  135 messages" in listed.stdout
    output = tmp_path / "tb.rrd"
    done = invoke_rollo(["replay", str(bag), "--control", "/odom", "--pose", "/amcl_pose", "--truth", "/amcl_pose",
                      "-o", str(output)])  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "r from each pose's covariance" in done.stdout
    # AMCL's pose is a localizer's estimate, not mocap: named so in what is said and drawn
    fused = "the truth is the fused pose estimate /amcl_pose: this measures the filter's lag, not its accuracy"
    assert fused in done.stdout and "mocap" not in done.stdout
    print(done.stdout)
    recording = read_recording(output)
    assert recording.settings["pose_source"] == "pose estimate /amcl_pose"
    legend = recording.column(paths.MAP_LEGEND, "Points3D:labels")[0]
    assert "pose estimate /amcl_pose" in legend and "mocap" not in " ".join(legend)
    names = recording.static[paths.MOCAP_POSE].column("SeriesLines:names").to_pylist()
    assert [n for n in names if n is not None] == [["pose estimate /amcl_pose"]]  # its heading's line
    t = recording.estimate_rows().t_s
    assert 924.0 < t[0] < 1030.0  # the header stamps (simulation time), not the bag's receive times
    # the sensor timeout of the pose topic's own rate (1.4 Hz: 1.07 s), not the 25 Hz mocap's
    # 0.5 s: 20 outages where AMCL was silent, not 110 (one between almost every two poses)
    assert recording.rows(paths.OUTAGE_BEGAN) == 20  # the 21st was the end's hold, drawn as one more
    assert recording.rows(paths.OUTAGE_ENDED) == 19  # the last runs to the end of the bag
    # eval, check and calibrate work on it
    scored = invoke_rollo(["eval", str(output)])
    assert scored.returncode == 0, scored.stderr
    assert fused in scored.stdout.splitlines()[0]  # as the replay said
    # one number: replay printed eval's APE, over the same rows (a 1.4 Hz truth is scored between
    # its samples: 947 of 1249 rows, not 220 at a 0.5 s gap)
    report = json.loads(invoke_rollo(["eval", str(output), "--json", "--no-series"]).stdout)
    ape = next(
        r for r in report["errors"] if (r["subject"], r["metric"], r["part"]) == ("estimate", "ape", "translation_m")
    )
    inside = next(r for r in report["errors"] if (r["subject"], r["metric"]) == ("estimate", "ape_in_outage"))
    figures = f"APE RMSE {ape['rmse'] * 1e3:.1f} mm, mean {ape['mean'] * 1e3:.1f} mm, max {ape['max'] * 1e3:.1f} mm,"
    said = f"estimate: {figures}"
    line = next(line for line in done.stdout.splitlines() if said in line)
    assert f"over {ape['n']}/1249 rows" in line and f"max {inside['max'] * 1e3:.1f} mm over {inside['n']} rows" in line
    assert ape["n"] > 900
    checked = invoke_rollo(["check", str(output)])  # q 0.1 against AMCL's own R: mistuned, said
    assert checked.returncode == 1 and " 1 failed" in checked.stdout.splitlines()[0], checked.stdout
    assert "FAIL nis band" in checked.stdout and "rollo calibrate" in checked.stdout
    fitted = invoke_rollo(["calibrate", str(output), "-o", str(tmp_path / "tb.toml")])
    assert fitted.returncode == 0, fitted.stderr


def test_amcl_covariance_is_each_measurements_r() -> None:
    bag = BAGS / "nav2_turtlebot.mcap"
    _needs(bag)
    poses = read_poses(bag, "/amcl_pose")
    assert poses.covariance is not None and poses.covariance.shape == (135, 3, 3)
    assert np.all(poses.covariance[:, 0, 0] > 0) and np.allclose(poses.covariance, poses.covariance.transpose(0, 2, 1))


@pytest.mark.parametrize("name", ["tf_example.bag", "tf_example"])
def test_tf_poses_from_ros1_and_ros2_bags_agree(name: str) -> None:
    bag = BAGS / name
    _needs(bag)
    poses = read_poses(bag, "/tf", ("odom", "base_footprint"))
    assert len(poses.t_s) == 517 and np.all(np.diff(poses.t_s) > 0)
    reference = read_poses(BAGS / "tf_example.bag", "/tf", ("odom", "base_footprint"))
    assert np.array_equal(poses.pose, reference.pose)


def test_bad_topics_are_one_line_errors(tmp_path: Path) -> None:
    bag = BAGS / "nav2_turtlebot.mcap"
    _needs(bag)
    cases = [
        (["--control", "/nope", "--pose", "/amcl_pose"], "no topic /nope for the control (the bag has: /amcl_pose"),
        (
            ["--control", "/amcl_pose", "--pose", "/amcl_pose"],
            "/amcl_pose is geometry_msgs/msg/PoseWithCovarianceStamped;",
        ),
        (["--control", "/odom", "--pose", "/tf"], "/tf is tf2_msgs/msg/TFMessage: give --tf PARENT:CHILD"),
        (["--control", "/odom", "--pose", "/tf", "--tf", "map:nowhere"], "/tf has no map → nowhere poses"),
        (["--pose", "/amcl_pose"], "a bag replay needs --control TOPIC"),
    ]
    for args, message in cases:
        done = invoke_rollo(["replay", str(bag), *args])
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 1 and len(lines) == 1 and message in lines[0], done.stderr
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(b"not a bag")
    with pytest.raises(RosbagError, match="not a readable ROS bag"):
        list_topics(garbage)


def test_an_empty_topic_and_a_ros1_twist_without_header(tmp_path: Path) -> None:
    bag = tmp_path / "twist.bag"
    twist_type = "geometry_msgs/msg/Twist"
    vector = STORE.types["geometry_msgs/msg/Vector3"]
    with Writer1(bag) as writer:
        twist = writer.add_connection("/cmd_vel", twist_type, typestore=STORE)
        writer.add_connection("/empty", "geometry_msgs/msg/PoseStamped", typestore=STORE)
        pose = writer.add_connection("/pose", "geometry_msgs/msg/PoseStamped", typestore=STORE)
        for k in range(5):
            msg = STORE.types[twist_type](linear=vector(x=0.1 * k, y=0.0, z=0.0), angular=vector(x=0.0, y=0.0, z=0.0))
            writer.write(twist, 1_000_000_000 * (10 + k), STORE.serialize_ros1(msg, twist_type))
            # the poses' header stamps run 100 s behind their receive times
            stamped = _pose_stamped(k - 90.0, 0.0, 0.0, 0.0)
            writer.write(pose, 1_000_000_000 * (10 + k), STORE.serialize_ros1(stamped, "geometry_msgs/msg/PoseStamped"))
    t, v, _w = read_control(bag, "/cmd_vel", header_offset_s=-100.0)
    assert t.tolist() == pytest.approx([-90.0, -89.0, -88.0, -87.0, -86.0])  # moved onto the header clock
    assert v.tolist() == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4])
    with pytest.raises(RosbagError, match="/empty has no messages"):
        read_poses(bag, "/empty")


def test_a_ros2_folder_with_mcap_storage(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin

    bag = tmp_path / "mcap_folder"
    kind = "geometry_msgs/msg/PoseStamped"
    with Writer2(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/mocap/pose", kind, typestore=STORE)
        for k in range(3):
            writer.write(
                connection, 5_000_000_000 + k, STORE.serialize_cdr(_pose_stamped(100.0 + k, k, 0.0, 0.5), kind)
            )
    assert sorted(p.suffix for p in bag.iterdir()) == [".mcap", ".yaml"]
    poses = read_poses(bag, "/mocap/pose")
    assert poses.t_s.tolist() == [100.0, 101.0, 102.0] and poses.pose[:, 2] == pytest.approx(0.5)


def test_mocap_rate_decimates_a_bag_s_pose_topic_keeping_each_covariance() -> None:
    """Issue 25, item 5: ``--mocap-rate`` on a bag publishes the preprocessor's latest pose per
    tick, each with its own stamp, pose and covariance; without it every pose is fused."""
    from rollo.formats.inputs import BagTopics, InputFormat
    from rollo.mocap.preprocess import decimated
    from rollo.run.replay import ReplaySettings, load_input

    bag = BAGS / "nav2_turtlebot.mcap"
    _needs(bag)
    topics = BagTopics(control="/odom", pose="/amcl_pose")
    every = load_input(ReplaySettings(bag, format=InputFormat.ROSBAG, bag=topics)).measurements
    assert len(every) == 135
    slow = load_input(ReplaySettings(bag, format=InputFormat.ROSBAG, bag=topics, mocap_rate_hz=0.5)).measurements
    assert 45 <= len(slow) <= 55  # 99 s at 0.5 Hz
    kept = np.searchsorted(every.t_s, slow.t_s)
    assert np.array_equal(every.t_s[kept], slow.t_s) and np.array_equal(every.pose[kept], slow.pose)
    assert slow.covariance is not None and every.covariance is not None
    assert np.array_equal(slow.covariance, every.covariance[kept])
    ticks = np.ceil((slow.t_s - slow.t_s[0]) * 0.5 - 1e-9)  # the tick each was published at
    assert len(np.unique(ticks)) == len(slow)  # at most one a tick
    # faster than the topic: every pose but, as the preprocessor's grid ends, one after its last tick
    assert every.t_s[:-1].tolist() == decimated(every, 100.0).t_s[: len(every) - 1].tolist()

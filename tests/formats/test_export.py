"""``rollo export`` (issue 14, item 4): a run as a ROS bag, read back with rosbags and with evo's
bag reader, against the run itself and its TUM export."""

from __future__ import annotations

import re
import signal
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag1 import Reader as Reader1
from rosbags.rosbag2 import Reader as Reader2

from rollo.formats.rosbag import ROBOT_FRAME, WORLD_FRAME, list_topics, read_control, read_poses
from rollo.formats.tum import read_tum
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.run.export import (
    COMMAND,
    ESTIMATE,
    ESTIMATE_PATH,
    MOCAP,
    MOCAP_FRAME,
    ODOMETRY,
    TF,
    TRUTH,
    TRUTH_FRAME,
    path_stream,
)
from tests.conftest import invoke_rollo, run_rollo, start_rollo


@pytest.fixture(scope="module")
def replayed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    """A simulated square (its live estimate, truth, mocap), and its replay with a TUM export."""
    folder = tmp_path_factory.mktemp("export")
    square = folder / "sq.rrd"
    done = invoke_rollo(["square", "--order", "1", "--forward-time", "3", "--turn-time", "2", "-o", str(square)])
    assert done.returncode == 0
    run, tum = folder / "run.rrd", folder / "est.tum"
    done = invoke_rollo(["replay", str(square), "--format", "rrd", "-o", str(run), "--tum", str(tum)])
    assert done.returncode == 0, done.stderr
    return square, run, tum


@pytest.mark.slow
@pytest.mark.parametrize("name", ["run.bag", "run.mcap", "run_bag"])
def test_a_run_exported_reads_back_as_the_run(replayed: tuple[Path, Path, Path], tmp_path: Path, name: str) -> None:
    run, _, _ = replayed
    bag = tmp_path / name
    done = invoke_rollo(["export", str(run), "-o", str(bag)])
    assert done.returncode == 0, done.stderr
    # off a terminal the status line is printed as its phase changes, and ends on the final count
    total = sum(t.count for t in list_topics(bag))
    phases = [f"exporting {run.name} | reading", f"exporting {run.name} | {total}/{total} messages"]
    assert done.stderr.splitlines() == phases
    recording = read_recording(run)
    rows = recording.estimate_rows()
    t_est, estimate = rows.t_s, rows.pose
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
    # /tf: world → base_link at the estimate's rows, the truth and the mocap as frames of their own
    assert topics[TF] == ("tf2_msgs/msg/TFMessage", len(t_est) + topics[MOCAP][1] + topics[TRUTH][1])
    tf = read_poses(bag, TF, tf=(WORLD_FRAME, ROBOT_FRAME))
    assert tf.t_s == pytest.approx(t_est, abs=1e-9) and tf.pose[:, :2] == pytest.approx(estimate[:, :2], abs=1e-12)
    truth = read_poses(bag, TRUTH)
    tf_truth = read_poses(bag, TF, tf=(WORLD_FRAME, TRUTH_FRAME))
    assert np.array_equal(tf_truth.t_s, truth.t_s) and np.array_equal(tf_truth.pose, truth.pose)
    assert len(read_poses(bag, TF, tf=(WORLD_FRAME, MOCAP_FRAME))) == topics[MOCAP][1]
    # the estimate's path: poses every 0.1 s, the whole of it in the last message
    assert topics[ESTIMATE_PATH][0] == "nav_msgs/msg/Path"
    last = _last_message(bag, ESTIMATE_PATH)
    poses = last.poses
    expected = path_stream(ESTIMATE_PATH, rows)
    stamps = np.array([p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in poses])
    assert stamps == pytest.approx(expected.poses.t_s, abs=1e-6) and stamps[-1] == pytest.approx(t_est[-1], abs=1e-6)
    assert len(poses) == pytest.approx((t_est[-1] - t_est[0]) / 0.1, abs=2)  # one per 0.1 s
    assert topics[ESTIMATE_PATH][1] == len(expected.ends) and expected.ends[-1] == len(poses)
    assert poses[-1].pose.position.x == pytest.approx(estimate[-1, 0], abs=1e-12)
    t_cmd, v, _ = read_control(bag, COMMAND)
    assert len(t_cmd) == recording.rows(paths.WHEEL_SPEEDS) and v.max() > 0.0
    assert invoke_rollo(["export", str(run), "-o", str(bag)]).returncode == 1  # exists: not replaced
    if name.endswith(".bag"):  # ROS 1's header counts its topic's messages from 0, as a publisher's
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS1_NOETIC)
        with Reader1(bag) as reader:
            for topic in (ESTIMATE, MOCAP, COMMAND):
                connections = [c for c in reader.connections if c.topic == topic]
                messages: list[Any] = [
                    store.deserialize_ros1(raw, c.msgtype) for c, _, raw in reader.messages(connections)
                ]
                seqs = [message.header.seq for message in messages]
                assert seqs == list(range(len(seqs))), topic


@pytest.mark.parametrize("name", ["run.bag", "run.mcap"])
def test_the_array_serializer_writes_what_rosbags_objects_write(
    replayed: tuple[Path, Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, name: str
) -> None:
    from rosbags.highlevel import AnyReader

    from rollo.run.export import export_run

    run, _, _ = replayed
    fast = export_run(run, tmp_path / f"fast_{name}")
    monkeypatch.setenv("ROLLO_ROS_SERIALIZER", "rosbags")  # the switch that turns it off
    slow = export_run(run, tmp_path / f"slow_{name}")
    assert fast.messages == slow.messages and fast.messages[TF] > fast.messages[ESTIMATE]
    if name.endswith(".bag"):
        assert fast.output.read_bytes() == slow.output.read_bytes()
    written = []
    for output in (fast.output, slow.output):
        with AnyReader([output]) as reader:
            written.append([(c.topic, c.msgtype, t, bytes(raw)) for c, t, raw in reader.messages()])
    assert written[0] == written[1]


def test_foxglove_s_mcap_reader_and_sqlite_read_the_export(replayed: tuple[Path, Path, Path], tmp_path: Path) -> None:
    # readers other than rosbags: the `mcap` library with its ROS 2 decoder (Foxglove's), and
    # sqlite3 on the ROS 2 folder; topics, types, counts, frames and poses as the recording has them
    mcap_reader = pytest.importorskip("mcap.reader")
    mcap_ros2 = pytest.importorskip("mcap_ros2.decoder")
    import sqlite3

    from rollo.run.export import export_run

    run, _, _ = replayed
    recording = read_recording(run)
    rows = recording.estimate_rows()
    outcome = export_run(run, tmp_path / "run.mcap")
    with outcome.output.open("rb") as file:
        reader = mcap_reader.make_reader(file, decoder_factories=[mcap_ros2.DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts = {c.topic: summary.statistics.channel_message_counts[c.id] for c in summary.channels.values()}
        types = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        assert counts == outcome.messages
        assert types[TF] == "tf2_msgs/msg/TFMessage" and types[ESTIMATE_PATH] == "nav_msgs/msg/Path"
        x, frames = [], set()
        for _, channel, _, decoded in reader.iter_decoded_messages(topics=[ESTIMATE, TF]):
            if channel.topic == ESTIMATE:
                assert decoded.header.frame_id == WORLD_FRAME
                x.append(decoded.pose.pose.position.x)
            else:
                (transform,) = decoded.transforms
                frames.add((transform.header.frame_id, transform.child_frame_id))
    assert x == pytest.approx(rows.pose[:, 0].tolist(), abs=1e-12)
    assert frames == {(WORLD_FRAME, ROBOT_FRAME), (WORLD_FRAME, TRUTH_FRAME), (WORLD_FRAME, MOCAP_FRAME)}
    folder = export_run(run, tmp_path / "run_folder")
    with sqlite3.connect(folder.output / "run_folder.db3") as database:
        listed = database.execute(
            "SELECT topics.name, topics.type, COUNT(messages.id) FROM topics"
            " JOIN messages ON messages.topic_id = topics.id GROUP BY topics.id"
        ).fetchall()
    assert {name: count for name, _, count in listed} == outcome.messages
    assert {name: kind for name, kind, _ in listed} == types


def _last_message(bag: Path, topic: str) -> Any:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        connections = [c for c in reader.connections if c.topic == topic]
        *_, (connection, _, raw) = reader.messages(connections=connections)
        return reader.deserialize(raw, connection.msgtype)


def test_evo_reads_the_exported_estimate_as_the_tum_export(replayed: tuple[Path, Path, Path], tmp_path: Path) -> None:
    from evo.tools import file_interface

    _, run, tum = replayed
    written = read_tum(tum)
    t_tum, x_tum, y_tum = written.t_s, written.pose[:, 0], written.pose[:, 1]
    for name, reader_type in (("run.bag", Reader1), ("run_bag", Reader2)):
        bag = tmp_path / name
        assert invoke_rollo(["export", str(run), "-o", str(bag)]).returncode == 0
        with reader_type(bag) as reader:
            trajectory = file_interface.read_bag_trajectory(reader, ESTIMATE)
        assert trajectory.timestamps == pytest.approx(t_tum, abs=1e-6)  # TUM keeps microseconds
        assert trajectory.positions_xyz[:, 0] == pytest.approx(x_tum, abs=1e-6)
        assert trajectory.positions_xyz[:, 1] == pytest.approx(y_tum, abs=1e-6)


def test_export_writes_for_the_ros2_release_asked_and_refuses_it_for_ros1(
    replayed: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    import yaml

    run, _, _ = replayed
    metadata = tmp_path / "k" / "metadata.yaml"
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "k"), "--ros2-distro", "kilted"])
    assert done.returncode == 0, done.stderr
    assert yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]["version"] == 9
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "k"), "--overwrite"])  # the default: Humble's
    assert done.returncode == 0, done.stderr
    assert yaml.safe_load(metadata.read_text())["rosbag2_bagfile_information"]["version"] == 5
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "r.bag"), "--ros2-distro", "jazzy"])
    assert done.returncode == 2 and done.stderr.strip() == (
        "rollo export: error: --ros2-distro is for a ROS 2 bag (a .mcap or a folder), not a ROS 1 .bag (see --help)"
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["k"]


def test_export_refuses_what_it_cannot_write(replayed: tuple[Path, Path, Path], tmp_path: Path) -> None:
    run, _, _ = replayed
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "run.txt")])
    assert done.returncode == 1 and "a bag is a .bag, a .mcap or a folder" in done.stderr
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "nowhere" / "run.bag")])
    assert done.returncode == 1 and "does not exist" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# --- issue 23, items 4 and 6: an export replaces only a bag, and leaves nothing of its own behind


def test_overwrite_never_deletes_a_folder_that_is_not_a_bag(replayed: tuple[Path, Path, Path], tmp_path: Path) -> None:
    run, _, _ = replayed
    thesis = tmp_path / "thesis"
    (thesis / "figures").mkdir(parents=True)
    (thesis / "thesis.tex").write_text("\\chapter{Rollo}")
    (thesis / "figures" / "map.png").write_bytes(b"png")
    done = invoke_rollo(["export", str(run), "-o", str(thesis), "--overwrite"])
    assert done.returncode == 1
    assert done.stderr.strip() == (
        f"rollo export: error: {thesis} is a folder that is not a ROS 2 bag (it holds figures, thesis.tex):"
        " --overwrite replaces only a bag folder (metadata.yaml and its storage files); give another name"
    )
    assert (thesis / "thesis.tex").read_text() == "\\chapter{Rollo}" and (thesis / "figures" / "map.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["thesis"]
    # "-o ." is the folder it names: refused the same way, in one line
    done = invoke_rollo(["export", str(run), "-o", ".", "--overwrite"], cwd=thesis)
    assert done.returncode == 1 and done.stderr.count("\n") == 1, done.stderr
    assert "is a folder that is not a ROS 2 bag" in done.stderr
    assert sorted(p.name for p in thesis.iterdir()) == ["figures", "thesis.tex"]
    # a bag's name that is a folder, a folder's name that is a file
    (tmp_path / "run.bag").mkdir()
    done = invoke_rollo(["export", str(run), "-o", str(tmp_path / "run.bag"), "--overwrite"])
    assert done.returncode == 1 and "is a folder: a ROS 1 bag is a file" in done.stderr


def test_overwrite_replaces_a_bag_folder_with_final_names_only(
    replayed: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    run, _, _ = replayed
    bag = tmp_path / "run_bag"
    assert invoke_rollo(["export", str(run), "-o", str(bag)]).returncode == 0
    first = sorted(p.name for p in bag.iterdir())
    assert first == ["metadata.yaml", "run_bag.db3"]  # no partial name inside
    done = invoke_rollo(["export", str(run), "-o", str(bag), "--overwrite"])
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in bag.iterdir()) == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run_bag"]
    assert {t.name for t in list_topics(bag)} >= {ESTIMATE, MOCAP}


@pytest.mark.slow
@pytest.mark.parametrize("name", ["run.mcap", "run_bag", "run.bag"])
def test_a_full_disk_export_is_one_line_and_leaves_nothing(
    replayed: tuple[Path, Path, Path], small_disk: Path, name: str
) -> None:
    run, _, _ = replayed
    (small_disk / "fill").write_bytes(bytes(1900 * 1024))
    done = run_rollo(["export", str(run), "-o", str(small_disk / name)])
    assert done.returncode == 1, done.stderr
    *progress, error = done.stderr.strip().splitlines()
    assert error == f"rollo export: error: cannot write {small_disk / name}: No space left on device"
    assert progress[0] == f"exporting {run.name} | reading"  # a pipe: each phase once
    from rollo.run.export import run_streams

    total = sum(len(stream) for stream in run_streams(read_recording(run)))
    assert all(re.fullmatch(rf"exporting {run.name} \| \d+/{total} messages", line) for line in progress[1:])
    assert sorted(p.name for p in small_disk.iterdir()) == ["fill"]  # the disk as it was


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM], ids=lambda s: s.name)  # SIGINT, SIGHUP: the same handler
def test_an_interrupted_export_leaves_nothing(replayed: tuple[Path, Path, Path], tmp_path: Path, sig: int) -> None:
    run, _, _ = replayed
    left: list[list[str]] = []
    for k in range(5):  # the signal at 5 moments of the export (reading, writing, moving, done)
        folder = tmp_path / f"try{k}"
        folder.mkdir()
        process = start_rollo(["export", str(run), "-o", str(folder / "run.mcap")])
        time.sleep(0.2 + 0.3 * k)
        process.send_signal(sig)
        _, err = process.communicate(timeout=60)
        assert process.returncode in (0, 130, -sig), err
        assert "Traceback" not in err
        names = sorted(p.name for p in folder.iterdir())
        left.append(names)
        assert names in ([], ["run.mcap"]), (k, names)
    print(f"{sig}: outputs {left}")


def _ros1_records(data: bytes) -> Iterator[tuple[dict[str, bytes], bytes]]:
    """(header fields, data) of each record of a ROS 1 bag (format 2.0), chunks opened: a reader
    of the format written from its specification, not rosbags."""
    assert data.startswith(b"#ROSBAG V2.0\n")
    view, k = memoryview(data), len(b"#ROSBAG V2.0\n")
    while k < len(data):
        (header_length,) = struct.unpack_from("<I", view, k)
        header, k = bytes(view[k + 4 : k + 4 + header_length]), k + 4 + header_length
        (data_length,) = struct.unpack_from("<I", view, k)
        body, k = bytes(view[k + 4 : k + 4 + data_length]), k + 4 + data_length
        fields, j = {}, 0
        while j < len(header):
            (length,) = struct.unpack_from("<I", header, j)
            name, _, value = header[j + 4 : j + 4 + length].partition(b"=")
            fields[name.decode()] = value
            j += 4 + length
        if fields["op"] == b"\x05":  # a chunk: its records inside
            assert fields["compression"] == b"none"
            yield from _ros1_records(b"#ROSBAG V2.0\n" + body)
        else:
            yield fields, body


def test_a_ros1_bag_parsed_from_its_specification_has_the_topics_and_poses(
    replayed: tuple[Path, Path, Path], tmp_path: Path
) -> None:
    from rollo.run.export import export_run

    run, _, _ = replayed
    outcome = export_run(run, tmp_path / "run.bag")
    connections: dict[bytes, tuple[str, str]] = {}
    counts: dict[str, int] = {}
    x: list[float] = []
    for fields, body in _ros1_records(outcome.output.read_bytes()):
        if fields["op"] == b"\x07" and fields["conn"] not in connections:  # a connection
            kind = next(line for line in _ros1_fields(body) if line.startswith("type="))[5:]
            connections[fields["conn"]] = (fields["topic"].decode(), kind)
        elif fields["op"] == b"\x02":  # a message
            topic, kind = connections[fields["conn"]]
            counts[topic] = counts.get(topic, 0) + 1
            if topic == ESTIMATE:  # header: seq, sec, nsec, frame_id; then the pose's x
                seq, _, _, length = struct.unpack_from("<IIII", body)
                assert body[16 : 16 + length] == b"world" and seq == counts[topic] - 1
                x.append(struct.unpack_from("<d", body, 16 + length)[0])
    assert counts == outcome.messages
    assert dict(connections.values())[TF] == "tf2_msgs/TFMessage"
    assert x == pytest.approx(read_recording(run).estimate_rows().pose[:, 0].tolist(), abs=1e-12)


def _ros1_fields(body: bytes) -> list[str]:
    fields, j = [], 0
    while j < len(body):
        (length,) = struct.unpack_from("<I", body, j)
        fields.append(body[j + 4 : j + 4 + length].decode())
        j += 4 + length
    return fields

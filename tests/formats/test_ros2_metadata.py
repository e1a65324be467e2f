"""A ROS 2 export's ``metadata.yaml`` for each ROS 2 release (issue 28, item 2), read back against
the schema that release's rosbag2 reads (``rosbag2_storage/yaml.hpp``: the fields each version
added), written out here apart from the code that writes them."""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader

from rollo.formats.rosbag import DEFAULT_ROS2_DISTRO, ROS2_METADATA_VERSIONS, PoseStream, TwistStream
from rollo.numerics.trajectory import Trajectory
from rollo.run.export import write_for_distro


def _fields(version: int) -> tuple[dict[str, type | tuple[type, ...]], dict[str, type | tuple[type, ...]]]:
    """(bag fields, topic_metadata fields) a rosbag2 of ``version`` writes, with their YAML types."""
    bag: dict[str, type | tuple[type, ...]] = {
        "version": int,
        "storage_identifier": str,
        "duration": dict,
        "starting_time": dict,
        "message_count": int,
        "topics_with_message_count": list,
        "relative_file_paths": list,
        "compression_format": str,  # 3: rosbag2_compression
        "compression_mode": str,
    }
    if version >= 5:
        bag["files"] = list  # per-file metadata
    if version >= 6:
        bag["custom_data"] = (dict, type(None))
    if version >= 8:
        bag["ros_distro"] = str
    topic: dict[str, type | tuple[type, ...]] = {"name": str, "type": str, "serialization_format": str}
    topic["offered_qos_profiles"] = list if version >= 9 else str  # 9: a list, 4–8: one YAML string
    if version >= 7:
        topic["type_description_hash"] = (str, type(None))
    return bag, topic


def _streams() -> list[PoseStream | TwistStream]:
    t = 1.7e9 + np.arange(5) * 0.1
    poses = Trajectory(t, np.column_stack([np.arange(5) * 0.1, np.zeros(5), np.linspace(0, 1, 5)]))
    return [PoseStream("/rollo/mocap", poses), TwistStream("/rollo/cmd_vel", t[:3], np.full(3, 0.2), np.zeros(3))]


def _check_against_schema(information: dict[str, Any], version: int) -> None:
    bag, topic = _fields(version)
    assert set(information) == set(bag)  # no field that release does not know, none it needs missing
    for name, kind in bag.items():
        assert isinstance(information[name], kind), name
    assert information["version"] == version
    for entry in information["topics_with_message_count"]:
        assert set(entry) == {"topic_metadata", "message_count"}
        assert set(entry["topic_metadata"]) == set(topic)
        for name, kind in topic.items():
            assert isinstance(entry["topic_metadata"][name], kind), name
    if version >= 5:
        (file,) = information["files"]
        assert set(file) == {"path", "starting_time", "duration", "message_count"}
        assert file["message_count"] == information["message_count"] == 8


@pytest.mark.parametrize("distro", list(ROS2_METADATA_VERSIONS))
def test_a_ros2_folder_s_metadata_is_its_release_s_version(tmp_path: Path, distro: str) -> None:
    folder = tmp_path / "run_bag"
    write_for_distro(folder, _streams(), ros2_distro=distro)
    version = ROS2_METADATA_VERSIONS[distro]
    assert sorted(p.name for p in folder.iterdir()) == ["metadata.yaml", "run_bag.db3"]
    information = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    _check_against_schema(information, version)
    counts = {e["topic_metadata"]["name"]: e["message_count"] for e in information["topics_with_message_count"]}
    assert counts == {"/rollo/mocap": 5, "/rollo/cmd_vel": 3}
    # the copy in the database (Iron and later read it without metadata.yaml) says the same
    with sqlite3.connect(folder / "run_bag.db3") as database:
        ((kept_version, kept),) = database.execute("SELECT metadata_version, metadata FROM metadata").fetchall()
    assert kept_version == version and yaml.safe_load(kept) == information
    with AnyReader([folder]) as reader:  # and a reader of every version reads it
        assert {c.topic: c.msgcount for c in reader.connections} == counts


def test_the_default_is_humble_s_version_and_a_qos_string(tmp_path: Path) -> None:
    assert DEFAULT_ROS2_DISTRO == "humble" and ROS2_METADATA_VERSIONS["humble"] == 5
    folder = tmp_path / "default"
    write_for_distro(folder, _streams())
    information = yaml.safe_load((folder / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    _check_against_schema(information, 5)

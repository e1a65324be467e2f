"""A corrupt bag is a named one-line error, never an internal error (issue 23, item 11): real bags
(evo's: ROS 1, ROS 2 sqlite3, MCAP) with 1–6 random bytes changed, read as a replay reads them.

``ROLLO_BAG_MUTATIONS`` sets the mutations per bag (the issue's figure: 100 per bag, 300 in all;
the suite runs 25)."""

from __future__ import annotations

import os
import shutil
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from rollo.formats.inputs import BagTopics, clean_input, rosbag_input
from rollo.formats.rollo2016 import FormatError
from rollo.formats.rosbag import header_offset_s, list_topics, read_poses
from tests.conftest import DATASETS

pytestmark = pytest.mark.slow

BAGS = DATASETS / "ros_bags"
MUTATIONS = int(os.environ.get("ROLLO_BAG_MUTATIONS", "25"))
#: (the bag, its storage file that is changed, what a replay reads of it: None, its TF only)
CASES = {
    "ros1": ("tf_example.bag", None, None),
    "sqlite3": ("tf_example", "tf_example.db3", None),
    "mcap": ("nav2_turtlebot.mcap", None, BagTopics(control="/odom", pose="/amcl_pose", truth="/odom")),
}


def _read(bag: Path, topics: BagTopics | None) -> None:
    list_topics(bag)
    if topics is None:  # no control topic in it: its transforms, as a pose or truth topic
        poses = read_poses(bag, "/tf", ("odom", "base_footprint"))
        assert len(poses.t_s) > 0
        header_offset_s(bag, "/tf")
        return
    clean_input(rosbag_input(bag, topics))


@pytest.mark.skipif(not BAGS.exists(), reason=f"the dataset is not at {BAGS}")
@pytest.mark.parametrize("case", list(CASES))
def test_the_bags_as_they_are_read(case: str) -> None:
    name, _, topics = CASES[case]
    _read(BAGS / name, topics)


@pytest.mark.skipif(not BAGS.exists(), reason=f"the dataset is not at {BAGS}")
@pytest.mark.parametrize("case", list(CASES))
def test_mutated_bags_are_named_one_line_errors(case: str, tmp_path: Path) -> None:
    name, storage, topics = CASES[case]
    source = BAGS / name
    rng = np.random.default_rng(23)
    outcomes: Counter[str] = Counter()
    for k in range(MUTATIONS):
        bag = tmp_path / f"m{k}" / name
        bag.parent.mkdir()
        if source.is_dir():
            shutil.copytree(source, bag)
        else:
            shutil.copy(source, bag)
        changed = bag / storage if storage is not None else bag
        changed.chmod(0o644)
        data = bytearray(changed.read_bytes())
        for _ in range(int(rng.integers(1, 7))):
            data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
        changed.write_bytes(bytes(data))
        try:
            _read(bag, topics)
            outcomes["read"] += 1
        except FormatError as exc:  # RosbagError, or the input's own checks
            message = str(exc)
            assert "\n" not in message and len(message) < 600, message
            outcomes["one-line error"] += 1
        except Exception as exc:  # exactly what the test is about
            pytest.fail(f"mutation {k} of {name}: {type(exc).__name__}: {exc}")
        finally:
            shutil.rmtree(bag.parent)
    print(f"{case}: {dict(outcomes)} of {MUTATIONS} mutations")

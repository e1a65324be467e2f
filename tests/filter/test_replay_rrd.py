"""``rollo replay --format rrd``: the ordered filter on rollo's own recordings."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rollo.formats.tum import read_tum
from rollo.record import paths
from rollo.record.reader import read_recording
from tests.conftest import invoke_rollo, run_rollo


@pytest.mark.slow
def test_replay_of_a_simulated_square_tracks_the_truth(tmp_path: Path) -> None:
    square = tmp_path / "square.rrd"
    made = invoke_rollo(["square", "--forward-time", "5", "--turn-time", "5.86", "--speed", "25", "-o", str(square)])
    assert made.returncode == 0, made.stderr
    out = tmp_path / "replay.rrd"
    result = invoke_rollo(
        ["replay", str(square), "--format", "rrd", "-o", str(out), "--tum", str(tmp_path / "est.txt")]
    )
    assert result.returncode == 0, result.stderr
    found = re.search(r"against the simulator truth, estimate: APE RMSE ([\d.]+) mm", result.stdout)
    assert found is not None, result.stdout
    error_mm = float(found.group(1))
    assert error_mm < 2.0
    recording = read_recording(out)
    assert recording.application_id == paths.APP_REPLAY
    rows = recording.rows(paths.state_entity("x_m"))  # the filter's rows
    t = read_tum(tmp_path / "est.txt").t_s
    assert rows == len(t)
    # 25 Hz measurements from 120 Hz mocap over the run (44 s of commands + settling)
    assert abs(rows - 25 * 44.5) < 30
    assert np.all(np.diff(recording.times_s(paths.state_entity("x_m"))) > 0)


@pytest.mark.slow
def test_replay_of_a_recording_without_mocap_is_one_line(tmp_path: Path) -> None:
    square = tmp_path / "robot.rrd"
    from tests.conftest import Receiver

    receiver = Receiver()
    try:
        made = run_rollo(
            [
                "square",
                "--robot",
                f"127.0.0.1:{receiver.port}",
                "--forward-time",
                "0.1",
                "--turn-time",
                "0.1",
                "-o",
                str(square),
            ]
        )
    finally:
        receiver.close()
    assert made.returncode == 0, made.stderr
    result = invoke_rollo(["replay", str(square), "--format", "rrd"])
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "has no world/mocap/pose" in lines[0]
    # the output is opened while the input is read: a replay that fails there leaves an older
    # recording of that name as it was, and nothing beside it
    older = tmp_path / "out.rrd"
    older.write_bytes(b"an older recording")
    before = sorted(p.name for p in tmp_path.iterdir())
    result = invoke_rollo(["replay", str(square), "--format", "rrd", "-o", str(older), "--overwrite"])
    assert result.returncode == 1 and "has no world/mocap/pose" in result.stderr
    assert older.read_bytes() == b"an older recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == before

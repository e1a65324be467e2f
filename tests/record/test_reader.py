"""Reading recordings back (:mod:`rollo.record.reader`): only the entities asked for, from files
with Rerun's footer and from files without one; two reads of one file at once."""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from benchmarks.filter_speed import inputs, write_hour
from rollo.errors import RecordingError
from rollo.record import paths
from rollo.record.reader import contained_both, read_here
from rollo.record.rrd_file import MESSAGE_HEADER_BYTES, STREAM_HEADER_BYTES


def _without_footer(path: Path, to: Path) -> Path:
    """The recording cut before its end-of-stream message (kind 0, which holds the manifest)
    and the stream footer after it: what a writer that never closed leaves."""
    data = path.read_bytes()
    offset = STREAM_HEADER_BYTES
    while int.from_bytes(data[offset : offset + 8], "little") != 0:
        offset += MESSAGE_HEADER_BYTES + int.from_bytes(data[offset + 8 : offset + 16], "little")
    to.write_bytes(data[:offset])
    return to


@pytest.fixture
def recording(tmp_path: Path) -> Path:
    write_hour(tmp_path / "run.rrd", *inputs(800))
    return tmp_path / "run.rrd"


def test_only_the_entities_asked_for_are_read(recording: Path, tmp_path: Path) -> None:
    whole = read_here(recording)
    asked = [paths.MOCAP_POSE, paths.TRUTH_POSE]  # the last one is not in it
    cut = _without_footer(recording, tmp_path / "cut.rrd")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # Rerun's warning about such a file is not passed on
        unfinished = read_here(cut, asked)
    for some in (read_here(recording, asked), unfinished):
        assert sorted(some.tables) == [paths.MOCAP_POSE]
        for entity in some.tables:
            assert some.tables[entity].equals(whole.tables[entity])
        assert some.rows(paths.MOCAP_POSE) == 201 and some.rows(paths.TRUTH_POSE) == 0
    assert sorted(whole.tables) == sorted([asked[0], paths.WHEEL_SPEEDS])


def _pid_and_rows(path: Path, entity: str) -> tuple[int, int]:
    return os.getpid(), read_here(path, [entity]).rows(entity)


def _fails(path: Path) -> None:
    raise RecordingError(f"{path.name}: the second read failed")


def test_two_reads_of_one_file_run_in_two_children_at_once(recording: Path) -> None:
    left, mocap = contained_both(
        lambda p: _pid_and_rows(p, paths.WHEEL_SPEEDS), lambda p: _pid_and_rows(p, paths.MOCAP_POSE), recording
    )
    assert (left[1], mocap[1]) == (801, 201)  # 800 steps: 801 stamps
    assert len({left[0], mocap[0], os.getpid()}) == 3
    with pytest.raises(RecordingError, match=r"^run.rrd: the second read failed$"):
        contained_both(lambda p: np.zeros(3), _fails, recording)


@pytest.mark.parametrize("only", [None, [paths.TRUTH_POSE, paths.WHEEL_SPEEDS, paths.NIS_VALUE]])
def test_a_recording_of_the_older_layout_reads_as_today_s(tmp_path: Path, only: list[str] | None) -> None:
    """Before issue 27's hour: both timelines on every row, the truth an arrow with its heading an
    entity of its own, the wheels two entities, the NIS linear apart from its log."""
    import rerun as rr

    from rollo.record.inputs import recorded_odometry
    from rollo.run.eval import recorded_trajectory

    t = 1.7e9 + np.arange(50) * 0.1
    times = [rr.TimeColumn(paths.TIMELINE, timestamp=t), rr.TimeColumn(paths.RUN_TIMELINE, duration=t - t[0])]
    heading = np.linspace(0.0, 3.0, 50)
    xyz = np.column_stack([np.arange(50) * 0.01, np.zeros(50), np.zeros(50)])
    nis = np.where(np.arange(50) == 7, 0.0, np.linspace(0.5, 9.0, 50))
    path = tmp_path / "old.rrd"
    rec = rr.RecordingStream(paths.APP_SQUARE)
    rec.save(str(path))
    arrows = rr.Arrows3D.columns(origins=xyz, vectors=np.tile([0.1, 0.0, 0.0], (50, 1)))
    rec.send_columns(paths.TRUTH_POSE, indexes=times, columns=arrows)
    rec.send_columns("plots/heading_rad/truth", indexes=times, columns=rr.Scalars.columns(scalars=heading))
    for side, speed in (("left", 1.0), ("right", 2.0)):
        columns = rr.Scalars.columns(scalars=np.full(50, speed))
        rec.send_columns(f"plots/wheel_speed_rad_s/{side}", indexes=times, columns=columns)
    rec.send_columns("plots/nis/nis", indexes=times, columns=rr.Scalars.columns(scalars=nis))
    rec.flush()
    rec.disconnect()
    recording = read_here(path, only)
    truth = recorded_trajectory(recording, paths.TRUTH_POSE, paths.TRUTH_POSE, "positions")
    assert truth.t_s.tolist() == pytest.approx(t.tolist(), abs=1e-6)
    assert truth.pose[:, 0].tolist() == pytest.approx(xyz[:, 0].tolist())
    assert truth.pose[:, 2].tolist() == pytest.approx(heading.tolist(), abs=1e-12)  # wrapped (all within ±π)
    odometry = recorded_odometry(recording)
    assert (
        odometry is not None
        and odometry.left_rad_s.tolist() == [1.0] * 50
        and odometry.right_rad_s.tolist() == [2.0] * 50
    )
    assert recording.nis().tolist() == nis.tolist()
    assert np.isnan(recording.scalars(paths.NIS_VALUE)[7]) and recording.scalars(paths.NIS_VALUE)[0] == np.log10(0.5)

"""``rollo follow`` (issue 29, item 2): a square and waypoints driven closed loop on the live
fused estimate of the built-in simulator (default noise and mocap), through a mocap outage,
every way out stopping the robot; the recording shows the plan, the path and the distance."""

from __future__ import annotations

import re
import signal
from pathlib import Path

import numpy as np
import pytest

from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.robot.follow import distance_to_path
from rollo.robot.protocol import STOP, STOP_BURST, hex_string
from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import invoke_rollo, start_rollo
from tests.test_blueprint_contents import _empty_views

RESULT = re.compile(
    r"followed against the simulator: end (?P<end>[\d.]+) mm and (?P<heading>[-+][\d.]+)° from the path's end;"
    r" at most (?P<largest>[\d.]+) mm from the path"
)
#: Issue 29, item 2: the square's return error on the simulator with its default noise and mocap.
RETURN_ERROR_M, RETURN_HEADING_DEG = 0.020, 2.0


def _result(stdout: str) -> dict[str, float]:
    found = RESULT.search(stdout)
    assert found is not None, stdout
    return {name: float(value) for name, value in found.groupdict().items()}


def _plan(recording_path: Path) -> np.ndarray:
    recording = read_recording(recording_path)
    strips = [row for row in recording.column(paths.PLAN, "strips") if row]
    return np.array(strips[-1][0])[:, :2]


def _truth_after(recording_path: Path, start_s: float) -> np.ndarray:
    recording = read_recording(recording_path)
    t = recording.times_s(paths.TRUTH_POSE)
    xy = recording.vectors(paths.TRUTH_POSE, "positions")[:, :2]
    heading = recording.scalars(paths.TRUTH_POSE)
    keep = t >= start_s
    return np.column_stack([xy[keep], heading[keep]])


def _events(recording_path: Path) -> list[str]:
    return [row[0] for row in read_recording(recording_path).column(paths.EVENTS, "text") if row]


def _follow_start_s(recording_path: Path) -> float:
    recording = read_recording(recording_path)
    texts = [row[0] if row else "" for row in recording.column(paths.EVENTS, "text")]
    k = next(i for i, text in enumerate(texts) if text.startswith("follow start"))
    return float(recording.times_s(paths.EVENTS)[k])


@pytest.mark.slow
def test_a_square_on_the_fused_estimate_returns_within_20_mm_and_2_degrees(tmp_path: Path) -> None:
    output = tmp_path / "follow.rrd"
    result = invoke_rollo(["follow", "--square", "0.5", "-o", str(output)])
    assert result.returncode == 0, result.stderr
    printed = _result(result.stdout)
    print(result.stdout)
    assert printed["end"] <= RETURN_ERROR_M * 1e3 and abs(printed["heading"]) <= RETURN_HEADING_DEG
    # the printed numbers are the recording's: its truth against its plan
    plan = _plan(output)
    assert len(plan) == 5 and np.hypot(*(plan[0] - plan[-1])) < 1e-6  # a square: back to its start
    assert np.hypot(*(plan[1] - plan[0])) == pytest.approx(0.5, abs=1e-6)
    truth = _truth_after(output, _follow_start_s(output))
    largest_mm = distance_to_path(truth[:, :2], plan).max() * 1e3
    assert largest_mm == pytest.approx(printed["largest"], abs=0.1)
    assert np.hypot(*(truth[-1, :2] - plan[-1])) * 1e3 == pytest.approx(printed["end"], abs=0.1)
    recording = read_recording(output)
    assert recording.application_id == paths.APP_FOLLOW
    assert recording.rows(paths.FOLLOW_CROSS_TRACK) > 100 and recording.rows(paths.FOLLOW_TRUTH_DISTANCE) > 100
    cross_mm = recording.scalars(paths.FOLLOW_CROSS_TRACK)
    assert np.nanmax(np.abs(cross_mm)) < 10.0  # the estimate on its legs
    assert np.isnan(cross_mm).sum() == 4  # each turn breaks the line
    # the end: the stop, then the burst; the events tell each segment
    hexes = [row[0] for row in recording.column(paths.DATAGRAM, "hex")]
    assert hexes[-STOP_BURST:] == [hex_string(STOP)] * STOP_BURST
    events = _events(output)
    assert [e for e in events if e.startswith("follow: square 1")] == [
        f"follow: square 1 {part} {k}" for k in range(1, 5) for part in ("leg", "turn")
    ]
    assert "follow: path done" in events
    views, empty = _empty_views(output, output.with_suffix(".rbl"))
    assert not empty and {"Map (top-down)", "Distance from the path (mm)", "Result"} <= set(views)


@pytest.mark.slow
def test_through_a_mocap_outage_mid_leg_it_follows_the_prediction_and_says_so(tmp_path: Path) -> None:
    output = tmp_path / "outage.rrd"
    result = invoke_rollo(["follow", "--square", "0.5", "--mocap-outage", "3,4", "-o", str(output)])
    assert result.returncode == 0, result.stderr
    assert "follow: no mocap for 0.5 s: following the filter's prediction (odometry)" in result.stderr
    assert re.search(r"follow: mocap back after 3\.\d s on the prediction", result.stderr)
    assert re.search(r"^3\.\d s of it on the filter's prediction alone \(no mocap\)$", result.stdout, re.MULTILINE)
    printed = _result(result.stdout)
    assert printed["end"] <= RETURN_ERROR_M * 1e3 and abs(printed["heading"]) <= RETURN_HEADING_DEG
    events = _events(output)
    began = events.index("follow: no mocap for 0.5 s: following the filter's prediction (odometry)")
    assert events[began - 1] == "follow: square 1 leg 1"  # mid-leg
    assert any(e.startswith("follow: mocap back after") for e in events[began:])


@pytest.mark.slow
def test_waypoints_from_a_file(tmp_path: Path) -> None:
    waypoints = tmp_path / "w.csv"
    waypoints.write_text("x,y\n0.3,0\n0.3,0.3\n0,0\n")
    output = tmp_path / "w.rrd"
    result = invoke_rollo(["follow", "--waypoints", str(waypoints), "-o", str(output)])
    assert result.returncode == 0, result.stderr
    plan = _plan(output)
    np.testing.assert_allclose(plan[1:], [[0.3, 0.0], [0.3, 0.3], [0.0, 0.0]], atol=1e-6)
    truth = _truth_after(output, _follow_start_s(output))
    assert np.hypot(*truth[-1, :2]) < RETURN_ERROR_M
    assert _result(result.stdout)["largest"] < 20.0
    assert [e for e in _events(output) if e.startswith("follow: ")][:2] == [
        "follow: turn to waypoint 1", "follow: leg to waypoint 1",
    ]  # fmt: skip


@pytest.mark.wallclock
@pytest.mark.slow
def test_ctrl_c_stops_the_robot_and_keeps_the_recording(tmp_path: Path) -> None:
    output = tmp_path / "cut.rrd"
    process = start_rollo(["follow", "--square", "0.5", "--realtime", "-o", str(output)])
    try:
        wait_for_line(process.stderr, "square 1 leg 1", 60.0)
        process.send_signal(signal.SIGINT)
        out, _ = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130
    assert f"interrupted by SIGINT: stop datagram sent {STOP_BURST} times, recording kept" in out
    hexes = [row[0] for row in read_recording(output).column(paths.DATAGRAM, "hex")]
    assert hexes[-STOP_BURST:] == [hex_string(STOP)] * STOP_BURST


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ([], "give a path: --square LEG_M or --waypoints FILE (one of them)"),
        (["--square", "0.5", "--waypoints", "tests/data/w.csv"], "give a path: --square LEG_M or --waypoints FILE"),
        (["--square", "0.5", "--robot", "127.0.0.1:9"], "following a real robot needs its pose: give --mocap"),
        (["--square", "-1"], "Invalid value for '--square'"),
    ],
)
def test_a_path_that_cannot_be_followed_is_a_one_line_usage_error(
    args: list[str], message: str, tmp_path: Path
) -> None:
    (tmp_path / "tests" / "data").mkdir(parents=True)
    (tmp_path / "tests" / "data" / "w.csv").write_text("0.5,0\n")
    result = invoke_rollo(["follow", *args, "-o", str(tmp_path / "x.rrd")], cwd=tmp_path)
    assert result.returncode == 2
    assert message in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "x.rrd").exists()


def test_a_bad_waypoint_file_is_named_in_its_error(tmp_path: Path) -> None:
    bad = tmp_path / "w.csv"
    bad.write_text("x,y\n1,2,3\n")
    result = invoke_rollo(["follow", "--waypoints", str(bad), "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 2
    (line,) = [line for line in result.stderr.strip().splitlines() if "error" in line]
    assert f"--waypoints {bad}: expected 2 numbers a line (x,y) or 8 (TUM), got 3" in line

"""``rollo follow``'s pure core (issue 29, item 2): the paths (a square as ``rollo square``
plans it, waypoints), the distance from a path, and the follower on a measured pose."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rollo.errors import PlanError
from rollo.formats.waypoints import read_waypoints
from rollo.robot.follow import (
    Follower,
    FollowError,
    distance_to_path,
    path_corners,
    square_path,
    unwrap_near,
    waypoint_path,
)
from rollo.robot.kinematics import OdometryParams
from rollo.robot.square import ClosedLoop, Direction, Phase, square_plan
from rollo.robot.steering import Pose, advance, motion_of

HALF_PI = math.pi / 2.0


def test_a_square_path_is_rollo_square_s_closed_loop_plan() -> None:
    path = square_path(Pose(), 0.5, order=3)
    plan = [s for s in square_plan(3, closed_loop=_closed(0.5)) if s.phase is not Phase.STOP]
    assert len(path) == len(plan) == 3 * 8 + 2
    heading = 0.0
    for segment, step in zip(path, plan, strict=True):
        assert segment.direction is step.direction
        if step.phase is Phase.FORWARD:
            assert segment.leg is not None and segment.leg.length_m == step.target == 0.5
            assert segment.heading_rad == pytest.approx(heading)
        else:  # a turn's target is signed as the plan's, from the heading before it
            assert segment.leg is None and step.target is not None
            heading += step.target
            assert segment.heading_rad == pytest.approx(heading)
    corners = path_corners(Pose(), path)
    # the first square to the left, the second (after the turn-around) to the right, facing back
    first = np.array([[0, 0], [0.5, 0], [0.5, 0.5], [0, 0.5], [0, 0]])
    second = np.array([[-0.5, 0], [-0.5, 0.5], [0, 0.5], [0, 0]])
    np.testing.assert_allclose(corners[:5], first, atol=1e-12)
    np.testing.assert_allclose(corners[5:9], second, atol=1e-12)
    assert [s.direction for s in path[::9]] == [Direction.CCW, Direction.CW, Direction.CCW]


def _closed(leg_m: float) -> ClosedLoop:
    return ClosedLoop(leg_m)


def test_a_square_path_starts_where_the_robot_is_and_heads_its_way() -> None:
    start = Pose(1.0, 2.0, math.radians(30.0))
    corners = path_corners(start, square_path(start, 1.0))
    c, s = math.cos(math.radians(30.0)), math.sin(math.radians(30.0))
    np.testing.assert_allclose(corners[1], [1.0 + c, 2.0 + s])
    np.testing.assert_allclose(corners[-1], [1.0, 2.0], atol=1e-12)


def test_waypoints_turn_the_shorter_way_then_drive_from_the_point_before() -> None:
    path = waypoint_path(Pose(0.0, 0.0, 0.0), np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 1.001], [0.0, 0.0]]))
    assert [s.label for s in path] == [
        "turn to waypoint 1",
        "leg to waypoint 1",
        "turn to waypoint 2",
        "leg to waypoint 2",
        "turn to waypoint 4",
        "leg to waypoint 4",
    ]  # fmt: skip  (waypoint 3 is 1 mm from 2: no leg)
    headings = [math.degrees(s.heading_rad) for s in path]
    # from +90° to the bearing −135°: +135° (left) is shorter than −225°
    assert headings == pytest.approx([0.0, 0.0, 90.0, 90.0, 225.0, 225.0])
    last = path[-1].leg
    # from the point driven to: the skipped waypoint is not a corner
    assert last is not None and last.length_m == pytest.approx(math.sqrt(2.0))
    assert (last.origin.x_m, last.origin.y_m) == (1.0, 1.0)
    np.testing.assert_allclose(path_corners(Pose(), path), [[0, 0], [1, 0], [1, 1], [0, 0]], atol=1e-12)


@pytest.mark.parametrize(
    ("points", "message"),
    [
        (np.zeros((0, 2)), "rows of x, y"),
        (np.array([[0.0, 0.001]]), "all where the robot starts"),
        (np.array([[np.nan, 1.0]]), "finite"),
        (np.array([[500.0, 0.0]]), "a leg is at most 100 m"),
    ],
)
def test_waypoints_that_make_no_path_are_refused(points: np.ndarray, message: str) -> None:
    with pytest.raises(PlanError, match=message):
        waypoint_path(Pose(), points)


def test_the_distance_to_a_path_is_to_its_nearest_segment() -> None:
    corners = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    points = np.array([[0.5, 0.2], [0.5, -0.3], [1.4, 0.5], [-0.3, -0.4], [1.0, 2.0], [0.9, 0.05]])
    np.testing.assert_allclose(distance_to_path(points, corners), [0.2, 0.3, 0.4, 0.5, 1.0, 0.05])


def _drive(follower: Follower, start: Pose, *, turn_scale: float = 1.0, limit: int = 20000) -> tuple[Pose, list[Pose]]:
    """Drive a robot that does exactly what the model says (its turns ``turn_scale`` of it)."""
    pose, poses, now = start, [start], 0.0
    for _ in range(limit):
        decision = follower.decide(now, pose)
        if decision is None:
            return pose, poses
        motion = motion_of(decision.datagram, _nominal())
        motion = type(motion)(motion.datagram, motion.v_m_s, motion.w_rad_s * turn_scale)
        pose = advance(pose, motion, decision.hold_s)
        poses.append(pose)
        now += decision.hold_s
    raise AssertionError("the follower did not end")


def _nominal() -> OdometryParams:
    return OdometryParams()


def test_the_follower_drives_a_model_robot_along_its_square() -> None:
    start = Pose(0.2, -0.1, 0.3)
    path = square_path(start, 0.6, order=2)
    end, poses = _drive(Follower(path), start)
    corners = path_corners(start, path)
    assert math.hypot(end.x_m - corners[-1, 0], end.y_m - corners[-1, 1]) < 1e-3
    assert abs(end.theta_rad - path[-1].heading_rad) < math.radians(0.1)
    xy = np.array([(p.x_m, p.y_m) for p in poses])
    assert distance_to_path(xy, corners).max() < 2e-3


def test_the_follower_steers_back_to_its_leg_on_a_robot_that_turns_less_than_the_model() -> None:
    """Turns 10 % short: each turn goes on until the pose says it is done, each leg steers back to
    the planned line (on dead reckoning of the model the square would be 36° short)."""
    start = Pose()
    path = square_path(start, 0.5)
    end, _ = _drive(Follower(path), start, turn_scale=0.9)
    assert abs(end.theta_rad - path[-1].heading_rad) < math.radians(0.1)
    assert math.hypot(end.x_m, end.y_m) < 2e-3


def test_a_robot_that_does_not_move_is_an_error_not_a_hang() -> None:
    follower = Follower(square_path(Pose(), 0.5))
    now = 0.0
    with pytest.raises(FollowError, match="square 1 leg 1: not done after"):
        for _ in range(10000):
            decision = follower.decide(now, Pose())
            assert decision is not None
            now += decision.hold_s


def test_a_wrapped_heading_is_unwrapped_near_the_follower_s() -> None:
    assert unwrap_near(-math.pi + 0.1, math.pi - 0.1) == pytest.approx(math.pi + 0.1)
    assert unwrap_near(0.2, 4 * math.pi) == pytest.approx(4 * math.pi + 0.2)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("x,y\n0.5,0\n0.5,0.5\n", [[0.5, 0.0], [0.5, 0.5]]),
        ("# a comment\n0.5 0\n\n0.5 0.5\n", [[0.5, 0.0], [0.5, 0.5]]),
        ("1.0 0.5 0 0 0 0 0 1\n2.0 0.5 0.5 0 0 0 0.7071 0.7071\n", [[0.5, 0.0], [0.5, 0.5]]),  # TUM
    ],
)
def test_waypoint_files(text: str, expected: list[list[float]], tmp_path: Path) -> None:
    path = tmp_path / "w.csv"
    path.write_text(text)
    np.testing.assert_array_equal(read_waypoints(path), expected)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no waypoints"),
        ("x,y\n", "no waypoints"),
        ("1,2,3\n", "expected 2 numbers a line"),
        ("x,y\n1,a\n", "x,y per line"),
    ],
)
def test_bad_waypoint_files_say_why(text: str, message: str, tmp_path: Path) -> None:
    path = tmp_path / "w.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        read_waypoints(path)

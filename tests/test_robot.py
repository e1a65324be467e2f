"""Wheel-speed model: measured pairs exactly, a documented model elsewhere."""

from __future__ import annotations

import itertools
import math

import pytest

from rollo.robot.kinematics import AXLE_LENGTH_M, WHEEL_RADIUS_M, WheelSpeeds, body_velocity
from rollo.robot.model import MEASURED_WHEEL_SPEEDS, datagram_wheel_speeds, wheel_speeds
from rollo.robot.protocol import SPEED_LEVELS_PCT, Mode, encode

MEASURED = {
    (12, 12): (9.530818, 9.530586),
    (19, 19): (16.72931, 16.7356),
    (12, 19): (11.77803783, 11.99827796),
    (19, 12): (11.97782072, 11.7195477),
    (31, 38): (27.97425271, 28.11346659),
    (38, 31): (23.79264803, 23.6848081),
    (6, 6): (1.380944, 1.382213),
    (56, 56): (32.03983, 31.24964),
}


def test_constants() -> None:
    assert WHEEL_RADIUS_M == 0.0076
    assert AXLE_LENGTH_M == 0.0205
    assert MEASURED == MEASURED_WHEEL_SPEEDS


@pytest.mark.parametrize(("pair", "speeds"), MEASURED.items())
def test_measured_pairs_exactly(pair: tuple[int, int], speeds: tuple[float, float]) -> None:
    assert wheel_speeds(Mode.FORWARD, *pair) == WheelSpeeds(*speeds)


def test_unmeasured_pair_from_the_model() -> None:
    # 6/12: mean level 9 % lies halfway between the 6/6 and 12/12 means (1.3815785, 9.530702);
    # the difference is 6 % × the slope fitted through the four asymmetric pairs.
    slope = (7 * 0.22024013 + 7 * 0.25827302 + 7 * 0.13921388 + 7 * 0.10783993) / (4 * 49)
    mean = (1.3815785 + 9.530702) / 2
    got = wheel_speeds(Mode.FORWARD, 6, 12)
    assert got.left_rad_s == pytest.approx(mean - 3 * slope, abs=1e-6)
    assert got.right_rad_s == pytest.approx(mean + 3 * slope, abs=1e-6)


def test_model_is_monotonic_in_level_and_symmetric_pairs_go_straight() -> None:
    previous = 0.0
    for level in SPEED_LEVELS_PCT:
        speeds = wheel_speeds(Mode.FORWARD, level, level)
        mean = (speeds.left_rad_s + speeds.right_rad_s) / 2
        assert mean > previous
        previous = mean
        if (level, level) not in MEASURED:
            assert speeds.left_rad_s == speeds.right_rad_s


def test_faster_right_level_turns_left_everywhere() -> None:
    for left, right in itertools.product(SPEED_LEVELS_PCT, repeat=2):
        if left == right or (left, right) in MEASURED:
            continue
        _, yaw_rate = body_velocity(wheel_speeds(Mode.FORWARD, left, right))
        assert (yaw_rate > 0) == (right > left), (left, right)


def test_backward_negates() -> None:
    for pair in [(12, 12), (6, 44), (31, 38)]:
        ahead = wheel_speeds(Mode.FORWARD, *pair)
        back = wheel_speeds(Mode.BACKWARD, *pair)
        assert back == WheelSpeeds(-ahead.left_rad_s, -ahead.right_rad_s)


def test_rotations_give_the_measured_yaw_rates() -> None:
    v, yaw = body_velocity(wheel_speeds(Mode.ROTATE_RIGHT, 6, 6))
    assert v == pytest.approx(0.0, abs=1e-15)
    assert yaw == pytest.approx(-0.334, abs=1e-12)
    v, yaw = body_velocity(wheel_speeds(Mode.ROTATE_LEFT, 6, 6))
    assert v == pytest.approx(0.0, abs=1e-15)
    assert yaw == pytest.approx(0.268, abs=1e-12)


@pytest.mark.parametrize("level", [6, 12, 19, 56])
def test_rotation_rates_do_not_depend_on_the_level_bytes(level: int) -> None:
    """The rates were measured at 50 10; the original's square turned a quarter in 6 s at 55 11,
    the same rate. The 12 % turn datagram of the square, 7E 55 11 / 7F 55 11, turns 92° / 115°."""
    assert wheel_speeds(Mode.ROTATE_LEFT, level, level) == wheel_speeds(Mode.ROTATE_LEFT, 6, 6)
    assert wheel_speeds(Mode.ROTATE_RIGHT, level, level) == wheel_speeds(Mode.ROTATE_RIGHT, 6, 6)
    _, ccw = body_velocity(datagram_wheel_speeds(bytes.fromhex("7E 55 11")))
    _, cw = body_velocity(datagram_wheel_speeds(bytes.fromhex("7F 55 11")))
    assert (round(math.degrees(6.0 * ccw), 1), round(math.degrees(6.0 * cw), 1)) == (92.1, -114.8)


def test_stop_is_zero_and_datagrams_decode() -> None:
    assert wheel_speeds(Mode.STOP, 6, 6) == WheelSpeeds(0.0, 0.0)
    assert datagram_wheel_speeds(encode(Mode.FORWARD, 12, 19)) == WheelSpeeds(11.77803783, 11.99827796)

"""Rollo's constants and its wheel-speed model: mode + speed levels → wheel speeds (rad/s).

Rollo has no encoders. The original package turned the commanded percentage pair into wheel
speeds through a table of 8 pairs measured with motion capture; the wheel radius and axle length
(:mod:`rollo.robot.kinematics`) were fitted together with that table, so change them together
or not at all.

Model for every other pair (fitted to the measured ones, documented in docs/robot.md):

* mean wheel speed ``(ω_L + ω_R)/2`` is piecewise-linear in the mean level ``(L + R)/2`` through
  the measured points (pairs with the same mean level are averaged: 12/19 and 19/12 → 15.5 %,
  31/38 and 38/31 → 34.5 %);
* wheel speed difference ``ω_R − ω_L`` is proportional to the level difference ``R − L``, with
  the least-squares slope through the origin of the four asymmetric pairs;
* backward negates both wheels;
* on-spot rotations give the measured yaw rates (right/CW −0.334 rad/s, left/CCW +0.268 rad/s)
  as opposite wheel speeds, whatever the level bytes: the rates were measured at `50 10` (6 %,
  the 2016 logs ``T07R.R0``…``T12L.L0``), and the only evidence at another level, the original's
  square test, turned a quarter in 6 s at `55 11` (12 %), i.e. at the same ≈0.26 rad/s; scaling
  with the forward curve would make those 6 s turns 635° (docs/robot.md);
* stop gives zero.
"""

from __future__ import annotations

import numpy as np

from rollo.robot.kinematics import WheelSpeeds, unicycle_wheel_speeds
from rollo.robot.protocol import Mode, decode_datagram

#: Measured wheel speeds (ω_L, ω_R) in rad/s of forward pairs (left %, right %).
MEASURED_WHEEL_SPEEDS: dict[tuple[int, int], tuple[float, float]] = {
    (6, 6): (1.380944, 1.382213),
    (12, 12): (9.530818, 9.530586),
    (19, 19): (16.72931, 16.7356),
    (56, 56): (32.03983, 31.24964),
    (12, 19): (11.77803783, 11.99827796),
    (19, 12): (11.97782072, 11.7195477),
    (31, 38): (27.97425271, 28.11346659),
    (38, 31): (23.79264803, 23.6848081),
}

#: Measured on-spot yaw rates (rad/s, counter-clockwise positive), at `50 10` (6 %); the model
#: uses them at every level (see the module's docstring).
ROTATE_RIGHT_YAW_RATE_RAD_S = -0.334
ROTATE_LEFT_YAW_RATE_RAD_S = 0.268

#: Default UDP port of the robot's Wi-Fi bridge.
ROBOT_PORT = 900


def _mean_speed_curve() -> tuple[np.ndarray, np.ndarray]:
    by_level: dict[float, list[float]] = {}
    for (left, right), (w_left, w_right) in MEASURED_WHEEL_SPEEDS.items():
        by_level.setdefault((left + right) / 2.0, []).append((w_left + w_right) / 2.0)
    levels = np.array(sorted(by_level))
    speeds = np.array([float(np.mean(by_level[level])) for level in levels])
    return levels, speeds


def _difference_slope() -> float:
    pairs = [(rp - lp, wr - wl) for (lp, rp), (wl, wr) in MEASURED_WHEEL_SPEEDS.items() if lp != rp]
    level_diff = np.array([p[0] for p in pairs], dtype=float)
    speed_diff = np.array([p[1] for p in pairs], dtype=float)
    return float(level_diff @ speed_diff / (level_diff @ level_diff))


#: Mean-level points (percent) and mean wheel speeds (rad/s) of the piecewise-linear curve.
MEAN_LEVELS_PCT, MEAN_SPEEDS_RAD_S = _mean_speed_curve()
#: Wheel speed difference per percent of level difference (rad/s per %).
DIFFERENCE_SLOPE_RAD_S_PER_PCT = _difference_slope()


def mean_wheel_speed_rad_s(mean_level_pct: float) -> float:
    """Mean wheel speed of the model at a mean speed level (percent, 6..56)."""
    return float(np.interp(mean_level_pct, MEAN_LEVELS_PCT, MEAN_SPEEDS_RAD_S))


def forward_wheel_speeds(left_pct: int, right_pct: int) -> WheelSpeeds:
    """Wheel speeds of a forward pair: the measured value if there is one, else the model."""
    measured = MEASURED_WHEEL_SPEEDS.get((left_pct, right_pct))
    if measured is not None:
        return WheelSpeeds(*measured)
    mean = mean_wheel_speed_rad_s((left_pct + right_pct) / 2.0)
    half_difference = DIFFERENCE_SLOPE_RAD_S_PER_PCT * (right_pct - left_pct) / 2.0
    return WheelSpeeds(mean - half_difference, mean + half_difference)


def rotation_wheel_speeds(yaw_rate_rad_s: float) -> WheelSpeeds:
    """Opposite wheel speeds that turn on the spot at ``yaw_rate_rad_s`` on the nominal geometry."""
    left, right = unicycle_wheel_speeds(np.array(0.0), np.array(yaw_rate_rad_s))
    return WheelSpeeds(float(left), float(right))


def wheel_speeds(mode: Mode, left_pct: int, right_pct: int) -> WheelSpeeds:
    """Modelled wheel speeds (rad/s) of a command given as mode and speed levels (percent)."""
    if mode is Mode.STOP:
        return WheelSpeeds(0.0, 0.0)
    if mode is Mode.FORWARD:
        return forward_wheel_speeds(left_pct, right_pct)
    if mode is Mode.BACKWARD:
        ahead = forward_wheel_speeds(left_pct, right_pct)
        return WheelSpeeds(-ahead.left_rad_s, -ahead.right_rad_s)
    if mode is Mode.ROTATE_LEFT:
        return rotation_wheel_speeds(ROTATE_LEFT_YAW_RATE_RAD_S)
    return rotation_wheel_speeds(ROTATE_RIGHT_YAW_RATE_RAD_S)


def datagram_wheel_speeds(datagram: bytes) -> WheelSpeeds:
    """Modelled wheel speeds of a datagram (raises ``MalformedDatagramError`` on a bad one)."""
    decoded = decode_datagram(datagram)
    return wheel_speeds(decoded.mode, decoded.left_pct, decoded.right_pct)

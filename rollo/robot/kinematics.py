"""Rollo's kinematics, once: its nominal geometry (wheel radius, axle length), wheel speeds ↔
unicycle (v forward, w counter-clockwise), the wheel speeds' displacement of a step
(:func:`control`, the filter's motion model), exact integration on arcs for a robot with wheel
errors (:func:`integrate`, the simulator's), and the odometry a fit says the robot executes
(:class:`OdometryParams`, ``rollo calibrate``'s).

Heading is counter-clockwise positive; a faster left wheel turns the robot clockwise. The numba
kernel of the offline filter (:mod:`rollo.filter.batch`) keeps its own inlined copy of
:func:`control`, tested equal to the step-by-step filter on it (``tests/filter/test_batch.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollo.numerics.timeseries import Odometry

#: Wheel radius (m), fitted together with :data:`rollo.robot.model.MEASURED_WHEEL_SPEEDS`.
WHEEL_RADIUS_M = 0.0076
#: Axle length, distance between the wheels' contact points (m), fitted with the same table.
AXLE_LENGTH_M = 0.0205


@dataclass(frozen=True, slots=True)
class WheelSpeeds:
    """Wheel angular speeds in rad/s; positive drives the robot forward."""

    left_rad_s: float
    right_rad_s: float


def unicycle_wheel_speeds(
    v_m_s: np.ndarray,
    w_rad_s: np.ndarray,
    wheel_radius_m: float = WHEEL_RADIUS_M,
    axle_length_m: float = AXLE_LENGTH_M,
) -> tuple[np.ndarray, np.ndarray]:
    """Wheel speeds (rad/s) whose :func:`control` is (v·dt, −w·dt): a unicycle command (v forward,
    w counter-clockwise) through Rollo's model, which turns clockwise for a faster left wheel."""
    v, w = np.asarray(v_m_s, dtype=np.float64), np.asarray(w_rad_s, dtype=np.float64)
    left = (2.0 * v - w * axle_length_m) / (2.0 * wheel_radius_m)
    right = (2.0 * v + w * axle_length_m) / (2.0 * wheel_radius_m)
    return left, right


def unicycle_of_wheel_speeds(
    left_rad_s: np.ndarray,
    right_rad_s: np.ndarray,
    wheel_radius_m: float = WHEEL_RADIUS_M,
    axle_length_m: float = AXLE_LENGTH_M,
) -> tuple[np.ndarray, np.ndarray]:
    """(v m/s, w rad/s counter-clockwise) of wheel speeds: the inverse of :func:`unicycle_wheel_speeds`."""
    left, right = np.asarray(left_rad_s, dtype=np.float64), np.asarray(right_rad_s, dtype=np.float64)
    return wheel_radius_m * (left + right) / 2.0, wheel_radius_m * (right - left) / axle_length_m


def control(
    dt_s: np.ndarray | float,
    left_rad_s: np.ndarray | float,
    right_rad_s: np.ndarray | float,
    wheel_radius_m: float = WHEEL_RADIUS_M,
    axle_length_m: float = AXLE_LENGTH_M,
) -> tuple[np.ndarray, np.ndarray]:
    """(ΔS m, Δθ rad) of wheel speeds held for dt (arrays broadcast)."""
    # in place where it can be: an hour's dead reckoning is 360,000 steps, and each fresh array
    # of them costs more in page faults than in arithmetic
    s_left = np.asarray(dt_s) * np.asarray(left_rad_s)
    s_left *= wheel_radius_m
    s_right = np.asarray(dt_s) * np.asarray(right_rad_s)
    s_right *= wheel_radius_m
    ds = s_left + s_right
    ds /= 2.0
    s_left -= s_right
    s_left /= axle_length_m
    return ds, s_left


def body_velocity(speeds: WheelSpeeds) -> tuple[float, float]:
    """Forward speed (m/s) and yaw rate (rad/s, CCW positive) of the nominal robot."""
    v, w = unicycle_of_wheel_speeds(np.array(speeds.left_rad_s), np.array(speeds.right_rad_s))
    return float(v), float(w)


@dataclass(frozen=True, slots=True)
class Geometry:
    """True wheel radii and axle length of a (simulated) robot, in metres."""

    left_radius_m: float = WHEEL_RADIUS_M
    right_radius_m: float = WHEEL_RADIUS_M
    axle_length_m: float = AXLE_LENGTH_M

    @classmethod
    def with_errors(cls, radius_ratio: float = 1.0, axle_length_m: float = AXLE_LENGTH_M) -> Geometry:
        """Geometry with UMBmark's systematic errors: ``radius_ratio`` = E_d = r_R / r_L at the nominal
        mean radius, and an effective axle length (E_b = axle_length_m / nominal)."""
        if radius_ratio <= 0.0 or axle_length_m <= 0.0:
            raise ValueError("radius ratio and axle length must be positive")
        left = 2.0 * WHEEL_RADIUS_M / (1.0 + radius_ratio)
        return cls(left, left * radius_ratio, axle_length_m)


def integrate(
    x0_m: float,
    y0_m: float,
    theta0_rad: float,
    dt_s: np.ndarray,
    left_rad_s: np.ndarray,
    right_rad_s: np.ndarray,
    geometry: Geometry,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses after each step (arrays of len(dt_s)), heading not wrapped."""
    distance = 0.5 * (geometry.left_radius_m * left_rad_s + geometry.right_radius_m * right_rad_s) * dt_s
    turn = (geometry.right_radius_m * right_rad_s - geometry.left_radius_m * left_rad_s) * dt_s / geometry.axle_length_m
    return arcs(x0_m, y0_m, theta0_rad, distance, turn)


def arcs(
    x0_m: float, y0_m: float, theta0_rad: float, distance_m: np.ndarray, turn_rad: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poses after each step of ``distance_m`` along an arc that turns ``turn_rad`` (CCW): the
    chord ``ΔS·sinc(Δθ/2)`` along the mid-step heading, exact for wheel speeds held over the step."""
    theta = theta0_rad + np.cumsum(turn_rad)
    theta_before = theta - turn_rad
    chord = distance_m * np.sinc(turn_rad / (2.0 * np.pi))  # np.sinc(x) = sin(πx)/(πx)
    heading = theta_before + 0.5 * turn_rad
    x = x0_m + np.cumsum(chord * np.cos(heading))
    y = y0_m + np.cumsum(chord * np.sin(heading))
    return x, y, theta


@dataclass(frozen=True, slots=True)
class OdometryParams:
    """How the robot executes a command, as ``rollo calibrate`` fits it (the ``[odometry]`` of a
    parameter file, :mod:`rollo.filter.params`); the defaults are the nominal robot."""

    speed_scale: float = 1.0
    turn_scale: float = 1.0
    lag_s: float = 0.0
    heading_offset_rad: float = 0.0
    turn_per_m: float = 0.0  # rad per metre driven: a curve when driving straight (unequal wheels)
    speed_per_turn: float = 0.0  # m per rad: forward speed change per rad/s of turn (< 0: slower in curves)

    def apply(self, odometry: Odometry) -> Odometry:
        """The odometry as the robot executed it: v' = sign(v)·max(speed_scale·|v| +
        speed_per_turn·|w|, 0) (a turn slows the robot down, never reverses it), w' = turn_scale·w
        + turn_per_m·v, stamped ``lag_s`` later."""
        v, w = unicycle_of_wheel_speeds(odometry.left_rad_s, odometry.right_rad_s)
        left, right = unicycle_wheel_speeds(*self.executed(v, w))
        return Odometry(odometry.t_s + self.lag_s, left, right)

    def executed(self, v_m_s: np.ndarray, w_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(forward m/s, turn rad/s CCW) the robot executes for a commanded (v, w), without the lag."""
        forward = self.speed_scale * v_m_s
        if self.speed_per_turn:
            forward = np.sign(v_m_s) * np.maximum(
                self.speed_scale * np.abs(v_m_s) + self.speed_per_turn * np.abs(w_rad_s), 0.0
            )
        return forward, self.turn_scale * w_rad_s + self.turn_per_m * v_m_s

    def rollo_wheels(self, axle_length_m: float = AXLE_LENGTH_M) -> tuple[float, float]:
        """Rollo's two UMBmark errors behind this fit: (wheel radius ratio E_d = r_R/r_L, effective
        axle length m). With r_R,L = r(1 ± ε): w' = (L/L')·w + (2ε/L')·v."""
        effective = axle_length_m / self.turn_scale
        epsilon = self.turn_per_m * effective / 2.0
        return (1.0 + epsilon) / (1.0 - epsilon), effective

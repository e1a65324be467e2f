"""Differential-drive kinematics on arrays (pure).

Each step holds the wheel speeds constant, so the robot moves on a circular arc; the step is
integrated exactly: ``Δθ = (r_R ω_R − r_L ω_L)·dt / b`` and the chord ``ΔS·sinc(Δθ/2)`` along the
mid-step heading. Heading is counter-clockwise positive (a faster left wheel turns clockwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollo.robot import AXLE_LENGTH_M, WHEEL_RADIUS_M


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
    theta = theta0_rad + np.cumsum(turn)
    theta_before = theta - turn
    chord = distance * np.sinc(turn / (2.0 * np.pi))  # np.sinc(x) = sin(πx)/(πx)
    heading = theta_before + 0.5 * turn
    x = x0_m + np.cumsum(chord * np.cos(heading))
    y = y0_m + np.cumsum(chord * np.sin(heading))
    return x, y, theta

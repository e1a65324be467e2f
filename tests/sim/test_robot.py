"""Simulated Rollo: exact kinematics, systematic errors as UMBmark predicts, seeded noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollo.robot.kinematics import WHEEL_RADIUS_M, Geometry
from rollo.robot.model import ROTATE_LEFT_YAW_RATE_RAD_S, ROTATE_RIGHT_YAW_RATE_RAD_S, forward_wheel_speeds
from rollo.robot.protocol import STOP, Mode, encode
from rollo.robot.square import Direction, Phase, Step, StepTiming, umbmark
from rollo.sim.robot import SimConfig, SimSamples, SimulatedRollo

FORWARD_25 = encode(Mode.FORWARD, 25, 25)
LEFT = encode(Mode.ROTATE_LEFT, 6, 6)
RIGHT = encode(Mode.ROTATE_RIGHT, 6, 6)
QUARTER_CCW_S = (math.pi / 2) / ROTATE_LEFT_YAW_RATE_RAD_S
QUARTER_CW_S = (math.pi / 2) / -ROTATE_RIGHT_YAW_RATE_RAD_S


def drive_square(
    robot: SimulatedRollo, direction: Direction, forward_s: float, square: int
) -> tuple[list[StepTiming], list[SimSamples]]:
    """Four legs with exact 90° turns, commands applied at odd instants (not on the grid)."""
    turn, turn_s = (LEFT, QUARTER_CCW_S) if direction is Direction.CCW else (RIGHT, QUARTER_CW_S)
    timings, out = [], []
    for leg in range(1, 5):
        for phase, datagram, duration in ((Phase.FORWARD, FORWARD_25, forward_s), (Phase.TURN, turn, turn_s)):
            start = robot.t_s
            robot.command(datagram)
            out.append(robot.advance_to(start + duration))
            timings.append(StepTiming(Step(phase, square, leg, direction, datagram, 3, duration), start, robot.t_s))
    robot.command(STOP)
    out.append(robot.advance_to(robot.t_s + 0.0371))
    return timings, out


def analyse(timings: list[StepTiming], parts: list[SimSamples]):  # type: ignore[no-untyped-def]
    merged = SimSamples.concatenate(parts)
    return umbmark(timings, merged.truth, "sim")


def test_perfect_robot_closes_the_square() -> None:
    for direction in Direction:
        robot = SimulatedRollo(SimConfig(), start_s=100.0)
        robot.advance_to(100.0123)
        timings, parts = drive_square(robot, direction, forward_s=5.0, square=1)
        result = analyse(timings, parts).squares[0]
        assert result.position_error_m < 1e-3
        assert abs(math.degrees(result.heading_error_rad)) < 0.1
        # and the legs really were driven: 5 s at 25 % is about 0.77 m
        merged = SimSamples.concatenate(parts)
        assert np.ptp(merged.truth.xy[:, 0]) == pytest.approx(
            5.0 * forward_wheel_speeds(25, 25).left_rad_s * WHEEL_RADIUS_M, rel=1e-6
        )


def test_radius_ratio_moves_end_points_as_umbmark_predicts() -> None:
    # Small-angle UMBmark analysis of a type-B error (E_d = r_R/r_L): each straight leg of length
    # L curves by β = ω·(r_R − r_L)·T/b; with exact 90° turns the end point error in the start
    # frame is L·β·Σ(k + ½)·n_k over the legs' left normals n_k: CCW → (+2Lβ, −2Lβ),
    # CW → (−2Lβ, −2Lβ). Heading error 4β in both directions.
    ratio, forward_s = 1.01, 0.5
    geometry = Geometry.with_errors(ratio)
    omega = forward_wheel_speeds(25, 25).left_rad_s
    beta = omega * (geometry.right_radius_m - geometry.left_radius_m) * forward_s / geometry.axle_length_m
    leg_m = omega * WHEEL_RADIUS_M * forward_s
    results = {}
    for square, direction in enumerate((Direction.CW, Direction.CCW), start=1):
        robot = SimulatedRollo(SimConfig(radius_ratio=ratio), start_s=0.0)
        timings, parts = drive_square(robot, direction, forward_s, square)
        results[direction] = analyse(timings, parts).squares[0]
    scale = 2 * leg_m * beta
    cw, ccw = results[Direction.CW], results[Direction.CCW]
    assert cw.error_x_m == pytest.approx(-scale, rel=0.25)
    assert cw.error_y_m == pytest.approx(-scale, rel=0.25)
    assert ccw.error_x_m == pytest.approx(scale, rel=0.25)
    assert ccw.error_y_m == pytest.approx(-scale, rel=0.25)
    assert cw.heading_error_rad == pytest.approx(4 * beta, rel=0.05)
    assert ccw.heading_error_rad == pytest.approx(4 * beta, rel=0.05)
    assert 1e-3 < scale < 1e-2  # millimetres, as a 1 % diameter error on a 8 cm leg should give


def test_axle_length_error_changes_turns_only() -> None:
    robot = SimulatedRollo(SimConfig(axle_length_m=0.0205 * 1.05), start_s=0.0)
    robot.command(LEFT)
    robot.advance_to(QUARTER_CCW_S)
    assert robot.pose[2] == pytest.approx(math.pi / 2 / 1.05, rel=1e-9)


def test_grid_and_mocap_samples() -> None:
    config = SimConfig(mocap_latency_s=0.02, mocap_position_noise_m=0.001, seed=3)
    robot = SimulatedRollo(config, start_s=10.0)
    robot.command(FORWARD_25)
    a = robot.advance_to(10.5)
    b = robot.advance_to(10.5 + 1e-4)
    c = robot.advance_to(11.0)
    merged = SimSamples.concatenate([a, b, c])
    truth = merged.truth
    assert len(truth) == 121  # 10.0 .. 11.0 at 120 Hz, each sample once
    assert np.all(np.diff(truth.t_s) > 0)
    assert truth.t_s[-1] == pytest.approx(11.0)
    assert np.array_equal(merged.mocap_arrival_s, merged.mocap.t_s + 0.02)
    residual = np.hypot(*(merged.mocap.xy - truth.xy).T)
    assert 0.0005 < float(np.sqrt(np.mean(residual**2))) / math.sqrt(2) < 0.002
    assert merged.mocap_valid.all()


def test_seeded_noise_is_deterministic_and_independent_of_advance_steps() -> None:
    def run(steps: list[float], seed: int) -> tuple[float, float, float]:
        robot = SimulatedRollo(SimConfig(wheel_noise=0.05, seed=seed), start_s=0.0)
        robot.command(FORWARD_25)
        for t in steps:
            robot.advance_to(t)
        return robot.pose

    coarse = run([3.0], seed=7)
    fine = run([0.3 * k for k in range(1, 11)], seed=7)
    assert coarse == pytest.approx(fine, abs=1e-12)
    assert run([3.0], seed=7) == coarse
    assert run([3.0], seed=8) != coarse


def test_dropouts_come_in_bursts_with_the_asked_fraction() -> None:
    robot = SimulatedRollo(SimConfig(mocap_dropout=0.2, mocap_dropout_mean_s=0.25, seed=1), start_s=0.0)
    valid = robot.advance_to(600.0).mocap_valid
    assert valid.mean() == pytest.approx(0.8, abs=0.03)
    starts = np.flatnonzero(np.diff(valid.astype(int)) == -1)
    mean_burst_samples = (~valid).sum() / len(starts)
    assert mean_burst_samples == pytest.approx(0.25 * 120, rel=0.2)


def test_bad_config() -> None:
    with pytest.raises(ValueError, match="radius ratio"):
        SimConfig(radius_ratio=0.0)
    with pytest.raises(ValueError, match="mocap dropout"):
        SimConfig(mocap_dropout=1.0)

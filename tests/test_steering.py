"""Closed-loop square: legs and turns on the model's dead reckoning, among Rollo's commands."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from rollo.errors import PlanError
from rollo.io.clock import VirtualClock
from rollo.robot.kinematics import AXLE_LENGTH_M, Geometry, OdometryParams, integrate
from rollo.robot.model import datagram_wheel_speeds
from rollo.robot.protocol import Mode, encode
from rollo.robot.square import ClosedLoop, Phase, StepTiming, _Steering, run_plan, square_plan
from rollo.robot.steering import DONE_WITHIN_S, leg_candidates, motion_of

START_S = 1.8e9  # a wall-clock-like origin: its float resolution is what stalled an early version

#: The simulated robot of the UMBmark loop and the odometry fit that describes it exactly:
#: w' = (L/L')·w + (2ε/L')·v with r_R,L = r(1 ± ε), E_d = (1 + ε)/(1 − ε) = 1.02.
GEOMETRY = Geometry.with_errors(1.02, 0.022)
EPSILON = 0.02 / 2.02
FIT = OdometryParams(turn_scale=AXLE_LENGTH_M / 0.022, turn_per_m=2.0 * EPSILON / 0.022)


def _drive(
    steps: int, loop: ClosedLoop, order: int = 1, *, resend: bool = True
) -> tuple[_Steering, list[tuple[float, bytes]], float, float]:
    """Run the plan's first ``steps`` steps on a virtual clock: the steering, what was sent (time,
    datagram), the time the last step took and the end time."""
    plan = square_plan(order, closed_loop=loop)
    clock = VirtualClock(start_s=START_S)
    sent: list[tuple[float, bytes]] = []
    steering = _Steering(loop)
    started = clock.now_s()
    for step in plan[:steps]:
        started = clock.now_s()
        steering.run(step, lambda d: sent.append((clock.now_s(), d)), clock, None, 0.5, resend=resend)
    return steering, sent, clock.now_s() - started, clock.now_s()


def _true_end(sent: list[tuple[float, bytes]], end_s: float, geometry: Geometry) -> tuple[float, float, float]:
    """Where a robot of ``geometry`` ends when it executes ``sent`` (each held to the next), from
    the origin: the model's wheel speeds, turned into motion by its own wheels."""
    t = np.array([s[0] for s in sent] + [end_s])
    wheels = [datagram_wheel_speeds(d) for _, d in sent]
    x, y, theta = integrate(
        0.0,
        0.0,
        0.0,
        np.diff(t),
        np.array([w.left_rad_s for w in wheels]),
        np.array([w.right_rad_s for w in wheels]),
        geometry,
    )
    return float(x[-1]), float(y[-1]), float(theta[-1])


def test_the_candidates_are_each_wheel_at_its_level_or_a_neighbour() -> None:
    assert [d.hex(" ").upper() for d in leg_candidates((12, 12))] == [
        "7C 55 11",  # the leg's own pair first: it sets the speed
        "7C 55 10",
        "7C 55 25",
        "7C 50 11",
        "7C 50 10",
        "7C 50 25",
        "7C 56 11",
        "7C 56 10",
        "7C 56 25",
    ]
    assert [d.hex(" ").upper() for d in leg_candidates((6, 56))] == [
        "7C 50 24",
        "7C 50 1D",
        "7C 55 24",
        "7C 55 1D",
    ]


def test_a_nominal_leg_ends_on_its_length_not_on_the_tick_grid() -> None:
    steering, sent, took_s, _ = _drive(1, ClosedLoop(1.81))
    v = motion_of(encode(Mode.FORWARD, 12, 12), OdometryParams()).v_m_s
    assert steering.pose.x_m == pytest.approx(1.81, abs=v * DONE_WITHIN_S)  # on the tick grid: up to 7 mm
    assert abs(steering.pose.y_m) < 1e-4 and abs(steering.pose.theta_rad) < 2e-3
    # 12/12 curves right by 0.09 mrad/s in the model: now and then a 12/19 (left) makes up, and a
    # 19/12 takes back what the tick's quantum of 8 mrad turned too far
    counts = {d.hex(" ").upper(): sum(1 for _, x in sent if x == d) for d in {d for _, d in sent}}
    assert counts["7C 55 11"] > 0.7 * len(sent) and set(counts) == {"7C 55 11", "7C 55 25", "7C 56 11"}
    assert took_s == pytest.approx(1.81 / v, rel=0.03)
    # the first send three times 10 ms apart, then one a tick
    gaps = np.diff([t for t, _ in sent])
    assert list(gaps[:3]) == pytest.approx([0.01, 0.01, 0.08])
    assert sent[1][1] == sent[2][1] == sent[0][1] == bytes.fromhex("7C 55 11")


def test_a_turn_ends_on_its_angle_with_the_originals_bytes() -> None:
    after_leg, _, _, _ = _drive(1, ClosedLoop(1.81))
    steering, sent, took_s, _ = _drive(2, ClosedLoop(1.81, math.radians(90.0)))
    turn = [d for t, d in sent if d[0] == 0x7E]
    assert turn and set(turn) == {bytes.fromhex("7E 55 11")}  # the order-1 square turns left
    assert steering.pose.theta_rad == pytest.approx(math.pi / 2, abs=0.268 * DONE_WITHIN_S)
    # from the leg's end heading (−2.1 mrad: 12/12 is not quite straight) to the square's 90°
    assert took_s == pytest.approx((math.pi / 2 - after_leg.pose.theta_rad) / 0.268, abs=DONE_WITHIN_S)


def test_with_the_fit_a_leg_mixes_commands_and_the_true_robot_drives_straight() -> None:
    _, sent, _, end_s = _drive(1, ClosedLoop(1.81, odometry=FIT))
    used = {d.hex(" ").upper() for _, d in sent}
    assert {"7C 55 11", "7C 56 11"} <= used  # 12/12 curves left on this robot, 19/12 a little right
    x, y, theta = _true_end(sent, end_s, GEOMETRY)
    assert x == pytest.approx(1.81, abs=0.002)
    assert abs(y) < 0.005 and abs(theta) < math.radians(0.5)
    # without the fit the same robot ends the leg far to the left, turned by 93°
    _, nominal, _, nominal_end_s = _drive(1, ClosedLoop(1.81))
    _, y_nominal, theta_nominal = _true_end(nominal, nominal_end_s, GEOMETRY)
    assert y_nominal > 1.0 and math.degrees(theta_nominal) == pytest.approx(93.4, abs=0.5)


def test_with_the_fit_the_true_robot_turns_by_the_angle() -> None:
    _, sent, _, end_s = _drive(2, ClosedLoop(1.81, odometry=FIT))
    _, _, theta = _true_end(sent, end_s, GEOMETRY)
    assert math.degrees(theta) == pytest.approx(90.0, abs=0.5)
    _, nominal, _, nominal_end_s = _drive(2, ClosedLoop(1.81))
    _, _, theta_nominal = _true_end(nominal, nominal_end_s, GEOMETRY)
    assert math.degrees(theta_nominal) > 170.0  # the 93° curve and a short turn of 83.9°


def test_without_a_driver_in_the_path_a_kept_command_is_not_sent_again() -> None:
    """On a virtual clock (no driver, no watchdog in the path) a leg sends a command when it
    changes (three times), not at each tick that keeps it: the same motion, the same end."""
    loop = ClosedLoop(1.81, odometry=FIT)
    runs: dict[bool, tuple[float, float, float, list[tuple[float, bytes]], float]] = {}
    for resend in (True, False):
        steering, sent, _, end_s = _drive(2, loop, resend=resend)
        pose = steering.pose
        runs[resend] = (pose.x_m, pose.y_m, pose.theta_rad, sent, end_s)
    *every_end, every, every_s = runs[True]
    *kept_end, kept, kept_s = runs[False]
    assert kept_end == every_end and kept_s == every_s
    assert _true_end(kept, kept_s, GEOMETRY) == pytest.approx(_true_end(every, every_s, GEOMETRY), abs=1e-12)
    assert 9 <= len(kept) < len(every)
    # a datagram follows its own twin only as one of its three repeats, 10 ms apart
    for (t0, d0), (t1, d1) in itertools.pairwise(kept):
        assert d0 != d1 or t1 - t0 == pytest.approx(0.01)


def test_the_closed_loop_plan_carries_targets_and_the_models_times() -> None:
    plan = square_plan(2, closed_loop=ClosedLoop(1.0, math.radians(90.0)))
    v = motion_of(encode(Mode.FORWARD, 12, 12), OdometryParams()).v_m_s
    forward, turn, around = plan[0], plan[1], plan[8]
    assert forward.phase is Phase.FORWARD and forward.target == 1.0
    assert forward.duration_s == pytest.approx(1.0 / v)
    assert turn.phase is Phase.TURN and turn.target == pytest.approx(-math.pi / 2)  # order 2 starts cw
    assert turn.duration_s == pytest.approx((math.pi / 2) / 0.334)
    assert around.phase is Phase.TURN_AROUND and around.target == pytest.approx(-math.pi)
    assert plan[9].target == 1.0 and plan[10].target == pytest.approx(math.pi / 2)  # then ccw
    assert plan[-1].target is None and plan[-1].phase is Phase.STOP


def test_a_whole_closed_loop_square_keeps_its_timings_for_the_analysis() -> None:
    loop = ClosedLoop(0.2, math.radians(90.0))
    clock = VirtualClock(start_s=START_S)
    sent: list[bytes] = []
    timings: list[StepTiming] = []
    run_plan(square_plan(2, closed_loop=loop), sent.append, clock, timings=timings, closed_loop=loop)
    assert [t.step.label for t in timings][:3] == [
        "square 1 (cw): leg 1 forward",
        "square 1 (cw): leg 1 turn",
        "square 1 (cw): leg 2 forward",
    ]
    assert len(timings) == 2 * 8 + 1 + 1
    assert sent[-10:] == [bytes.fromhex("7B 50 10")] * 10
    assert all(b.start_s >= a.end_s - 1e-6 for a, b in itertools.pairwise(timings))


@pytest.mark.parametrize(
    ("loop", "message"),
    [
        (ClosedLoop(0.0), "leg length must be 0..100 m, got 0"),
        (ClosedLoop(1.0, math.radians(400.0)), "turn angle must be 0..360°, got 400"),
    ],
)
def test_bad_goals_are_plan_errors(loop: ClosedLoop, message: str) -> None:
    with pytest.raises(PlanError, match=f"^{message}$"):
        square_plan(1, closed_loop=loop)

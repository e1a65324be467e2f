"""Square-test plan, runner on a virtual clock, and the UMBmark analysis."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollo.errors import PlanError
from rollo.io.clock import VirtualClock
from rollo.numerics.trajectory import Trajectory
from rollo.robot.square import (
    Direction,
    Phase,
    Step,
    StepTiming,
    format_summary,
    parse_speed,
    plan_duration_s,
    run_plan,
    square_plan,
    umbmark,
)

FWD = bytes.fromhex("7C 55 11")
LEFT = bytes.fromhex("7E 55 11")  # the original's turns carry the 12 % bytes
RIGHT = bytes.fromhex("7F 55 11")
STOP = bytes.fromhex("7B 50 10")


def ticks_after(duration_s: float, tick_s: float = 0.1) -> int:
    """How many times a step's command is sent again at the driver's tick after its first three
    (on the wall clock): at start + k·tick, k = 1, 2, … while before its end."""
    return math.ceil(duration_s / tick_s - 1e-9) - 1


def expected_wire(order: int, forward: bytes = FWD, held_s: tuple[float, float] | None = None) -> list[bytes]:
    """The datagrams of a square of ``order``: each command 3 times, and with ``held_s``
    (forward, turn: a wall-clock run) again at every tick while it holds; the stop 10 times."""
    forward_s, turn_s = held_s or (0.0, 0.0)

    def group(datagram: bytes, duration_s: float) -> list[bytes]:
        return [datagram] * (3 + (ticks_after(duration_s) if held_s is not None else 0))

    out: list[bytes] = []
    for square in range(1, order + 1):
        turn = LEFT if (order - square + 1) % 2 == 1 else RIGHT
        out += (group(forward, forward_s) + group(turn, turn_s)) * 4
        if square < order:
            out += group(turn, 2 * turn_s)
    return out + [STOP] * 10


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_plan_on_the_wire(order: int) -> None:
    plan = square_plan(order, 25.0, 6.0)
    wire = [step.datagram for step in plan for _ in range(step.repeats)]
    assert wire == expected_wire(order)


def test_plan_order_2_structure() -> None:
    plan = square_plan(2, 2.5, 0.75, speed=(19, 19))
    assert [s.direction for s in plan[:8]] == [Direction.CW] * 8
    assert plan[8].phase is Phase.TURN_AROUND and plan[8].duration_s == 1.5
    assert plan[8].datagram == RIGHT
    assert [s.direction for s in plan[9:17]] == [Direction.CCW] * 8
    assert plan[-1] == Step(Phase.STOP, 0, 0, None, STOP, 10, 0.0)
    assert plan[0].datagram == bytes.fromhex("7C 56 25")
    assert plan_duration_s(plan) == pytest.approx(2 * 4 * (2.5 + 0.75) + 1.5)
    assert plan[3].label == "square 1 (cw): leg 2 turn"


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"order": 0}, "order must be in 1..100, got 0"),
        ({"order": 101}, "order must be in 1..100, got 101"),
        ({"order": 1, "forward_time_s": -1.0}, "forward time must be 0.1..3600 s, got -1"),
        ({"order": 1, "turn_time_s": 0.0}, "turn time must be 0.1..3600 s, got 0"),
        ({"order": 1, "turn_time_s": math.nan}, "turn time must be 0.1..3600 s, got nan"),
    ],
)
def test_plan_rejects(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(PlanError, match=message):
        square_plan(**kwargs)  # type: ignore[arg-type]


def test_parse_speed() -> None:
    assert parse_speed("12") == (12, 12)
    assert parse_speed("12/19") == (12, 19)
    for bad in ("13", "12/19/25", "fast", ""):
        with pytest.raises(PlanError):
            parse_speed(bad)


def test_run_plan_on_virtual_clock_honours_fractional_durations() -> None:
    clock = VirtualClock(start_s=1000.0)
    sent: list[tuple[float, bytes]] = []
    plan = square_plan(1, 0.25, 0.125)
    timings = run_plan(plan, lambda d: sent.append((clock.now_s(), d)), clock)
    starts = [t.start_s - 1000.0 for t in timings]
    assert starts == pytest.approx([0.0, 0.25, 0.375, 0.625, 0.75, 1.0, 1.125, 1.375, 1.5])
    # three sends per command, 10 ms apart, from the step start
    assert [t - 1000.0 for t, _ in sent[:3]] == pytest.approx([0.0, 0.01, 0.02])
    assert [d for _, d in sent] == expected_wire(1)
    assert clock.now_s() - 1000.0 == pytest.approx(1.5 + 9 * 0.01)


def _timings(direction: Direction, square: int, t0: float) -> list[StepTiming]:
    steps = []
    for leg in range(1, 5):
        steps.append(StepTiming(Step(Phase.FORWARD, square, leg, direction, FWD, 3, 1.0), t0, t0 + 1))
        steps.append(StepTiming(Step(Phase.TURN, square, leg, direction, LEFT, 3, 1.0), t0 + 1, t0 + 2))
        t0 += 2
    return steps


def test_umbmark_known_offsets() -> None:
    # Square 1 (cw) starts at (1, 2) heading +90° and ends 3 cm ahead and 1 cm to the right of
    # where it started, turned by +2°; square 2 (ccw) starts at the origin heading 0 and ends at
    # (−0.02, 0.04), turned −1°.
    t = np.array([0.0, 8.0, 8.001, 16.0, 24.0])
    x = np.array([1.0, 1.0 + 0.01, 0.0, 0.0, -0.02])
    y = np.array([2.0, 2.0 + 0.03, 0.0, 0.0, 0.04])
    th = np.radians([90.0, 92.0, 0.0, 0.0, -1.0])
    timings = _timings(Direction.CW, 1, 0.0) + _timings(Direction.CCW, 2, 16.0)
    summary = umbmark(timings, Trajectory(t, np.column_stack([x, y, th])), "test")
    cw, ccw = summary.squares
    assert (cw.error_x_m, cw.error_y_m) == pytest.approx((0.03, -0.01), abs=1e-12)
    assert math.degrees(cw.heading_error_rad) == pytest.approx(2.0)
    assert (ccw.error_x_m, ccw.error_y_m) == pytest.approx((-0.02, 0.04), abs=1e-12)
    assert math.degrees(ccw.heading_error_rad) == pytest.approx(-1.0)
    assert summary.e_max_syst_m == pytest.approx(math.hypot(0.02, 0.04))
    text = format_summary(summary)
    assert "E_max,syst = 44.7 mm" in text


def test_umbmark_skips_incomplete_squares_and_needs_both_directions() -> None:
    timings = _timings(Direction.CCW, 1, 0.0) + _timings(Direction.CW, 2, 8.0)[:5]
    t = np.array([0.0, 20.0])
    summary = umbmark(timings, Trajectory(t, np.zeros((2, 3))), "test")
    assert [s.square for s in summary.squares] == [1]
    assert summary.e_max_syst_m is None
    assert "needs both directions" in format_summary(summary)


def test_an_interrupted_simulated_square_does_not_say_it_had_no_simulator() -> None:
    """Issue 26: a ``square --realtime`` stopped at once said "no simulator, no mocap" though the
    simulator ran; only a run without a truth says that."""
    from pathlib import Path

    from rollo.run.square import SquareOutcome, describe_outcome

    early = SquareOutcome(Path("s.rrd"), 10, (), None, "SIGINT", "the simulator", has_truth=True)
    lines = describe_outcome(early, 6.0)
    assert lines[1] == "no UMBmark summary: the run ended before a step of the square was done"
    assert not any("no simulator" in line for line in lines)
    blind = SquareOutcome(Path("s.rrd"), 10, (), None, None, "robot 10.0.0.2:900")
    assert "no ground truth (no simulator, no mocap): no UMBmark summary" in describe_outcome(blind, 6.0)


def test_square_settings_refuse_what_the_command_line_does() -> None:
    """Issue 26, item 3: the plan is checked by the settings, so the Python API gives the CLI's
    errors; a robot's square runs on the wall clock."""
    from rollo.errors import PlanError
    from rollo.run.square import SquareSettings

    with pytest.raises(PlanError, match=r"order must be in 1\.\.100, got 0"):
        SquareSettings(order=0)
    with pytest.raises(PlanError, match="the virtual-clock simulator runs at most 4 h"):
        SquareSettings(order=100, forward_time_s=3600.0)
    on_robot = SquareSettings(order=100, forward_time_s=3600.0, robot="127.0.0.1:9")
    assert on_robot.realtime
    # a timed step beside its closed-loop twin, given at the default time too: which would win?
    with pytest.raises(PlanError, match="--forward-time times a leg, --leg-length ends it on dead reckoning"):
        SquareSettings(forward_time_s=25.0, leg_length_m=1.0)
    with pytest.raises(PlanError, match="--turn-time times a leg, --turn-angle ends it on dead reckoning"):
        SquareSettings(turn_time_s=6.0, turn_angle_rad=1.0)
    with pytest.raises(PlanError, match=r"leg length must be 0\.\.100 m, got 0"):
        SquareSettings(leg_length_m=0.0)


def test_square_settings_closed_loop_defaults() -> None:
    """Either closed-loop goal makes the square closed loop; the other takes its default: the
    leg what the forward time drives at the speed in the model, the turn 90°."""
    from rollo.run.square import SquareSettings

    assert SquareSettings().closed_loop is None and SquareSettings(forward_time_s=3.0).forward_s == 3.0
    turned = SquareSettings(turn_angle_rad=math.pi / 3)
    assert turned.closed_loop is not None and turned.closed_loop.turn_angle_rad == math.pi / 3
    assert turned.closed_loop.leg_length_m == 1.811  # 25 s at 12 % in the model
    timed_forward = SquareSettings(forward_time_s=10.0, turn_angle_rad=math.pi / 3)
    assert timed_forward.closed_loop is not None and timed_forward.closed_loop.leg_length_m == 0.724
    legged = SquareSettings(leg_length_m=1.0)
    assert legged.closed_loop is not None and legged.closed_loop.turn_angle_rad == math.pi / 2

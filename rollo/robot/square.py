"""Square test of order n (UMBmark-like): the plan (pure), its runner, and the analysis.

Plan, as the original: forward for ``forward_time_s``, turn on the spot for ``turn_time_s``,
four times per square; each command sent 3 times; for n > 1 a turn-around of 2·turn_time
between squares, and the next square in the other direction (the remaining order's parity picks
it: odd turns left/CCW, even right/CW); finally stop, sent 10 times. Fixed here: durations are
fractional, and the forward speed is a parameter.

The turn-around rotates in the direction of the square it follows.

Closed loop (:class:`ClosedLoop`, ``rollo square --leg-length --turn-angle``): each leg and turn
ends on the model's dead reckoning instead of a time, the leg steered among Rollo's discrete
commands (:mod:`rollo.robot.steering`); the turn-around turns twice the turn angle.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum

import numpy as np

from rollo.errors import PlanError
from rollo.io.clock import Clock
from rollo.numerics.angles import wrap_angle
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import OdometryParams
from rollo.robot.protocol import STOP, Mode, decode_datagram, encode, hex_string, level_index
from rollo.robot.steering import (
    MAX_OVERRUN,
    TICK_S,
    Leg,
    Motion,
    Pose,
    advance,
    choose,
    estimate_s,
    leg_done,
    leg_hold_s,
    leg_motions,
    motion_of,
    turn_done,
    turn_hold_s,
)

COMMAND_REPEATS = 3
STOP_REPEATS = 10
#: Gap between the repeats of one command (s): spread a little, so that one burst of Wi-Fi loss
#: does not take all three. The original sent them back to back.
REPEAT_GAP_S = 0.01

DEFAULT_FORWARD_TIME_S = 25.0
DEFAULT_TURN_TIME_S = 6.0
DEFAULT_SPEED = (12, 12)


class Direction(StrEnum):
    """Turn direction of a square, as UMBmark names it."""

    CCW = "ccw"  # left turns
    CW = "cw"  # right turns


class Phase(StrEnum):
    FORWARD = "forward"
    TURN = "turn"
    TURN_AROUND = "turn-around"
    STOP = "stop"


@dataclass(frozen=True, slots=True)
class Step:
    """One command of the plan, held for ``duration_s`` from its first send."""

    phase: Phase
    square: int  # 1-based; 0 for the final stop
    leg: int  # 1..4 for legs; 0 otherwise
    direction: Direction | None
    datagram: bytes
    repeats: int
    duration_s: float  # closed loop: the model's estimate
    target: float | None = None  # closed loop: metres to drive, or radians to turn (CCW positive)

    @property
    def label(self) -> str:
        if self.phase is Phase.STOP:
            return "stop"
        if self.phase is Phase.TURN_AROUND:
            return f"square {self.square}: turn-around"
        direction = self.direction.value if self.direction else ""
        return f"square {self.square} ({direction}): leg {self.leg} {self.phase.value}"


def parse_speed(text: str) -> tuple[int, int]:
    """``"12"`` → (12, 12); ``"12/19"`` → (12, 19). Levels must be Rollo's."""
    parts = text.replace(",", "/").split("/")
    try:
        values = tuple(int(p) for p in parts)
    except ValueError:
        raise PlanError(f"bad speed {text!r}: expected a level like 12 or a pair like 12/19") from None
    if len(values) == 1:
        values = (values[0], values[0])
    if len(values) != 2:
        raise PlanError(f"bad speed {text!r}: expected a level like 12 or a pair like 12/19")
    for value in values:
        try:
            level_index(value)
        except ValueError as exc:
            raise PlanError(str(exc)) from None
    return values[0], values[1]


def direction_of(remaining_order: int) -> Direction:
    """Odd remaining order turns left (CCW), even turns right (CW)."""
    return Direction.CCW if remaining_order % 2 == 1 else Direction.CW


#: Level bytes of the on-spot turns: the original's `7E 55 11` / `7F 55 11`, whatever --speed is
#: (the wheel model's turn rate does not depend on them).
TURN_LEVEL_PCT = 12


def rotation_datagram(direction: Direction) -> bytes:
    """The on-spot turn of a square in ``direction``, as the original sent it."""
    mode = Mode.ROTATE_LEFT if direction is Direction.CCW else Mode.ROTATE_RIGHT
    return encode(mode, TURN_LEVEL_PCT, TURN_LEVEL_PCT)


#: Bounds of a plan: UMBmark runs a few squares; a step must outlast its 3 sends 10 ms apart.
MAX_ORDER = 100
MIN_STEP_S = 0.1
MAX_STEP_S = 3600.0


def step_time_problem(value_s: float) -> str | None:
    """What is wrong with a leg or turn time (None: nothing)."""
    if not math.isfinite(value_s) or not MIN_STEP_S <= value_s <= MAX_STEP_S:
        return f"must be {MIN_STEP_S:g}..{MAX_STEP_S:g} s, got {value_s:g}"
    return None


#: Bounds of a closed-loop square.
MAX_LEG_LENGTH_M = 100.0
MAX_TURN_ANGLE_DEG = 360.0


@dataclass(frozen=True, slots=True)
class ClosedLoop:
    """Legs and turns that end on the model's dead reckoning (the nominal wheel model, or a fit)."""

    leg_length_m: float
    turn_angle_rad: float = math.pi / 2.0
    odometry: OdometryParams = field(default_factory=OdometryParams)
    tick_s: float = TICK_S

    def problem(self) -> str | None:
        """What is wrong with the goals (None: nothing)."""
        if not (math.isfinite(self.leg_length_m) and 0.0 < self.leg_length_m <= MAX_LEG_LENGTH_M):
            return f"leg length must be 0..{MAX_LEG_LENGTH_M:g} m, got {self.leg_length_m:g}"
        angle_deg = math.degrees(self.turn_angle_rad)
        if not (math.isfinite(angle_deg) and 0.0 < angle_deg <= MAX_TURN_ANGLE_DEG):
            return f"turn angle must be 0..{MAX_TURN_ANGLE_DEG:g}°, got {angle_deg:g}"
        return None


def _closed_step(step: Step, target: float, odometry: OdometryParams) -> Step:
    """``step`` with a dead-reckoning target and the model's time for it as its duration."""
    motion = motion_of(step.datagram, odometry)
    rate = motion.v_m_s if step.phase is Phase.FORWARD else motion.w_rad_s
    duration_s = estimate_s(target, rate)
    if not duration_s <= MAX_STEP_S:
        what = "drives forward" if step.phase is Phase.FORWARD else f"turns {step.direction}"
        raise PlanError(
            f"the model (with these odometry parameters) hardly {what}: {hex_string(step.datagram)} gives"
            f" {rate:.4g} {'m' if step.phase is Phase.FORWARD else 'rad'}/s"
        )
    return replace(step, duration_s=duration_s, target=target)


def square_plan(
    order: int,
    forward_time_s: float = DEFAULT_FORWARD_TIME_S,
    turn_time_s: float = DEFAULT_TURN_TIME_S,
    speed: tuple[int, int] = DEFAULT_SPEED,
    closed_loop: ClosedLoop | None = None,
) -> list[Step]:
    """The command sequence of a square test of order ``order``: timed, or closed loop."""
    if not 1 <= order <= MAX_ORDER:
        raise PlanError(f"order must be in 1..{MAX_ORDER}, got {order}")
    for name, value in (("forward time", forward_time_s), ("turn time", turn_time_s)):
        problem = step_time_problem(value)
        if problem is not None:
            raise PlanError(f"{name} {problem}")
    if closed_loop is not None and (problem := closed_loop.problem()) is not None:
        raise PlanError(problem)
    forward = encode(Mode.FORWARD, *speed)
    steps: list[Step] = []
    for square in range(1, order + 1):
        direction = direction_of(order - square + 1)
        turn = rotation_datagram(direction)
        for leg in range(1, 5):
            steps.append(Step(Phase.FORWARD, square, leg, direction, forward, COMMAND_REPEATS, forward_time_s))
            steps.append(Step(Phase.TURN, square, leg, direction, turn, COMMAND_REPEATS, turn_time_s))
        if square < order:
            steps.append(Step(Phase.TURN_AROUND, square, 0, direction, turn, COMMAND_REPEATS, 2.0 * turn_time_s))
    steps.append(Step(Phase.STOP, 0, 0, None, STOP, STOP_REPEATS, 0.0))
    if closed_loop is None:
        return steps
    odometry = closed_loop.odometry
    targets = {
        Phase.FORWARD: closed_loop.leg_length_m,
        Phase.TURN: closed_loop.turn_angle_rad,
        Phase.TURN_AROUND: 2.0 * closed_loop.turn_angle_rad,
    }
    closed: list[Step] = []
    for step in steps:
        target = targets.get(step.phase)
        if target is None:
            closed.append(step)
            continue
        sign = -1.0 if step.phase is not Phase.FORWARD and step.direction is Direction.CW else 1.0
        closed.append(_closed_step(step, sign * target, odometry))
    return closed


def plan_duration_s(plan: Sequence[Step]) -> float:
    """Total time the plan holds its commands (s)."""
    return sum(step.duration_s for step in plan)


@dataclass(frozen=True, slots=True)
class StepTiming:
    """When a step of the plan started and ended on the run's clock (s)."""

    step: Step
    start_s: float
    end_s: float


def run_plan(
    plan: Sequence[Step],
    send: Callable[[bytes], None],
    clock: Clock,
    *,
    on_step: Callable[[Step, float], None] | None = None,
    on_wait: Callable[[Step, float], None] | None = None,
    wait_slice_s: float = 0.5,
    timings: list[StepTiming] | None = None,
    closed_loop: ClosedLoop | None = None,
    repeat_every_s: float | None = None,
) -> list[StepTiming]:
    """Send the plan on ``clock``. Step k starts at the run start plus the durations before it,
    so waits never accumulate drift; a closed-loop step (``step.target``, with ``closed_loop``)
    runs until the dead reckoning reaches its target. A timed step sends its datagram
    ``step.repeats`` times, then (``repeat_every_s``: the driver's tick) again every tick until
    it ends, so a driver or a watchdog in the path (``rollo localize``'s) sees a live command;
    a closed-loop step then sends its command at each of its ticks, else only when it changes.
    ``on_wait(step, remaining_s)`` is called about every ``wait_slice_s`` on a real-time clock,
    for progress display. Completed steps are appended to ``timings`` (if given) as they finish,
    so an interrupted run keeps what it did.
    """
    timings = [] if timings is None else timings
    start_s = clock.now_s()
    offset_s = 0.0
    steering = _Steering(closed_loop) if closed_loop is not None else None
    for step in plan:
        if steering is not None and step.target is not None:
            step_start_s = clock.now_s()
            if on_step is not None:
                on_step(step, step_start_s)
            # a virtual-clock closed loop takes seconds of wall time too: told, at most every
            # wait_slice_s of wall time (its data time runs far ahead)
            told = on_wait if on_wait is None or clock.realtime else _wall_throttled(on_wait, wait_slice_s)
            steering.run(step, send, clock, told, wait_slice_s, resend=repeat_every_s is not None)
            timings.append(StepTiming(step, step_start_s, clock.now_s()))
            offset_s = clock.now_s() - start_s  # a timed step after it starts now
            continue
        step_start_s = max(start_s + offset_s, clock.now_s())
        clock.sleep_until(step_start_s)
        if on_step is not None:
            on_step(step, step_start_s)
        for repeat in range(step.repeats):
            if repeat:
                clock.sleep_until(step_start_s + repeat * REPEAT_GAP_S)
            send(step.datagram)
        offset_s += step.duration_s
        step_end_s = max(start_s + offset_s, clock.now_s())
        _hold(step, send, clock, step_start_s, step_end_s, repeat_every_s, on_wait, wait_slice_s)
        timings.append(StepTiming(step, step_start_s, step_end_s))
    return timings


def _wall_throttled(on_wait: Callable[[Step, float], None], every_s: float) -> Callable[[Step, float], None]:
    """``on_wait``, called at most every ``every_s`` of wall time (and at each new step)."""
    last: list[tuple[Step | None, float]] = [(None, -math.inf)]

    def told(step: Step, remaining_s: float) -> None:
        now = time.monotonic()
        if step is not last[0][0] or now - last[0][1] >= every_s:
            last[0] = (step, now)
            on_wait(step, remaining_s)

    return told


def _hold(
    step: Step,
    send: Callable[[bytes], None],
    clock: Clock,
    start_s: float,
    end_s: float,
    repeat_every_s: float | None,
    on_wait: Callable[[Step, float], None] | None,
    wait_slice_s: float,
) -> None:
    """Hold a timed step's command until ``end_s``: sent again every ``repeat_every_s`` after
    ``start_s`` (None: not again), progress told every ``wait_slice_s`` on a real-time clock."""
    wakes: list[float] = []
    if repeat_every_s is not None and end_s > start_s:
        count = math.ceil((end_s - start_s) / repeat_every_s - 1e-9) - 1
        wakes = [start_s + k * repeat_every_s for k in range(1, count + 1)]
    told_s = -math.inf
    for wake_s in [*wakes, end_s]:
        while on_wait is not None and clock.realtime and (now := clock.now_s()) < wake_s:
            if now - told_s >= wait_slice_s:
                on_wait(step, end_s - now)
                told_s = now
            clock.sleep_until(min(wake_s, now + wait_slice_s))
        clock.sleep_until(wake_s)
        if wake_s < end_s:
            send(step.datagram)


@dataclass(slots=True)
class _Steering:
    """The dead reckoning of a closed-loop square across its steps, and how each step is driven."""

    loop: ClosedLoop
    pose: Pose = field(default_factory=Pose)
    heading_rad: float = 0.0  # where the square means the robot to head (the legs follow it)
    last: bytes = b""  # the datagram last sent

    def _send(self, datagram: bytes, hold_s: float, send: Callable[[bytes], None], clock: Clock) -> float:
        """Send ``datagram`` (a changed command 3 times, inside its hold) at the clock's now; the
        time it went out."""
        sent_s = clock.now_s()
        send(datagram)
        if datagram != self.last:
            for repeat in range(1, COMMAND_REPEATS):
                if repeat * REPEAT_GAP_S >= hold_s:
                    break
                clock.sleep_until(sent_s + repeat * REPEAT_GAP_S)
                send(datagram)
        self.last = datagram
        return sent_s

    def run(
        self,
        step: Step,
        send: Callable[[bytes], None],
        clock: Clock,
        on_wait: Callable[[Step, float], None] | None,
        wait_slice_s: float,
        *,
        resend: bool = True,
    ) -> None:
        """Drive ``step`` to its target; ``resend``: the command goes out at every tick."""
        assert step.target is not None
        odometry, tick_s = self.loop.odometry, self.loop.tick_s
        started_s = clock.now_s()
        limit_s = started_s + MAX_OVERRUN * step.duration_s + 1.0
        forward = step.phase is Phase.FORWARD
        leg = Leg(self.pose, self.heading_rad, step.target)
        motions: list[Motion] = leg_motions(_levels(step.datagram), odometry) if forward else []
        turn = None if forward else motion_of(step.datagram, odometry)
        goal_rad = self.heading_rad + (0.0 if forward else step.target)
        last_wait_s = -math.inf
        carry_rad = 0.0
        # where the held command ends; without ``resend`` (a virtual clock, no driver in the
        # path) a tick that keeps the command sends nothing and lets the clock run on to the
        # next change in one advance: the same motion, far fewer simulator steps
        due_s = started_s
        for _ in range(math.ceil(MAX_OVERRUN * step.duration_s / tick_s) + 100):
            if forward:
                if leg_done(leg, self.pose, motions[0].v_m_s):
                    break
                motion, carry_rad = choose(leg, self.pose, motions, carry_rad, tick_s)
                hold_s = leg_hold_s(leg, self.pose, motion, tick_s)
                remaining_s = (step.target - leg.errors(self.pose)[0]) / motions[0].v_m_s
            else:
                assert turn is not None
                remaining_rad = goal_rad - self.pose.theta_rad
                if turn_done(remaining_rad, turn):
                    break
                motion = turn
                hold_s = turn_hold_s(remaining_rad, motion, tick_s)
                remaining_s = remaining_rad / motion.w_rad_s
            if due_s > limit_s:
                raise _overrun(step, due_s - started_s)
            if on_wait is not None and due_s - last_wait_s >= wait_slice_s:
                on_wait(step, remaining_s)
                last_wait_s = due_s
            if resend or motion.datagram != self.last:
                clock.sleep_until(due_s)
                sent_s = self._send(motion.datagram, hold_s, send, clock)
            else:
                sent_s = due_s
            due_s = sent_s + hold_s
            if resend:
                clock.sleep_until(due_s)
                # the time it was really held: a late wake-up on a wall clock is motion too
                due_s = clock.now_s()
            self.pose = advance(self.pose, motion, due_s - sent_s)
        else:  # out of ticks: the same as out of time
            raise _overrun(step, due_s - started_s)
        clock.sleep_until(due_s)
        if not forward:
            self.heading_rad = goal_rad


def _overrun(step: Step, took_s: float) -> PlanError:
    return PlanError(
        f"{step.label}: the dead reckoning did not reach {target_text(step)} in"
        f" {took_s:.0f} s (the model's estimate {step.duration_s:.0f} s)"
    )


def _levels(datagram: bytes) -> tuple[int, int]:
    decoded = decode_datagram(datagram)
    return decoded.left_pct, decoded.right_pct


def target_text(step: Step) -> str:
    """A closed-loop step's target: ``1.81 m`` or ``+90.0°``."""
    assert step.target is not None
    if step.phase is Phase.FORWARD:
        return f"{step.target:g} m"
    return f"{math.degrees(step.target):+.1f}°"


# --- UMBmark analysis -----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SquareResult:
    """Return error of one square, in the frame of its start pose (x ahead, y to the left)."""

    square: int
    direction: Direction
    start_s: float
    end_s: float
    error_x_m: float
    error_y_m: float
    heading_error_rad: float

    @property
    def position_error_m(self) -> float:
        return math.hypot(self.error_x_m, self.error_y_m)


@dataclass(frozen=True, slots=True)
class Centroid:
    direction: Direction
    x_m: float
    y_m: float
    count: int

    @property
    def radius_m(self) -> float:
        return math.hypot(self.x_m, self.y_m)


@dataclass(frozen=True, slots=True)
class UmbmarkSummary:
    squares: tuple[SquareResult, ...]
    centroids: tuple[Centroid, ...]
    source: str  # where the ground truth came from

    @property
    def e_max_syst_m(self) -> float | None:
        """E_max,syst = max(r_c.g.,cw, r_c.g.,ccw) (Borenstein & Feng 1996); needs both directions."""
        if len(self.centroids) < 2:
            return None
        return max(c.radius_m for c in self.centroids)


def pose_at(poses: Trajectory, at_s: float) -> tuple[float, float, float]:
    """Pose interpolated at ``at_s`` (heading interpolated unwrapped)."""
    return (
        float(np.interp(at_s, poses.t_s, poses.pose[:, 0])),
        float(np.interp(at_s, poses.t_s, poses.pose[:, 1])),
        float(np.interp(at_s, poses.t_s, np.unwrap(poses.theta))),
    )


def square_windows(timings: Sequence[StepTiming]) -> list[tuple[int, Direction, float, float]]:
    """(square, direction, start_s, end_s) of each completed square: first forward leg to the end
    of the 4th turn."""
    windows: dict[int, list[float]] = {}
    directions: dict[int, Direction] = {}
    steps_done: dict[int, int] = {}
    for timing in timings:
        step = timing.step
        if step.phase in (Phase.FORWARD, Phase.TURN) and step.direction is not None:
            window = windows.setdefault(step.square, [timing.start_s, timing.end_s])
            window[1] = timing.end_s
            directions[step.square] = step.direction
            steps_done[step.square] = steps_done.get(step.square, 0) + 1
    complete = [k for k in sorted(windows) if steps_done[k] == 8]
    return [(k, directions[k], windows[k][0], windows[k][1]) for k in complete]


def umbmark(timings: Sequence[StepTiming], truth: Trajectory, source: str) -> UmbmarkSummary:
    """Return errors of each square and, per direction, the centre of gravity of the end points
    (``truth``: where the robot was; ``source`` names it: the simulator, the mocap)."""
    results: list[SquareResult] = []
    for square, direction, start_s, end_s in square_windows(timings):
        x0, y0, th0 = pose_at(truth, start_s)
        x1, y1, th1 = pose_at(truth, end_s)
        dx, dy = x1 - x0, y1 - y0
        cos0, sin0 = math.cos(th0), math.sin(th0)
        results.append(
            SquareResult(
                square=square,
                direction=direction,
                start_s=start_s,
                end_s=end_s,
                error_x_m=cos0 * dx + sin0 * dy,
                error_y_m=-sin0 * dx + cos0 * dy,
                heading_error_rad=float(wrap_angle(th1 - th0)),
            )
        )
    centroids = []
    for direction in (Direction.CW, Direction.CCW):
        members = [r for r in results if r.direction is direction]
        if members:
            centroids.append(
                Centroid(
                    direction,
                    float(np.mean([r.error_x_m for r in members])),
                    float(np.mean([r.error_y_m for r in members])),
                    len(members),
                )
            )
    return UmbmarkSummary(tuple(results), tuple(centroids), source)


def summary_markdown(summary: UmbmarkSummary) -> str:
    """The summary as a markdown table, for the recording."""
    lines = [f"### UMBmark summary (ground truth: {summary.source})", ""]
    # short heads: the table fits its pane (its long names are in the plain-text summary)
    lines.append("| # | dir | x (mm) | y (mm) | \\|e\\| (mm) | θ (°) |")
    lines.append("|---:|:---|---:|---:|---:|---:|")
    for r in summary.squares:
        lines.append(
            f"| {r.square} | {r.direction.value} | {r.error_x_m * 1e3:.1f} | {r.error_y_m * 1e3:.1f}"
            f" | {r.position_error_m * 1e3:.1f} | {math.degrees(r.heading_error_rad):.2f} |"
        )
    lines.append("")
    for c in summary.centroids:
        lines.append(
            f"- centre of gravity **{c.direction.value}** ({c.count} run{'s' if c.count > 1 else ''}):"
            f" x {c.x_m * 1e3:.1f} mm, y {c.y_m * 1e3:.1f} mm, r {c.radius_m * 1e3:.1f} mm"
        )
    e_max = summary.e_max_syst_m
    lines.append(
        f"\n**E_max,syst = {e_max * 1e3:.1f} mm**"
        if e_max is not None
        else "\nE_max,syst needs both directions: run --order 2 or more"
    )
    return "\n".join(lines)


def format_summary(summary: UmbmarkSummary) -> str:
    """Plain-text table of a summary, for the terminal and the recording."""
    lines = [f"UMBmark summary (ground truth: {summary.source})"]
    lines.append("square  dir  error x (mm)  error y (mm)  |error| (mm)  heading error (deg)")
    for r in summary.squares:
        lines.append(
            f"{r.square:>6}  {r.direction.value:<3}  {r.error_x_m * 1e3:>12.1f}  {r.error_y_m * 1e3:>12.1f}"
            f"  {r.position_error_m * 1e3:>12.1f}  {math.degrees(r.heading_error_rad):>19.2f}"
        )
    for c in summary.centroids:
        lines.append(
            f"centre of gravity {c.direction.value:<3} ({c.count} run{'s' if c.count > 1 else ''}):"
            f" x {c.x_m * 1e3:.1f} mm, y {c.y_m * 1e3:.1f} mm, r {c.radius_m * 1e3:.1f} mm"
        )
    e_max = summary.e_max_syst_m
    if e_max is not None:
        lines.append(f"E_max,syst = {e_max * 1e3:.1f} mm")
    else:
        lines.append("E_max,syst needs both directions: run --order 2 or more")
    return "\n".join(lines)

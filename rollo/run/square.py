"""``rollo square``: the square test (UMBmark) on the simulator or a robot, and its summary."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rollo.errors import Interrupted, PlanError
from rollo.io.clock import Clock, VirtualClock
from rollo.io.files import check_output
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.style import CCW, CW
from rollo.robot.kinematics import OdometryParams, integrate
from rollo.robot.model import (
    ROTATE_LEFT_YAW_RATE_RAD_S,
    ROTATE_RIGHT_YAW_RATE_RAD_S,
    datagram_wheel_speeds,
)
from rollo.robot.protocol import STOP_BURST, Mode, encode, hex_string
from rollo.robot.safety import SignalGuard
from rollo.robot.square import (
    DEFAULT_FORWARD_TIME_S,
    DEFAULT_SPEED,
    DEFAULT_TURN_TIME_S,
    ClosedLoop,
    Direction,
    Phase,
    Step,
    StepTiming,
    UmbmarkSummary,
    format_summary,
    plan_duration_s,
    run_plan,
    square_plan,
    target_text,
    umbmark,
)
from rollo.robot.steering import TICK_S, motion_of
from rollo.run import Report
from rollo.run.driving import shutdown
from rollo.run.recording import Recorder, ViewerOptions, framing_of, open_recorder
from rollo.run.target import LiveFilterSettings, Reference, Target, require_wall_clock, run_clock, stop_then_record
from rollo.sim.robot import SimConfig


@dataclass(frozen=True, slots=True)
class SquareSettings:
    order: int = 1
    #: a timed leg's and turn's time (s); None: the defaults, or (closed loop) not given
    forward_time_s: float | None = None
    turn_time_s: float | None = None
    speed: tuple[int, int] = DEFAULT_SPEED
    robot: str | None = None  # HOST[:PORT] of a real robot; None = the built-in simulator
    realtime: bool = False
    sim: SimConfig = field(default_factory=SimConfig)
    output: Path = Path("run.rrd")
    viewer: ViewerOptions = field(default_factory=ViewerOptions)
    live_filter: LiveFilterSettings = field(default_factory=LiveFilterSettings)
    #: closed loop (either given): legs end when the dead reckoning (the live filter's odometry
    #: model) has driven this far (m; None: what the forward time drives at the speed in the
    #: model), turns when it has turned this far (rad; None: 90°)
    leg_length_m: float | None = None
    turn_angle_rad: float | None = None
    closed_loop: ClosedLoop | None = field(init=False, default=None)  # from the two above

    def __post_init__(self) -> None:
        """The plan checked here, so the Python API refuses what the command line does: a timed
        step and its closed-loop twin not both; a real robot runs on the wall clock; a
        virtual-clock plan holds at most :data:`MAX_VIRTUAL_PLAN_S`."""
        if self.robot is not None and not self.realtime:
            object.__setattr__(self, "realtime", True)
        object.__setattr__(self, "closed_loop", self._closed_loop())
        plan = square_plan(self.order, self.forward_s, self.turn_s, self.speed, self.closed_loop)
        total_s = plan_duration_s(plan)
        if not self.realtime and total_s > MAX_VIRTUAL_PLAN_S:
            raise PlanError(
                f"the plan holds {total_s / 3600:.1f} h of commands; the virtual-clock simulator runs at most"
                f" {MAX_VIRTUAL_PLAN_S / 3600:g} h (use fewer or shorter legs, or --realtime)"
            )

    def _closed_loop(self) -> ClosedLoop | None:
        if self.leg_length_m is None and self.turn_angle_rad is None:
            return None
        for timed, closed, given in (
            ("--forward-time", "--leg-length", self.leg_length_m is not None and self.forward_time_s is not None),
            ("--turn-time", "--turn-angle", self.turn_angle_rad is not None and self.turn_time_s is not None),
        ):
            if given:  # which would win is not obvious
                raise PlanError(f"{timed} times a leg, {closed} ends it on dead reckoning: give one")
        odometry = self.live_filter.odometry
        leg_m = self.leg_length_m
        if leg_m is None:
            leg_m = round(self.forward_s * motion_of(encode(Mode.FORWARD, *self.speed), odometry).v_m_s, 3)
        return ClosedLoop(leg_m, math.pi / 2.0 if self.turn_angle_rad is None else self.turn_angle_rad, odometry)

    @property
    def forward_s(self) -> float:
        """A timed leg's time (s)."""
        return DEFAULT_FORWARD_TIME_S if self.forward_time_s is None else self.forward_time_s

    @property
    def turn_s(self) -> float:
        """A timed turn's time (s)."""
        return DEFAULT_TURN_TIME_S if self.turn_time_s is None else self.turn_time_s


#: The virtual clock simulates at 120 Hz in memory: a plan longer than this is a mistake (s).
MAX_VIRTUAL_PLAN_S = 4 * 3600.0


@dataclass(frozen=True, slots=True)
class SquareOutcome:
    output: Path
    datagrams: int
    timings: tuple[StepTiming, ...]
    summary: UmbmarkSummary | None
    interrupted: str | None
    target: str
    has_truth: bool = False  # the simulator's truth or mocap was there (a summary needs a square done too)


SIDE_COLORS = {Direction.CW: CW.color, Direction.CCW: CCW.color}


def turn_note(turn_time_s: float) -> str:
    """What the model's on-spot turns do in ``turn_time_s``: the 90° times differ per direction."""
    ccw = math.degrees(ROTATE_LEFT_YAW_RATE_RAD_S * turn_time_s)
    cw = math.degrees(-ROTATE_RIGHT_YAW_RATE_RAD_S * turn_time_s)
    return (
        f"model turns in {turn_time_s:g} s: ccw {ccw:.1f}°, cw {cw:.1f}°; a 90° turn takes "
        f"{math.pi / 2 / ROTATE_LEFT_YAW_RATE_RAD_S:.2f} s ccw, {math.pi / 2 / -ROTATE_RIGHT_YAW_RATE_RAD_S:.2f} s cw"
    )


def run_square(settings: SquareSettings, report: Report, status: Report | None = None) -> SquareOutcome:
    """Run a square test; every way out sends the stop datagram and closes the recording."""
    plan = square_plan(settings.order, settings.forward_s, settings.turn_s, settings.speed, settings.closed_loop)
    output = check_output(settings.output)
    clock = run_clock(settings.robot, settings.realtime)
    virtual = isinstance(clock, VirtualClock)
    require_wall_clock(settings.live_filter, clock)  # before a recording exists
    truth = Reference()
    guard = SignalGuard()
    # a timed plan's path is known beforehand (on the simulator's geometry); a closed-loop one's
    # depends on how the robot follows its model: framed on what was drawn, at the end
    footprint = plan_footprint(plan, settings.sim)
    framing = framing_of(footprint) if settings.closed_loop is None else None
    # the guard and the shutdown stack come first: a signal that lands while the target opens or
    # the run starts (inside a report's write, say) finds everything opened already registered
    with guard, shutdown(guard) as closing:
        recorder = open_recorder(
            output, paths.APP_SQUARE, settings.viewer, clock.now_s(), framing, wall_clock=not virtual
        )
        run = _SquareRun(recorder, clock, truth)
        recorder.plan(footprint[:, :2])
        closing.callback(run.end_recording)  # discarded unless the target opened: nothing was driven
        target = Target(
            settings.robot,
            settings.sim,
            clock,
            recorder,
            settings.live_filter,
            report,
            reference=truth,
        )
        run.target = target
        # run last to first, each whatever the one before it did: the stop goes out first
        closing.callback(run.summarise)
        closing.callback(target.close, clock, recorder)
        closing.callback(run.stop_if_early)
        link, localizer = target.link, target.localizer

        def send(datagram: bytes) -> None:
            with guard.critical():
                link.send(datagram)
                now = clock.now_s()
                recorder.datagram(now, datagram)
            if localizer is not None:
                speeds = datagram_wheel_speeds(datagram)
                localizer.odometry_sample(now, speeds.left_rad_s, speeds.right_rad_s)

        def on_step(step: Step, t_s: float) -> None:
            if step.target is not None:
                how = f"closed loop to {target_text(step)} on dead reckoning, the model's {step.duration_s:.1f} s"
            else:
                how = f"{hex_string(step.datagram)} ×{step.repeats}, {step.duration_s:g} s"
            recorder.event(t_s, f"{step.label} ({how})")

        total_s = plan_duration_s(plan)
        run_start_s = clock.now_s()

        def on_wait(step: Step, remaining_s: float) -> None:
            if status is not None:
                left_s = max(0.0, total_s - (clock.now_s() - run_start_s))
                status(f"{step.label} | {remaining_s:4.1f} s left of this step, {left_s:5.1f} s left in total")

        try:
            report(f"square test of order {settings.order} on {target.description}, {total_s:.1f} s of commands")
            recorder.event(clock.now_s(), f"start: order {settings.order} on {target.description}")
            run_plan(
                plan,
                send,
                clock,
                on_step=on_step,
                on_wait=on_wait,
                timings=run.timings,
                closed_loop=settings.closed_loop,
                # on the wall clock a driver or watchdog may be in the path: a live command at
                # every tick; a virtual-clock run has none (the motion is the same without)
                repeat_every_s=TICK_S if clock.realtime else None,
            )
            run.completed = True
        except Interrupted as exc:
            run.interrupted = exc.signal_name
    timings = tuple(run.timings)
    return SquareOutcome(
        output, recorder.datagrams, timings, run.summary, run.interrupted, target.description, bool(truth.parts)
    )


@dataclass(slots=True)
class _SquareRun:
    """How the plan went, and its end: the stop if it did not finish, the UMBmark summary."""

    recorder: Recorder
    clock: Clock
    truth: Reference
    target: Target | None = None  # None until it opened
    timings: list[StepTiming] = field(default_factory=list)
    completed: bool = False
    interrupted: str | None = None
    summary: UmbmarkSummary | None = None

    def end_recording(self) -> None:
        self.recorder.end(kept=self.target is not None)

    def stop_if_early(self) -> None:
        if self.completed or self.target is None:
            return
        stop_then_record(self.target.link, self.recorder, self.clock)
        with contextlib.suppress(Exception):  # the recording must still be closed
            self.recorder.event(self.clock.now_s(), f"stopped early ({self.interrupted or 'error'}): stop sent", "WARN")

    def _mark_legs(self, truth: Trajectory) -> None:
        """On the map: each leg's number at its middle (the first square of each direction: the
        others retrace it) and each square's end point, where the robot was."""
        if not len(truth):
            return
        stamps: list[float] = []
        labels: list[str] = []
        colors: list[tuple[int, int, int]] = []
        first_square: dict[Direction, int] = {}
        ends: dict[int, StepTiming] = {}
        for timing in self.timings:
            step = timing.step
            if step.direction is None or step.phase not in (Phase.FORWARD, Phase.TURN):
                continue
            ends[step.square] = timing
            if step.phase is Phase.FORWARD and first_square.setdefault(step.direction, step.square) == step.square:
                stamps.append((timing.start_s + timing.end_s) / 2.0)
                labels.append(f"leg {step.leg}")
                colors.append(SIDE_COLORS[step.direction])
        for square, timing in sorted(ends.items()):
            direction = timing.step.direction
            assert direction is not None
            stamps.append(timing.end_s)
            labels.append(f"end of square {square} ({direction.value})")
            colors.append(SIDE_COLORS[direction])
        t = np.array(stamps)
        index = np.clip(np.searchsorted(truth.t_s, t), 0, len(truth.t_s) - 1)
        self.recorder.marks(t, truth.xy[index], labels, colors)

    def summarise(self) -> None:
        """After the target closed (the simulator settled): the summary against the truth."""
        if self.truth.parts and self.timings:
            merged = self.truth.merged()
            self.summary = umbmark(self.timings, merged, self.truth.source)
            self.recorder.summary(self.summary)
            self._mark_legs(merged)
        elif self.completed:
            self.recorder.text_summary("no ground truth (no simulator, no mocap): no UMBmark summary")


#: Step of the footprint's integration (s).
FOOTPRINT_STEP_S = 0.05


def plan_footprint(plan: Sequence[Step], sim: SimConfig) -> np.ndarray:
    """Where the plan takes the robot, integrated on the simulator's geometry from its start pose
    ((n, 2) x, y in m): the map is framed on it before the run starts."""
    dt: list[np.ndarray] = []
    left: list[np.ndarray] = []
    right: list[np.ndarray] = []
    for step in plan:
        count = max(1, math.ceil(step.duration_s / FOOTPRINT_STEP_S))
        speeds = datagram_wheel_speeds(step.datagram)
        dt.append(np.full(count, step.duration_s / count))
        left.append(np.full(count, speeds.left_rad_s))
        right.append(np.full(count, speeds.right_rad_s))
    x, y, _ = integrate(
        sim.x0_m,
        sim.y0_m,
        sim.theta0_rad,
        np.concatenate(dt),
        np.concatenate(left),
        np.concatenate(right),
        sim.geometry,
    )
    return np.column_stack([np.append(sim.x0_m, x), np.append(sim.y0_m, y)])


def closed_loop_note(loop: ClosedLoop) -> str:
    """How a closed-loop square drove, for the end of the run."""
    model = "the nominal wheel model" if loop.odometry == OdometryParams() else "the fitted odometry (--params)"
    return (
        f"closed loop on the dead reckoning of {model}: legs of {loop.leg_length_m:g} m,"
        f" turns of {math.degrees(loop.turn_angle_rad):g}°"
    )


def describe_outcome(outcome: SquareOutcome, turn_time_s: float, closed_loop: ClosedLoop | None = None) -> list[str]:
    """The lines printed at the end of a square run."""
    lines = []
    if outcome.interrupted is not None:
        lines.append(f"interrupted by {outcome.interrupted}: stop datagram sent {STOP_BURST} times, recording kept")
    if outcome.summary is not None:
        lines.append(format_summary(outcome.summary))
        lines.append(turn_note(turn_time_s) if closed_loop is None else closed_loop_note(closed_loop))
    elif outcome.has_truth:  # interrupted before its first step ended: the truth was there
        lines.append("no UMBmark summary: the run ended before a step of the square was done")
    else:
        lines.append("no ground truth (no simulator, no mocap): no UMBmark summary")
    lines.append(
        f"recording: {outcome.output} ({outcome.datagrams} datagrams); blueprint: {outcome.output.with_suffix('.rbl')}"
    )
    lines.append(f"open it with: rollo view {outcome.output}")
    return lines

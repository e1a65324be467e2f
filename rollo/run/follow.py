"""``rollo follow``: the robot driven along a path closed loop on the live filter's estimate."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rollo.errors import Interrupted, PlanError
from rollo.io.clock import Clock, VirtualClock
from rollo.io.files import check_output
from rollo.numerics.angles import wrap_angle
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.pose_log import thinned
from rollo.robot.driver import DriverConfig
from rollo.robot.follow import (
    Decision,
    Follower,
    Segment,
    distance_to_path,
    path_corners,
    square_path,
    unwrap_near,
    waypoint_path,
)
from rollo.robot.protocol import STOP, STOP_BURST
from rollo.robot.safety import SignalGuard
from rollo.robot.square import DEFAULT_SPEED
from rollo.robot.steering import Pose
from rollo.run import Report
from rollo.run.driving import InProcessDriver, shutdown
from rollo.run.recording import Recorder, ViewerOptions, open_recorder
from rollo.run.target import LiveFilterSettings, Reference, Target, require_wall_clock, run_clock
from rollo.sim.robot import SimConfig

#: The truth's distance from the path is drawn at most this often (s).
PATH_DISTANCE_EVERY_S = 0.1
#: The first estimate is waited for this long (s of the run's clock): the filter starts at the
#: first mocap measurement.
FIRST_ESTIMATE_S = 10.0
#: The robot stands this long after the first estimate before the path is planned from the
#: estimate: the filter averages the mocap's noise (25 measurements), so the path's heading is not
#: one sample's (0.7° off, 22 mm at the end of a 1.8 m leg).
SETTLE_S = 1.0


class FollowSetupError(PlanError):
    """The path cannot be followed: no estimate to start from, or no path."""


@dataclass(frozen=True, slots=True)
class FollowSettings:
    """A path (``square_leg_m`` or ``waypoints``, one of them) and the run that follows it."""

    square_leg_m: float | None = None
    waypoints: np.ndarray | None = None  # (n, 2) x, y (m), the mocap's frame
    order: int = 1
    speed: tuple[int, int] = DEFAULT_SPEED
    robot: str | None = None
    realtime: bool = False
    sim: SimConfig = field(default_factory=SimConfig)
    output: Path = Path("follow.rrd")
    viewer: ViewerOptions = field(default_factory=ViewerOptions)
    live_filter: LiveFilterSettings = field(default_factory=LiveFilterSettings)
    driver: DriverConfig = field(default_factory=DriverConfig)

    def __post_init__(self) -> None:
        if (self.square_leg_m is None) == (self.waypoints is None):
            raise PlanError("give a path: --square LEG_M or --waypoints FILE (one of them)")
        if self.robot is not None and not self.realtime:
            object.__setattr__(self, "realtime", True)
        if self.robot is not None and self.live_filter.mocap is None:
            raise FollowSetupError(
                "following a real robot needs its pose: give --mocap natnet://HOST (the built-in simulator has its own)"
            )
        # the path's own checks, on a start at the origin, before anything opens
        self.path(Pose())

    def path(self, start: Pose) -> list[Segment]:
        """The path from ``start`` (the estimate when the run starts)."""
        if self.square_leg_m is not None:
            return square_path(start, self.square_leg_m, self.order)
        assert self.waypoints is not None
        return waypoint_path(start, self.waypoints)


@dataclass(frozen=True, slots=True)
class FollowResult:
    """How the robot followed its path, against the reference (the simulator's truth, or mocap)."""

    reference: str
    start: tuple[float, float, float]  # x (m), y (m), θ (rad) of the reference at the start
    end: tuple[float, float, float]
    goal: tuple[float, float, float]  # where the path ends: its last corner, its last heading
    max_path_distance_m: float
    return_error_m: float  # |end − goal| in position
    heading_error_rad: float  # end − goal, wrapped


def follow_result(
    reference: Trajectory, source: str, start_s: float, end_s: float, corners: np.ndarray, goal_heading_rad: float
) -> FollowResult | None:
    """The path's end and its largest distance, on ``reference`` between ``start_s`` and
    ``end_s`` (None without reference poses there)."""
    inside = reference.select((reference.t_s >= start_s) & (reference.t_s <= end_s))
    if len(inside) < 2:
        return None
    first, last = inside.pose[0], inside.pose[-1]
    goal = (float(corners[-1, 0]), float(corners[-1, 1]), goal_heading_rad)
    distance = distance_to_path(inside.xy, corners)
    return FollowResult(
        source,
        (float(first[0]), float(first[1]), float(first[2])),
        (float(last[0]), float(last[1]), float(last[2])),
        goal,
        float(distance.max()),
        float(math.hypot(last[0] - goal[0], last[1] - goal[1])),
        float(wrap_angle(last[2] - goal_heading_rad)),
    )


@dataclass(frozen=True, slots=True)
class FollowOutcome:
    output: Path
    datagrams: int
    completed: bool
    interrupted: str | None
    target: str
    result: FollowResult | None
    predicted_s: float  # how long the follower drove on the prediction alone (no mocap)


@dataclass(slots=True)
class _FollowRun:
    recorder: Recorder
    clock: Clock
    reference: Reference
    report: Report
    target: Target | None = None
    driver: InProcessDriver | None = None
    completed: bool = False
    interrupted: str | None = None
    start_s: float | None = None
    end_s: float | None = None
    corners: np.ndarray | None = None
    goal_heading_rad: float = 0.0
    result: FollowResult | None = None
    predicting_since_s: float | None = None
    predicted_s: float = 0.0

    def end_recording(self) -> None:
        self.recorder.end(kept=self.target is not None)

    def stop(self) -> None:
        """The stop burst on every way out (the driver's, recorded)."""
        if self.driver is not None:
            self.driver.stop_unless_stopped()

    def summarise(self) -> None:
        if self.corners is None or self.start_s is None:
            return
        end_s = self.end_s if self.end_s is not None else self.clock.now_s()
        reference = self.reference.merged()
        self.result = follow_result(
            reference, self.reference.source, self.start_s, end_s, self.corners, self.goal_heading_rad
        )
        inside = reference.select((reference.t_s >= self.start_s) & (reference.t_s <= end_s))
        if len(inside):
            shown = inside.select(thinned(inside.t_s, PATH_DISTANCE_EVERY_S))
            self.recorder.path_distance(shown.t_s, distance_to_path(shown.xy, self.corners))
        if self.result is not None:
            self.recorder.text_summary(format_result(self.result, self.predicted_s))

    def tell_outage(self, now_s: float, since_measurement_s: float, timeout_s: float) -> None:
        """Once an outage starts and once it ends: the follower goes on on the prediction."""
        if since_measurement_s > timeout_s and self.predicting_since_s is None:
            self.predicting_since_s = now_s
            text = f"follow: no mocap for {since_measurement_s:.1f} s: following the filter's prediction (odometry)"
            self.report(text)
            self.recorder.event(now_s, text, "WARN")
        elif since_measurement_s <= timeout_s and self.predicting_since_s is not None:
            self.predicted_s += now_s - self.predicting_since_s
            text = f"follow: mocap back after {now_s - self.predicting_since_s:.1f} s on the prediction"
            self.predicting_since_s = None
            self.report(text)
            self.recorder.event(now_s, text)


def format_result(result: FollowResult, predicted_s: float) -> str:
    """The lines a follow prints at its end (and the recording's summary holds)."""
    lines = [
        f"followed against the {result.reference}: end {result.return_error_m * 1e3:.1f} mm and"
        f" {math.degrees(result.heading_error_rad):+.2f}° from the path's end;"
        f" at most {result.max_path_distance_m * 1e3:.1f} mm from the path"
    ]
    if predicted_s > 0.0:
        lines.append(f"{predicted_s:.1f} s of it on the filter's prediction alone (no mocap)")
    return "\n".join(lines)


def _estimate_pose(target: Target, now_s: float, heading_rad: float | None) -> tuple[Pose, float] | None:
    """The live estimate brought to ``now_s`` (heading unwrapped near ``heading_rad``), and how
    long since the filter's last measurement; None before the first."""
    localizer = target.localizer
    assert localizer is not None
    estimate = localizer.estimate_at(now_s)
    if estimate is None:
        return None
    x, y, theta = estimate.pose.tolist()
    heading = theta if heading_rad is None else unwrap_near(theta, heading_rad)
    return Pose(x, y, heading), now_s - estimate.last_measurement_s


def run_follow(settings: FollowSettings, report: Report, status: Report | None = None) -> FollowOutcome:
    """Follow the path; every way out sends the stop burst and closes the recording."""
    output = check_output(settings.output)
    clock = run_clock(settings.robot, settings.realtime)
    virtual = isinstance(clock, VirtualClock)
    require_wall_clock(settings.live_filter, clock)
    reference = Reference()
    guard = SignalGuard()
    with guard, shutdown(guard) as closing:
        recorder = open_recorder(output, paths.APP_FOLLOW, settings.viewer, clock.now_s(), wall_clock=not virtual)
        run = _FollowRun(recorder, clock, reference, report)
        closing.callback(run.end_recording)
        target = Target(
            settings.robot,
            settings.sim,
            clock,
            recorder,
            settings.live_filter,
            report,
            reference=reference,
        )
        run.target = target
        closing.callback(run.summarise)
        closing.callback(target.close, clock, recorder)
        if target.localizer is None:
            raise FollowSetupError("following needs the live filter: a real robot needs --mocap natnet://HOST")
        driver = InProcessDriver(settings.driver, target, clock, recorder, guard, report)
        run.driver = driver
        closing.callback(run.stop)
        timeout_s = settings.live_filter.config.timeout_s
        try:
            report(f"follow on {target.description}: waiting for the filter's first estimate")
            first = _first_estimate(driver, target, clock)
            start = first[0]
            path = settings.path(start)
            run.corners = corners = path_corners(start, path)
            run.goal_heading_rad = path[-1].heading_rad
            recorder.plan(corners)
            follower = Follower(path, settings.speed, settings.live_filter.odometry, settings.driver.period_s)
            run.start_s = clock.now_s()
            recorder.event(run.start_s, f"follow start: {len(path)} segments on {target.description}")
            report(f"following {_path_words(settings)} from ({start.x_m:.3f}, {start.y_m:.3f}) m,"
                   f" {math.degrees(start.theta_rad):.1f}°")  # fmt: skip
            heading = start.theta_rad
            segment = -1
            while True:
                now = clock.now_s()
                driver.advance(now)
                measured = _estimate_pose(target, now, heading)
                assert measured is not None  # the filter has started: it always has an estimate
                pose, since_s = measured
                heading = pose.theta_rad
                run.tell_outage(now, since_s, timeout_s)
                decision = follower.decide(now, pose)
                if decision is None:
                    break
                if decision.segment != segment:
                    if decision.cross_track_m is None:  # a turn: the distance's line breaks
                        recorder.cross_track(now, math.nan)
                    segment = decision.segment
                    recorder.event(now, f"follow: {path[segment].label}")
                    if status is not None:
                        status(f"{path[segment].label} ({segment + 1}/{len(path)})")
                driver.forward(now, decision.datagram)
                _record_decision(recorder, now, decision)
                clock.sleep_until(min(now + decision.hold_s, driver.deadline_s()))
            driver.forward(clock.now_s(), STOP)
            run.end_s = clock.now_s()
            run.completed = True
            recorder.event(run.end_s, "follow: path done")
        except Interrupted as exc:
            run.interrupted = exc.signal_name
        finally:
            if run.predicting_since_s is not None:
                run.predicted_s += clock.now_s() - run.predicting_since_s
    return FollowOutcome(
        output, recorder.datagrams, run.completed, run.interrupted, target.description, run.result, run.predicted_s
    )


def _first_estimate(driver: InProcessDriver, target: Target, clock: Clock) -> tuple[Pose, float]:
    """Drive nothing (stop at each tick) until the filter has its first estimate, and
    :data:`SETTLE_S` more (bounded)."""
    until = clock.now_s() + FIRST_ESTIMATE_S
    settled: float | None = None
    while True:
        now = clock.now_s()
        driver.forward(now, STOP)
        driver.advance(now)
        measured = _estimate_pose(target, now, None)
        if measured is not None:
            settled = now + SETTLE_S if settled is None else settled
            if now >= settled:
                return measured
        elif now >= until:
            raise FollowSetupError(f"no estimate in {FIRST_ESTIMATE_S:g} s: no mocap measurement reached the filter")
        clock.sleep_until(min(driver.deadline_s(), until if settled is None else settled))


def _record_decision(recorder: Recorder, t_s: float, decision: Decision) -> None:
    if decision.cross_track_m is not None:
        recorder.cross_track(t_s, decision.cross_track_m)


def _path_words(settings: FollowSettings) -> str:
    if settings.square_leg_m is not None:
        return f"a square of {settings.square_leg_m:g} m legs (order {settings.order})"
    assert settings.waypoints is not None
    return f"{len(settings.waypoints)} waypoints"


def describe_outcome(outcome: FollowOutcome) -> list[str]:
    lines = []
    if outcome.interrupted is not None:
        lines.append(f"interrupted by {outcome.interrupted}: stop datagram sent {STOP_BURST} times, recording kept")
    if outcome.result is not None:
        lines.append(format_result(outcome.result, outcome.predicted_s))
    lines.append(f"recording: {outcome.output} ({outcome.datagrams} datagrams)")
    lines.append(f"open it with: rollo view {outcome.output}")
    return lines


__all__ = [
    "FollowOutcome",
    "FollowResult",
    "FollowSettings",
    "describe_outcome",
    "follow_result",
    "format_result",
    "run_follow",
]

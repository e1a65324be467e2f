"""Runs wired from the parts: the square test and the stand-alone simulator.

These are what the CLI calls after parsing options; they hold no click and print only through
the ``report`` and ``status`` callbacks they are given.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rollo.blueprints import blueprint_for
from rollo.clock import Clock, VirtualClock, WallClock, wall_time_s
from rollo.errors import Interrupted
from rollo.files import check_output
from rollo.link import Endpoint, UdpLink
from rollo.protocol import STOP, decode_datagram, hex_string
from rollo.record import paths
from rollo.record.recorder import Recorder
from rollo.robot import (
    ROTATE_LEFT_YAW_RATE_RAD_S,
    ROTATE_RIGHT_YAW_RATE_RAD_S,
    datagram_wheel_speeds,
)
from rollo.safety import STOP_BURST, SignalGuard, stop_robot
from rollo.sim.natnet_server import NatNetServer, NatNetServerConfig
from rollo.sim.robot import SimConfig, SimSamples, SimulatedRollo
from rollo.sim.server import DatagramServer, Received, SimHarness
from rollo.square import (
    DEFAULT_FORWARD_TIME_S,
    DEFAULT_SPEED,
    DEFAULT_TURN_TIME_S,
    Step,
    StepTiming,
    UmbmarkSummary,
    format_summary,
    plan_duration_s,
    run_plan,
    square_plan,
    umbmark,
)
from rollo.tally import RejectTally
from rollo.target import LiveFilterSettings, Target, require_wall_clock, sim_output

Report = Callable[[str], None]


@dataclass(frozen=True, slots=True)
class ViewerOptions:
    spawn: bool = False
    connect_url: str | None = None


def open_recorder(output: Path, application_id: str, viewer: ViewerOptions) -> Recorder:
    """The recording of a run, with its kind's blueprint and the viewer options."""
    return Recorder(
        output,
        application_id,
        blueprint_for(application_id),
        spawn_viewer=viewer.spawn,
        connect_url=viewer.connect_url,
    )


@dataclass(frozen=True, slots=True)
class SquareSettings:
    order: int = 1
    forward_time_s: float = DEFAULT_FORWARD_TIME_S
    turn_time_s: float = DEFAULT_TURN_TIME_S
    speed: tuple[int, int] = DEFAULT_SPEED
    robot: str | None = None  # HOST[:PORT] of a real robot; None = the built-in simulator
    realtime: bool = False
    sim: SimConfig = field(default_factory=SimConfig)
    output: Path = Path("run.rrd")
    viewer: ViewerOptions = field(default_factory=ViewerOptions)
    live_filter: LiveFilterSettings = field(default_factory=LiveFilterSettings)


@dataclass(frozen=True, slots=True)
class SquareOutcome:
    output: Path
    datagrams: int
    timings: tuple[StepTiming, ...]
    summary: UmbmarkSummary | None
    interrupted: str | None
    target: str


class _Truth:
    """Collects simulator output for the analysis while the recorder logs it."""

    def __init__(self) -> None:
        self.parts: list[SimSamples] = []
        self.source = "simulator"  # what the UMBmark summary is scored against

    def add(self, samples: SimSamples) -> None:
        self.parts.append(samples)

    def add_mocap(self, t_s: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> None:
        """Tracked mocap poses as the reference (a run without a simulator)."""
        self.source = "mocap"
        self.parts.append(SimSamples(t_s=t_s[valid], x_m=xyz[valid, 0], y_m=xyz[valid, 1], theta_rad=xyz[valid, 2]))

    def merged(self) -> SimSamples:
        return SimSamples.concatenate(self.parts) if self.parts else SimSamples()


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
    plan = square_plan(settings.order, settings.forward_time_s, settings.turn_time_s, settings.speed)
    output = check_output(settings.output)
    virtual = settings.robot is None and not settings.realtime
    clock: Clock = VirtualClock(start_s=wall_time_s()) if virtual else WallClock()
    require_wall_clock(settings.live_filter, clock)  # before a recording exists
    recorder = open_recorder(output, paths.APP_SQUARE, settings.viewer)
    truth = _Truth()
    try:
        target = Target(
            settings.robot,
            settings.sim,
            clock,
            recorder,
            settings.live_filter,
            report,
            on_truth=truth.add,
            on_mocap_truth=truth.add_mocap,
        )
    except BaseException:
        recorder.discard()  # nothing was driven: an older recording of that name stays
        raise
    link, localizer = target.link, target.localizer
    guard = SignalGuard()

    def send(datagram: bytes) -> None:
        with guard.critical():
            link.send(datagram)
            now = clock.now_s()
            recorder.datagram(now, datagram)
        if localizer is not None:
            speeds = datagram_wheel_speeds(datagram)
            localizer.odometry_sample(now, speeds.left_rad_s, speeds.right_rad_s)

    def on_step(step: Step, t_s: float) -> None:
        recorder.event(t_s, f"{step.label} ({hex_string(step.datagram)} ×{step.repeats}, {step.duration_s:g} s)")

    total_s = plan_duration_s(plan)
    run_start_s = clock.now_s()

    def on_wait(step: Step, remaining_s: float) -> None:
        if status is not None:
            left_s = max(0.0, total_s - (clock.now_s() - run_start_s))
            status(f"{step.label} | {remaining_s:4.1f} s left of this step, {left_s:5.1f} s left in total")

    report(f"square test of order {settings.order} on {target.description}, {total_s:g} s of commands")
    timings: list[StepTiming] = []
    interrupted: str | None = None
    completed = False
    summary: UmbmarkSummary | None = None
    with guard:
        try:
            recorder.event(clock.now_s(), f"start: order {settings.order} on {target.description}")
            run_plan(plan, send, clock, on_step=on_step, on_wait=on_wait, timings=timings)
            completed = True
        except Interrupted as exc:
            interrupted = exc.signal_name
        finally:
            with guard.shield():
                summary = _finish_square(completed, interrupted, target, recorder, clock, truth, timings)
    return SquareOutcome(output, recorder.datagrams, tuple(timings), summary, interrupted, target.description)


def _finish_square(
    completed: bool,
    interrupted: str | None,
    target: Target,
    recorder: Recorder,
    clock: Clock,
    truth: _Truth,
    timings: list[StepTiming],
) -> UmbmarkSummary | None:
    """Stop the robot if the plan did not, settle the simulator, summarise, close everything."""
    summary = None
    try:
        if not completed:
            stop_then_record(target.link, recorder, clock)
            with contextlib.suppress(Exception):  # the recording must still be closed
                recorder.event(clock.now_s(), f"stopped early ({interrupted or 'error'}): stop sent", "WARN")
    finally:
        try:
            target.close(clock, recorder)
            if truth.parts and timings:
                merged = truth.merged()
                summary = umbmark(timings, merged.t_s, merged.x_m, merged.y_m, merged.theta_rad, truth.source)
                recorder.summary(summary)
            elif completed:
                recorder.text_summary("no ground truth (no simulator, no mocap): no UMBmark summary")
        finally:
            recorder.close()
    return summary


def stop_then_record(link: UdpLink, recorder: Recorder, clock: Clock, *, with_wheel_speeds: bool = True) -> int:
    """The stop burst back to back, recorded after: a broken recorder must not hold it up.
    Returns how many stops went out."""
    sent_s: list[float] = []

    def send(datagram: bytes) -> None:
        link.send(datagram)
        sent_s.append(clock.now_s())

    stop_robot(send)
    with contextlib.suppress(Exception):
        for t_s in sent_s:
            recorder.datagram(t_s, STOP, with_wheel_speeds=with_wheel_speeds)
    return len(sent_s)


def describe_outcome(outcome: SquareOutcome, turn_time_s: float) -> list[str]:
    """The lines printed at the end of a square run."""
    lines = []
    if outcome.interrupted is not None:
        lines.append(f"interrupted by {outcome.interrupted}: stop datagram sent {STOP_BURST} times, recording kept")
    if outcome.summary is not None:
        lines.append(format_summary(outcome.summary))
        lines.append(turn_note(turn_time_s))
    else:
        lines.append("no ground truth (no simulator, no mocap): no UMBmark summary")
    lines.append(
        f"recording: {outcome.output} ({outcome.datagrams} datagrams); blueprint: {outcome.output.with_suffix('.rbl')}"
    )
    lines.append(f"open it with: rollo view {outcome.output}")
    return lines


# --- stand-alone simulator ------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SimSettings:
    listen: Endpoint
    sim: SimConfig = field(default_factory=SimConfig)
    duration_s: float | None = None
    output: Path | None = None
    viewer: ViewerOptions = field(default_factory=ViewerOptions)
    natnet: Endpoint | None = None  # serve the mocap as NatNet (a Motive stand-in) on this command port
    natnet_version: tuple[int, int] = (3, 0)


def run_sim(settings: SimSettings, report: Report, on_ready: Callable[[Endpoint], None] | None = None) -> int:
    """Serve a simulated Rollo on the wall clock until the duration ends or a signal arrives.
    Returns the number of datagrams received."""
    output = check_output(settings.output) if settings.output is not None else None
    server = DatagramServer(settings.listen)
    clock = WallClock()
    recorder = open_recorder(output, paths.APP_SIM, settings.viewer) if output is not None else None
    start_s = clock.now_s()
    robot = SimulatedRollo(settings.sim, start_s)

    ignored = RejectTally()

    def on_datagram(received: Received) -> None:
        offset = received.t_s - start_s
        if received.error is not None:
            # told once a second under a flood: the integration must keep its step
            line = ignored.add(received.t_s, f"ignored from {received.sender}: {received.error}")
            if line is not None:
                report(f"+{offset:8.3f} s  {line}")
                if recorder is not None:
                    recorder.event(received.t_s, line.replace("ignored from", "ignored datagram from", 1), "WARN")
            return
        decoded = decode_datagram(received.datagram)
        report(
            f"+{offset:8.3f} s  {hex_string(received.datagram)}  {decoded.mode.name.lower()}"
            f" {decoded.left_pct}/{decoded.right_pct} %  from {received.sender}"
        )
        if recorder is not None:
            recorder.datagram(received.t_s, received.datagram)

    natnet: NatNetServer | None = None
    if settings.natnet is not None:
        try:
            natnet = NatNetServer(settings.natnet, NatNetServerConfig(settings.natnet_version), clock.now_s)
        except BaseException:
            server.close()
            if recorder is not None:
                recorder.discard()
            raise

    harness = SimHarness(robot, server, on_samples=sim_output(recorder, natnet), on_datagram=on_datagram)
    report(f"simulated Rollo listening on udp {server.endpoint}" + (f", recording to {output}" if output else ""))
    if natnet is not None:
        natnet.start()
        report(
            f"NatNet {'.'.join(map(str, settings.natnet_version))} (Motive stand-in) on udp {natnet.endpoint},"
            f" frames to each client's port {natnet.data_port}; rigid body {natnet.config.body_id}"
            f" {natnet.config.body_name!r}, Y up"
        )
    if on_ready is not None:
        on_ready(server.endpoint)
    until = None if settings.duration_s is None else start_s + settings.duration_s
    reason = "duration reached"
    try:
        with SignalGuard() as guard:
            harness.run(clock, until, critical=guard.critical)
    except Interrupted as exc:
        reason = f"interrupted by {exc.signal_name}"
    finally:
        harness.stop(clock)
        left = ignored.flush(clock.now_s())
        if left is not None:
            report(left)
        x, y, theta = robot.pose
        report(
            f"{reason}: {robot.datagrams} datagrams, {harness.ignored} ignored;"
            f" final pose x {x:.3f} m, y {y:.3f} m, θ {math.degrees(theta):.1f}°"
        )
        if natnet is not None:
            natnet.close()
        if recorder is not None:
            recorder.event(clock.now_s(), reason)
            recorder.close()
        server.close()
    return robot.datagrams

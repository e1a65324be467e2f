"""``rollo teleop``: drive from the keyboard, through the driver here or a ``rollo drive``."""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from rollo.clock import WallClock, wait_readable
from rollo.command import STOP_TWIST, Twist
from rollo.driver import DriverConfig
from rollo.errors import Interrupted, UnsafeTargetError
from rollo.files import check_output
from rollo.keymap import KEY_HELP, QUIT, KeyState, key_name, press, ramp_down
from rollo.link import (
    parse_endpoint,
)
from rollo.record import paths
from rollo.run import Report
from rollo.run.driving import DEFAULT_DRIVE_PORT, EmergencyStopError, InProcessDriver, Quit, RemoteDriver
from rollo.run.recording import ViewerOptions, open_recorder
from rollo.run.target import LiveFilterSettings, Target
from rollo.safety import SignalGuard
from rollo.sim.robot import SimConfig
from rollo.terminal import ESCAPE_WAIT_S, KeyReader


@dataclass(frozen=True, slots=True)
class TeleopSettings:
    robot: str | None = None
    driver: str | None = None  # HOST:PORT of a rollo drive
    driver_config: DriverConfig = field(default_factory=DriverConfig)
    deadman_s: float | None = None
    sim: SimConfig = field(default_factory=SimConfig)
    output: Path = Path("teleop.rrd")
    viewer: ViewerOptions = field(default_factory=ViewerOptions)
    live_filter: LiveFilterSettings = field(default_factory=LiveFilterSettings)


class StatusLine:
    """The teleop screen: key help once, then one status line redrawn in place. A terminal that
    is gone (hung up) is ignored: the run must still stop the robot and close the recording."""

    def __init__(self, out: TextIO) -> None:
        self.out = out

    def _write(self, text: str) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.out.write(text)
            self.out.flush()

    def help(self, text: str) -> None:
        self._write(text + "\r\n")

    def draw(self, text: str) -> None:
        self._write("\r\x1b[2K" + text)

    def end(self) -> None:
        self._write("\r\n")


def run_teleop(settings: TeleopSettings, report: Report, stdin_fd: int = 0, screen: TextIO | None = None) -> str:
    """Drive from the keyboard until Ctrl-C; returns why it ended."""
    reader = KeyReader(stdin_fd)  # refuses without a terminal, before anything else happens
    output = check_output(settings.output)
    if settings.driver is not None and settings.robot is not None:
        raise UnsafeTargetError("give --robot to the rollo drive that drives it, not to teleop --driver")
    clock = WallClock()
    recorder = open_recorder(output, paths.APP_TELEOP, settings.viewer)
    guard = SignalGuard()
    status = StatusLine(screen or sys.stdout)
    target: Target | None = None
    sink: InProcessDriver | RemoteDriver
    try:
        if settings.driver is None:
            target = Target(settings.robot, settings.sim, clock, recorder, settings.live_filter, report)
            sink = InProcessDriver(settings.driver_config, target, clock, recorder, guard, report=lambda _: None)
            where = target.description
        else:
            sink = RemoteDriver(
                parse_endpoint(settings.driver, DEFAULT_DRIVE_PORT), settings.driver_config.rate_hz, clock, recorder
            )
            where = f"driver {sink.link.endpoint}"
    except BaseException:
        recorder.discard()  # nothing was driven: an older recording of that name stays
        raise
    recorder.event(clock.now_s(), f"teleop start: {where}")
    state = KeyState()
    twist = STOP_TWIST
    last_key_s = clock.now_s()
    reason = "quit"
    escape_deadline: float | None = None

    def redraw() -> None:
        status.draw(f"speed {state.speed:+.1f} turn {state.turn:+.1f} | {sink.status()} | rec {output.name}")

    with guard, reader:
        try:
            status.help(f"rollo teleop → {where}")
            status.help(KEY_HELP)
            redraw()
            while True:
                now = clock.now_s()
                if now >= sink.deadline_s() and (
                    settings.deadman_s is not None and now - last_key_s >= settings.deadman_s and not state.stopped
                ):
                    state = ramp_down(state)
                    twist = Twist(state.speed, state.turn)
                    sink.command(now, twist, "deadman")
                if now >= sink.deadline_s():
                    sink.refresh(now, twist)
                sink.advance(now)
                redraw()
                until = sink.deadline_s()
                if escape_deadline is not None:
                    until = min(until, escape_deadline)
                ready = wait_readable(clock, [stdin_fd], until)
                now = clock.now_s()
                keys: list[str] = []
                if ready:
                    read = reader.read()
                    if read is None:
                        raise Quit("terminal lost")
                    keys = read
                    escape_deadline = now + ESCAPE_WAIT_S if reader.has_pending else None
                elif escape_deadline is not None and now >= escape_deadline:
                    keys = reader.flush_pending()
                    escape_deadline = None
                for key in keys:
                    if key == QUIT:
                        raise Quit("quit")
                    state = press(state, key)
                    last_key_s = now
                    twist = Twist(state.speed, state.turn)
                    recorder.key(now, key_name(key), state.speed, state.turn)
                    sink.command(now, twist, "key")
                if keys:
                    redraw()
        except Quit as exc:
            reason = exc.reason
        except Interrupted as exc:
            # Ctrl-C is how teleop is quit; SIGTERM and SIGHUP interrupt it.
            reason = "quit" if exc.signal_name == "SIGINT" else f"interrupted by {exc.signal_name}"
        except EmergencyStopError as exc:
            reason = str(exc)
            raise
        finally:
            with guard.shield():
                try:
                    sink.stop()
                finally:
                    reader.restore()
                    status.end()
                    with contextlib.suppress(Exception):
                        recorder.event(clock.now_s(), f"teleop end ({reason}): stop sent", "WARN")
                    try:
                        if target is not None:
                            target.close(clock, recorder)
                    finally:
                        recorder.close()
    return reason

"""``rollo teleop``: drive from the keyboard, through the driver here or a ``rollo drive``."""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

from rollo.errors import Interrupted, UnsafeTargetError
from rollo.io.clock import WallClock
from rollo.io.files import check_output
from rollo.io.link import (
    parse_endpoint,
    wait_readable,
)
from rollo.io.terminal import ESCAPE_WAIT_S, KeyReader
from rollo.record import paths
from rollo.robot.command import DEFAULT_DRIVE_PORT, STOP_TWIST, Twist
from rollo.robot.driver import DriverConfig
from rollo.robot.keymap import KEY_HELP, QUIT, KeyState, key_name, press, ramp_down
from rollo.robot.safety import SignalGuard
from rollo.run import Report
from rollo.run.driving import (
    EmergencyStopError,
    InProcessDriver,
    Quit,
    RemoteDriver,
    RunEnd,
    shutdown,
)
from rollo.run.recording import Recorder, ViewerOptions, open_recorder
from rollo.run.target import LiveFilterSettings, Target
from rollo.sim.robot import SimConfig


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


def _is_terminal(out: TextIO) -> bool:
    with contextlib.suppress(OSError, ValueError, AttributeError):
        return out.isatty()
    return False


class StatusLine:
    """The teleop screen: key help once, then one status line redrawn in place. A terminal that
    is gone (hung up) is ignored: the run must still stop the robot and close the recording."""

    def __init__(self, out: TextIO) -> None:
        self.out = out
        self._drawn = ""  # the status line on screen now

    def _write(self, text: str) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.out.write(text)
            self.out.flush()

    def help(self, text: str) -> None:
        self._write(text + "\r\n")

    def draw(self, text: str) -> None:
        self._drawn = text
        self._write("\r\x1b[2K" + text)

    def said(self, report: Report) -> Report:
        """``report``, but on a terminal each line goes above the status line, on a line of its
        own (the terminal is raw: \\r\\n), and the status is drawn again under it: never glued
        onto it ("…rrdmocap: stream lost")."""

        def say(line: str) -> None:
            if not (_is_terminal(self.out) and _is_terminal(sys.stderr)):  # a log of its own: there
                report(line)
                return
            self._write("\r\x1b[2K" + line + "\r\n" + self._drawn)

        return say

    def end(self) -> None:
        self._write("\r\n")


@dataclass(slots=True)
class _Keyboard:
    """The keys' side of the loop: the speed/turn state, the deadman and the escape wait."""

    settings: TeleopSettings
    sink: InProcessDriver | RemoteDriver
    recorder: Recorder
    last_key_s: float
    state: KeyState = field(default_factory=KeyState)
    twist: Twist = STOP_TWIST
    escape_deadline_s: float | None = None

    def tick(self, now: float) -> None:
        """The driver's tick: the deadman ramps down, the twist is re-published."""
        deadman_s = self.settings.deadman_s
        if now >= self.sink.deadline_s() and (
            deadman_s is not None and now - self.last_key_s >= deadman_s and not self.state.stopped
        ):
            self.state = ramp_down(self.state)
            self.twist = Twist(self.state.speed, self.state.turn)
            self.sink.command(now, self.twist, "deadman")
        if now >= self.sink.deadline_s():
            self.sink.refresh(now, self.twist)
        self.sink.advance(now)

    def wake_s(self) -> float:
        """When the loop must wake without a key: the tick, or the end of an escape wait."""
        until = self.sink.deadline_s()
        return until if self.escape_deadline_s is None else min(until, self.escape_deadline_s)

    def read(self, reader: KeyReader, ready: bool, now: float) -> list[str]:
        if ready:
            keys = reader.read()
            if keys is None:
                raise Quit("terminal lost")
            self.escape_deadline_s = now + ESCAPE_WAIT_S if reader.has_pending else None
            return keys
        if self.escape_deadline_s is not None and now >= self.escape_deadline_s:
            self.escape_deadline_s = None
            return reader.flush_pending()
        return []

    def press(self, key: str, now: float) -> None:
        if key == QUIT:
            raise Quit("quit")
        self.state = press(self.state, key)
        self.last_key_s = now
        self.twist = Twist(self.state.speed, self.state.turn)
        self.recorder.key(now, key_name(key), self.state.speed, self.state.turn)
        self.sink.command(now, self.twist, "key")


def _open_sink(
    settings: TeleopSettings, clock: WallClock, recorder: Recorder, guard: SignalGuard, report: Report
) -> tuple[Target | None, InProcessDriver | RemoteDriver, str]:
    """Where the twists go: the driver here with its target, or a ``rollo drive``."""
    if settings.driver is None:
        target = Target(settings.robot, settings.sim, clock, recorder, settings.live_filter, report)
        return (
            target,
            InProcessDriver(settings.driver_config, target, clock, recorder, guard, lambda _: None),
            (target.description),
        )
    endpoint = parse_endpoint(settings.driver, DEFAULT_DRIVE_PORT)
    remote = RemoteDriver(endpoint, settings.driver_config.rate_hz, clock, recorder)
    return None, remote, f"driver {remote.link.endpoint}"


def run_teleop(settings: TeleopSettings, report: Report, stdin_fd: int = 0, screen: TextIO | None = None) -> str:
    """Drive from the keyboard until Ctrl-C; returns why it ended."""
    reader = KeyReader(stdin_fd)  # refuses without a terminal, before anything else happens
    output = check_output(settings.output)
    if settings.driver is not None and settings.robot is not None:
        raise UnsafeTargetError("give --robot to the rollo drive that drives it, not to teleop --driver")
    clock = WallClock()
    guard = SignalGuard()
    status = StatusLine(screen or sys.stdout)
    report = status.said(report)  # on the terminal: above the status line, not glued onto it
    end = RunEnd("quit")
    kept: list[bool] = []  # the recording is kept once the sink opened: something was driven
    # the guard and the shutdown stack come first: a signal that lands while the sink opens finds
    # everything opened already registered, to run last to first (the stop goes out first)
    with guard, shutdown(guard) as closing:
        recorder = open_recorder(output, paths.APP_TELEOP, settings.viewer, clock.now_s())
        closing.callback(lambda: recorder.end(kept=bool(kept)))
        target, sink, where = _open_sink(settings, clock, recorder, guard, report)
        kept.append(True)
        if target is not None:
            closing.callback(target.close, clock, recorder)
        closing.callback(end.record, recorder, clock, lambda reason: f"teleop end ({reason}): stop sent")
        closing.enter_context(reader)  # raw keys from here on, the terminal restored whatever happens
        closing.callback(status.end)
        closing.callback(reader.restore)
        closing.callback(sink.stop)
        keyboard = _Keyboard(settings, sink, recorder, clock.now_s())

        def redraw() -> None:
            state = keyboard.state
            status.draw(f"speed {state.speed:+.1f} turn {state.turn:+.1f} | {sink.status()} | rec {output.name}")

        try:
            recorder.event(clock.now_s(), f"teleop start: {where}")
            status.help(f"rollo teleop → {where}")
            status.help(KEY_HELP)
            redraw()
            while True:
                keyboard.tick(clock.now_s())
                redraw()
                ready = bool(wait_readable(clock, [stdin_fd], keyboard.wake_s()))
                now = clock.now_s()
                keys = keyboard.read(reader, ready, now)
                for key in keys:
                    keyboard.press(key, now)
                if keys:
                    redraw()
        except Quit as exc:
            end.reason = exc.reason
        except Interrupted as exc:
            # Ctrl-C is how teleop is quit; SIGTERM and SIGHUP interrupt it.
            end.reason = "quit" if exc.signal_name == "SIGINT" else f"interrupted by {exc.signal_name}"
        except EmergencyStopError as exc:
            end.reason = str(exc)
            raise
        except Exception:
            end.reason = "stopped by the error below"
            raise
    return end.reason

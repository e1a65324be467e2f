"""Live runs on the wall clock: ``rollo teleop`` and ``rollo drive``.

Both are one select loop: the driver's deadline (next tick or watchdog) is the timeout, and
keys or command datagrams wake it at once, so a new command goes out without waiting for a tick.
Every way out (quit, a signal, a lost terminal, an exception) sends the stop datagram, restores
the terminal and closes the recording."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Protocol

from rollo.errors import Interrupted, MalformedDatagramError, RecordingError, RolloError, UnsafeTargetError
from rollo.io.clock import Clock, WallClock
from rollo.io.files import check_output, write_atomically
from rollo.io.link import (
    COMMAND_RECEIVE_BUFFER_BYTES,
    MAX_BATCH,
    Endpoint,
    UdpLink,
    bind_udp,
    bound_endpoint,
    drain,
    wait_readable,
)
from rollo.io.tally import RejectTally
from rollo.robot.command import STOP_TWIST, CommandError, Twist, parse_command
from rollo.robot.driver import DriverConfig, DriverCore, EventKind, Step
from rollo.robot.protocol import decode_datagram, describe, hex_string, velocities_to_datagram
from rollo.robot.safety import SignalGuard
from rollo.run import Report
from rollo.run.recording import Recorder, ViewerOptions, open_recorder
from rollo.run.target import LiveFilterSettings, Target, stop_then_record
from rollo.sim.robot import SimConfig

#: How many times a remote-driver client repeats its final stop command.
REMOTE_STOP_REPEATS = 3


class EmergencyStopError(RolloError):
    """The watchdog fired with ``--em < 0``: the run ends with an error after its stop burst."""


class Quit(Exception):  # noqa: N818 - control flow, not an error
    """The user quit (Ctrl-C read as a key, or the terminal went away)."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


@dataclass(slots=True)
class RunEnd:
    """Why a run ended, as the loop learns it; told in the recording at shutdown."""

    reason: str

    def record(self, recorder: Recorder, clock: Clock, text: Callable[[str], str]) -> None:
        """The end as an event; a recording that cannot take it must not stop the shutdown."""
        with contextlib.suppress(Exception):
            recorder.event(clock.now_s(), text(self.reason), "WARN")


@contextlib.contextmanager
def shutdown(guard: SignalGuard) -> Iterator[contextlib.ExitStack]:
    """What a run opened, closed at its end in reverse order of registration, each step even if
    one before it failed, with signals held back: the one way a live run shuts down."""
    closing = contextlib.ExitStack()
    try:
        yield closing
    finally:
        with guard.shield():
            closing.close()


class CommandSink(Protocol):
    """Where teleop's twists go: a driver in this process, or a ``rollo drive`` elsewhere."""

    def command(self, t_s: float, twist: Twist, source: str) -> None: ...
    def advance(self, t_s: float) -> None: ...
    def deadline_s(self) -> float: ...
    def stop(self) -> None: ...
    def status(self) -> str: ...


class InProcessDriver:
    """The driver loop in this process: datagrams to the target, watchdog, recording."""

    def __init__(
        self,
        config: DriverConfig,
        target: Target,
        clock: Clock,
        recorder: Recorder,
        guard: SignalGuard,
        report: Report,
    ) -> None:
        self.core = DriverCore(config, clock.now_s())
        self.target = target
        self.clock = clock
        self.recorder = recorder
        recorder.settings({"driver_rate_hz": config.rate_hz})
        self.guard = guard
        self.report = report
        self.sent = 0

    def _apply(self, step: Step) -> None:
        if step.send:
            # send first, record after: a burst goes out back to back, whatever recording costs
            with self.guard.critical():
                sent_s = []
                for datagram in step.send:
                    self.target.link.send(datagram)
                    self.sent += 1
                    sent_s.append(self.clock.now_s())
                for t_s, datagram in zip(sent_s, step.send, strict=True):
                    self.recorder.datagram(t_s, datagram, with_wheel_speeds=False)
        if step.wheel_speeds is not None:
            now = self.clock.now_s()
            self.recorder.wheel_speeds(now, step.wheel_speeds)
            if self.target.localizer is not None:
                speeds = step.wheel_speeds
                self.target.localizer.odometry_sample(now, speeds.left_rad_s, speeds.right_rad_s)
        for event in step.events:
            self.report(event.text)
            self.recorder.emergency(event.t_s, event.kind is not EventKind.RESUMED, event.text)
            if event.kind is EventKind.EXIT:
                raise EmergencyStopError(event.text)

    def command(self, t_s: float, twist: Twist, source: str) -> None:
        self.recorder.command(t_s, twist.linear, twist.angular, source)
        self._apply(self.core.command(t_s, velocities_to_datagram(twist.linear, twist.angular)))

    def forward(self, t_s: float, datagram: bytes) -> None:
        """A datagram from another program, driven on as a command (``rollo localize``)."""
        self._apply(self.core.command(t_s, datagram))

    def refresh(self, t_s: float, twist: Twist) -> None:
        """Re-publish the current twist (the original's control node did so every tick)."""
        self._apply(self.core.command(t_s, velocities_to_datagram(twist.linear, twist.angular)))

    def advance(self, t_s: float) -> None:
        self._apply(self.core.advance(t_s))

    def deadline_s(self) -> float:
        return self.core.deadline_s()

    def stop_unless_stopped(self) -> None:
        """The stop burst, unless the watchdog's exit (``--em < 0``) already sent it."""
        if not self.core.exit_requested:
            self.stop()

    def stop(self) -> None:
        """The stop burst, recorded (the ticks publish the wheel speeds)."""
        self.sent += stop_then_record(self.target.link, self.recorder, self.clock, with_wheel_speeds=False)

    def status(self) -> str:
        decoded = decode_datagram(self.core.current)
        state = "EMERGENCY STOP" if self.core.emergency else "ok"
        return f"{hex_string(self.core.current)} {describe(decoded)} | sent {self.sent} | {state}"


class RemoteDriver:
    """Twists as text to a ``rollo drive`` on loopback, at once on change and every tick."""

    def __init__(self, endpoint: Endpoint, rate_hz: float, clock: WallClock, recorder: Recorder) -> None:
        self.link = UdpLink(endpoint)  # loopback only: a driver is a local service
        self.period_s = 1.0 / rate_hz
        self.next_tick_s = clock.now_s()
        self.current = STOP_TWIST
        self.recorder = recorder
        self.sent = 0

    def _send(self, twist: Twist) -> None:
        self.link.send(twist.to_text().encode())
        self.sent += 1

    def command(self, t_s: float, twist: Twist, source: str) -> None:
        self.recorder.command(t_s, twist.linear, twist.angular, source)
        if twist != self.current:
            self.current = twist
            self._send(twist)

    def refresh(self, t_s: float, twist: Twist) -> None:
        self.current = twist

    def advance(self, t_s: float) -> None:
        if t_s >= self.next_tick_s:
            self.next_tick_s = max(self.next_tick_s + self.period_s, t_s)
            self._send(self.current)

    def deadline_s(self) -> float:
        return self.next_tick_s

    def stop(self) -> None:
        for _ in range(REMOTE_STOP_REPEATS):
            with contextlib.suppress(OSError):
                self._send(STOP_TWIST)
        self.link.close()

    def status(self) -> str:
        return f"to driver {self.link.endpoint} | sent {self.sent}"


@dataclass(frozen=True, slots=True)
class ServiceSettings:
    """A driver service (``rollo drive``, ``rollo localize``)."""

    listen: Endpoint
    robot: str | None = None
    driver_config: DriverConfig = field(default_factory=DriverConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    output: Path = Path("drive.rrd")
    duration_s: float | None = None
    viewer: ViewerOptions = field(default_factory=ViewerOptions)
    live_filter: LiveFilterSettings = field(default_factory=LiveFilterSettings)
    ready_file: Path | None = None  # gets the command port once the loop takes commands


class CommandServer:
    """Loopback UDP port for velocity commands."""

    def __init__(self, endpoint: Endpoint) -> None:
        try:
            self.socket = bind_udp(endpoint, loopback_only=True, receive_buffer_bytes=COMMAND_RECEIVE_BUFFER_BYTES)
        except UnsafeTargetError:
            raise UnsafeTargetError(f"the command port listens on loopback only, not {endpoint}") from None

    @property
    def endpoint(self) -> Endpoint:
        return bound_endpoint(self.socket)

    def receive(self) -> list[tuple[bytes, str]]:
        """What is queued, at most :data:`MAX_BATCH` datagrams (the loop's tick comes first)."""
        return [(data, f"{sender[0]}:{sender[1]}") for data, sender in drain(self.socket, 4096, MAX_BATCH)]

    def close(self) -> None:
        self.socket.close()


class Accepts(StrEnum):
    """What a driver service takes on its command port."""

    TWIST = "twist"  #: velocity commands as text or JSON (rollo drive)
    DATAGRAM = "datagram"  #: raw 3-byte robot datagrams (rollo localize, in the path of teleop or square)


def serve_commands(
    settings: ServiceSettings,
    accepts: Accepts,
    application_id: str,
    report: Report,
    on_ready: Callable[[Endpoint], None] | None = None,
) -> str:
    """Take commands on the loopback port and drive them until a signal, the duration, or an
    ``--em < 0`` emergency; returns why it ended."""
    name = "localize" if accepts == Accepts.DATAGRAM else "drive"
    output = check_output(settings.output)
    clock = WallClock()
    guard = SignalGuard()
    end = RunEnd("duration reached")
    opened = _Opened()
    # the guard and the shutdown stack come first: a signal that lands while the target opens or
    # the loop starts finds everything opened already registered, to run last to first
    with guard, shutdown(guard) as closing:
        closing.callback(opened.tell_end, clock, report, lambda reason: f"{name} end ({reason})", end, output)
        server = CommandServer(settings.listen)
        closing.callback(server.close)
        recorder = open_recorder(output, application_id, settings.viewer, clock.now_s())
        closing.callback(opened.end_recording, recorder)  # discarded unless driven: an older file stays
        target = Target(settings.robot, settings.sim, clock, recorder, settings.live_filter, report)
        closing.callback(target.close, clock, recorder)
        opened.driver = driver = InProcessDriver(settings.driver_config, target, clock, recorder, guard, report)
        opened.intake = intake = CommandIntake(accepts, driver, recorder, report)
        closing.callback(end.record, recorder, clock, lambda reason: f"{name} end ({reason})")
        closing.callback(driver.stop_unless_stopped)
        try:
            config = settings.driver_config
            ready_line = (
                f"rollo {name}: commands on udp {server.endpoint} → {target.description};"
                f" {config.rate_hz:g} Hz, watchdog {config.timeout_s:g} s ({'exit' if config.em_s < 0 else 'wait'})"
            )
            recorder.event(clock.now_s(), f"{name} start: {target.description}")
            _drop_stale(server, report)
            if on_ready is not None:
                on_ready(server.endpoint)
            until = None if settings.duration_s is None else clock.now_s() + settings.duration_s
            # ready: the port is bound and the loop below takes what comes from now on
            report(ready_line)
            if settings.ready_file is not None:
                _write_ready_file(settings.ready_file, server.endpoint)
            while until is None or clock.now_s() < until:
                driver.advance(clock.now_s())
                deadline = driver.deadline_s() if until is None else min(driver.deadline_s(), until)
                if wait_readable(clock, [server.socket.fileno()], deadline):
                    # a bounded batch, stamped when it was read: the tick after it is on time
                    intake.take(clock.now_s(), server.receive())
                intake.tell_rejections(clock.now_s())
        except Interrupted as exc:
            end.reason = f"interrupted by {exc.signal_name}"
        except EmergencyStopError as exc:
            end.reason = str(exc)
            raise
        except Exception:
            end.reason = "stopped by the error below"  # a full disk, say: not "duration reached"
            raise
    return end.reason


@dataclass(slots=True)
class _Opened:
    """What a service has opened so far, for its shutdown: the driver exists once the target does."""

    driver: InProcessDriver | None = None
    intake: CommandIntake | None = None

    def end_recording(self, recorder: Recorder) -> None:
        recorder.end(kept=self.driver is not None)

    def tell_end(self, clock: Clock, report: Report, line: Callable[[str], str], end: RunEnd, output: Path) -> None:
        if self.driver is None or self.intake is None:
            return  # it never started: the error says why
        self.intake.tell_rejections(clock.now_s(), final=True)
        report(f"{line(end.reason)}: {self.driver.sent} datagrams sent; recording {output}")


def _drop_stale(server: CommandServer, report: Report) -> None:
    """What came while starting is stale (seconds old): dropped, and said so, never driven."""
    stale = 0
    for _ in range(1000):  # bounded: a flood that goes on is the loop's to shed
        batch = server.receive()
        if not batch:
            break
        stale += len(batch)
    if stale:
        report(f"dropped {stale} commands that came before rollo was ready")


def _write_ready_file(path: Path, endpoint: Endpoint) -> None:
    """The command port for programs that wait for it (checked writable before the run starts)."""
    try:
        write_atomically(path, f"{endpoint}\n".encode())
    except OSError as exc:
        raise RecordingError(f"cannot write {path}: {exc.strerror or exc}") from None


class CommandIntake:
    """Commands from other programs into the driver, a bounded batch at a time, stamped with the
    time the batch was read. Every change is driven in order; a repeat of the command before it
    in the same batch is counted, not driven again (same stamp, same command: nothing to do), so
    a flood of one command costs one driven command a batch. Rejected ones are told as a count
    once a second."""

    def __init__(self, accepts: Accepts, driver: InProcessDriver, recorder: Recorder, report: Report) -> None:
        self.accepts = accepts
        self.driver = driver
        self.recorder = recorder
        self.report = report
        self.tally = RejectTally()
        self._last: Twist | bytes | None = None  # the last command told

    def _reject(self, t_s: float, text: str) -> None:
        line = self.tally.add(t_s, text)
        if line is not None:
            self.report(line)
            self.recorder.event(t_s, line, "WARN")

    def tell_rejections(self, t_s: float, *, final: bool = False) -> None:
        line = self.tally.flush(t_s) if final else self.tally.due(t_s)
        if line is not None:
            self.report(line)
            if not final:
                self.recorder.event(t_s, line, "WARN")

    def take(self, t_s: float, batch: list[tuple[bytes, str]]) -> None:
        raw = self.accepts == Accepts.DATAGRAM
        what = "datagram" if raw else "command"
        previous: Twist | bytes | None = None
        for data, sender in batch:
            try:
                value: Twist | bytes = data if raw else parse_command(data)
                decoded = decode_datagram(data) if raw else None
            except (CommandError, MalformedDatagramError) as exc:
                self._reject(t_s, f"rejected {what} from {sender}: {exc}")
                continue
            if value == previous:
                continue
            previous = value
            if value != self._last:
                self._last = value
                if decoded is not None:
                    self.report(f"datagram {hex_string(data)} ({describe(decoded)}) from {sender}")
                elif isinstance(value, Twist):
                    self.report(f"command {value.to_text()} from {sender}")
            if isinstance(value, Twist):
                self.driver.command(t_s, value, sender)
            else:
                self.driver.forward(t_s, value)

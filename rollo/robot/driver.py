"""The driver: the original communication loop as one component, with its emergency watchdog.

:class:`DriverCore` is pure (times in, datagrams out): at ``rate_hz`` it sends the current
datagram; a command that changes the datagram is sent at once, not at the next tick; if no
command arrives for ``|em_s|`` seconds it sends the stop datagram 10 times and then keeps
sending stop at every tick until the next command (``em_s > 0``), or asks to exit
(``em_s < 0``). The original truncated the elapsed time to whole seconds (3 s fired at 4 s);
here the watchdog has its own deadline, exact to the loop's wake-up.

Every tick also publishes the modelled wheel speeds of the current datagram (zero during an
emergency stop), and so does every change of the datagram, the moment it is sent: the odometry
input of the filter (the robot drives a new command when it gets it, not at the next tick).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

from rollo.robot.kinematics import WheelSpeeds
from rollo.robot.model import datagram_wheel_speeds
from rollo.robot.protocol import STOP, STOP_BURST

DEFAULT_RATE_HZ = 10.0
DEFAULT_EM_S = 3.0
#: The robot takes a datagram at a time over Wi-Fi; faster than this is a busy loop, not a rate.
MAX_RATE_HZ = 100.0
MAX_EM_S = 3600.0
#: Times closer than this count as equal (float sums of periods).
_EPS_S = 1e-9


@dataclass(frozen=True, slots=True)
class DriverConfig:
    rate_hz: float = DEFAULT_RATE_HZ
    em_s: float = DEFAULT_EM_S  # watchdog timeout (s); negative: exit after the stop burst

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0 < self.rate_hz <= MAX_RATE_HZ):
            raise ValueError(f"--rate must be in (0, {MAX_RATE_HZ:g}] Hz, got {self.rate_hz:g}")
        if not math.isfinite(self.em_s) or self.em_s == 0 or abs(self.em_s) > MAX_EM_S:
            raise ValueError(f"--em must be a non-zero number of seconds within ±{MAX_EM_S:g}, got {self.em_s:g}")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def timeout_s(self) -> float:
        return abs(self.em_s)


class EventKind(StrEnum):
    EMERGENCY = "emergency"
    RESUMED = "resumed"
    EXIT = "exit"


@dataclass(frozen=True, slots=True)
class DriverEvent:
    kind: EventKind
    t_s: float
    text: str


@dataclass(slots=True)
class Step:
    """What the driver asks for at one instant."""

    send: list[bytes] = field(default_factory=list)
    wheel_speeds: WheelSpeeds | None = None  # set on a tick
    events: list[DriverEvent] = field(default_factory=list)


class DriverCore:
    """Pure state of the driver loop."""

    def __init__(self, config: DriverConfig, start_s: float) -> None:
        self.config = config
        self.current = STOP
        self.last_command_s = start_s
        self._start_s = start_s
        self._tick_k = 0  # ticks fall on start + k·period exactly, so they never drift
        self.emergency = False
        self.exit_requested = False
        self.ticks = 0

    @property
    def next_tick_s(self) -> float:
        return self._start_s + self._tick_k * self.config.period_s

    def deadline_s(self) -> float:
        """When :meth:`advance` next has something to do."""
        if self.emergency or self.exit_requested:
            return self.next_tick_s
        return min(self.next_tick_s, self.last_command_s + self.config.timeout_s)

    def command(self, t_s: float, datagram: bytes) -> Step:
        """A command arrived: refresh the watchdog; send at once if the datagram changes."""
        step = Step()
        if self.exit_requested:
            return step
        self.last_command_s = t_s
        if self.emergency:
            self.emergency = False
            step.events.append(DriverEvent(EventKind.RESUMED, t_s, "command received: driving resumed"))
            self.current = datagram
            step.send.append(datagram)
            step.wheel_speeds = datagram_wheel_speeds(datagram)
        elif datagram != self.current:
            self.current = datagram
            step.send.append(datagram)
            step.wheel_speeds = datagram_wheel_speeds(datagram)
        return step

    def advance(self, t_s: float) -> Step:
        """Run the watchdog and the tick due at ``t_s``."""
        step = Step()
        if self.exit_requested:
            return step
        if not self.emergency and t_s >= self.last_command_s + self.config.timeout_s - _EPS_S:
            self.emergency = True
            self.current = STOP
            step.send.extend([STOP] * STOP_BURST)
            silent = t_s - self.last_command_s
            if self.config.em_s < 0:
                self.exit_requested = True
                text = (
                    f"emergency stop: no command for {silent:.2f} s; stop sent {STOP_BURST} times, exiting (--em < 0)"
                )
                step.events.append(DriverEvent(EventKind.EXIT, t_s, text))
                return step
            text = f"emergency stop: no command for {silent:.2f} s; stop sent {STOP_BURST} times, waiting for a command"
            step.events.append(DriverEvent(EventKind.EMERGENCY, t_s, text))
            # The burst replaces this tick's send; the tick schedule carries on.
            if t_s >= self.next_tick_s - _EPS_S:
                self._schedule_next_tick(t_s)
                step.wheel_speeds = datagram_wheel_speeds(self.current)
            return step
        if t_s >= self.next_tick_s - _EPS_S:
            self._schedule_next_tick(t_s)
            step.send.append(self.current)
            step.wheel_speeds = datagram_wheel_speeds(self.current)
        return step

    def _schedule_next_tick(self, t_s: float) -> None:
        self.ticks += 1
        # the first tick after t_s; when the loop was late by periods, the missed ones are skipped
        due = math.floor((t_s - self._start_s) / self.config.period_s + _EPS_S) + 1
        self._tick_k = max(self._tick_k + 1, due)

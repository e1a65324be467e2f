"""The driver core: tick sends, immediate commands, the watchdog to the instant."""

from __future__ import annotations

import pytest

from rollo.robot.driver import DriverConfig, DriverCore, EventKind
from rollo.robot.kinematics import WheelSpeeds
from rollo.robot.protocol import STOP

FWD = bytes.fromhex("7C 56 25")
FWD12 = bytes.fromhex("7C 55 11")


def run_until(core: DriverCore, end_s: float, commands: dict[float, bytes] | None = None) -> list[tuple[float, bytes]]:
    """Drive the core as the live loop does (wake at each deadline or command), bounded."""
    commands = dict(commands or {})
    sent: list[tuple[float, bytes]] = []
    now = 0.0
    for _ in range(10_000):
        pending = [t for t in commands if t <= core.deadline_s()]
        if pending:
            now = min(pending)
            sent += [(now, d) for d in core.command(now, commands.pop(now)).send]
            continue
        now = core.deadline_s()
        if now > end_s or core.exit_requested:
            break
        sent += [(now, d) for d in core.advance(now).send]
    return sent


def test_ticks_at_the_rate_and_commands_at_once() -> None:
    core = DriverCore(DriverConfig(rate_hz=10.0, em_s=3.0), start_s=0.0)
    sent = run_until(core, 0.95, {0.234: FWD, 0.5: FWD, 0.61: FWD12})
    times = [round(t, 3) for t, _ in sent]
    assert times == [0.0, 0.1, 0.2, 0.234, 0.3, 0.4, 0.5, 0.6, 0.61, 0.7, 0.8, 0.9]
    assert [d for _, d in sent] == [STOP] * 3 + [FWD] * 5 + [FWD12] * 4  # 0.5: same datagram, no extra send


def test_watchdog_fires_exactly_after_em_and_sends_the_burst() -> None:
    core = DriverCore(DriverConfig(rate_hz=10.0, em_s=0.75), start_s=0.0)
    step = core.command(0.02, FWD)
    assert step.send == [FWD]
    assert core.deadline_s() == 0.0  # the first tick is still due
    sent = run_until(core, 1.25)
    burst_at = [t for t, d in sent if d == STOP]
    assert burst_at[:10] == [pytest.approx(0.77)] * 10  # 0.02 + 0.75, not at the next tick
    assert core.emergency
    # after the burst the driver keeps sending stop at every tick
    assert [round(t, 2) for t in burst_at[10:]] == [0.8, 0.9, 1.0, 1.1, 1.2]


def test_emergency_ticks_publish_zero_wheel_speeds_and_a_command_resumes() -> None:
    core = DriverCore(DriverConfig(rate_hz=10.0, em_s=0.5), start_s=0.0)
    core.command(0.0, FWD)
    first = core.advance(0.0)
    assert first.send == [FWD]
    assert first.wheel_speeds == WheelSpeeds(16.72931, 16.7356)
    events = core.advance(0.5).events
    assert [e.kind for e in events] == [EventKind.EMERGENCY]
    tick = core.advance(0.6)
    assert tick.send == [STOP] and tick.wheel_speeds == WheelSpeeds(0.0, 0.0)
    resumed = core.command(0.63, FWD)
    assert resumed.send == [FWD]
    assert [e.kind for e in resumed.events] == [EventKind.RESUMED]
    assert not core.emergency
    assert core.advance(0.7).send == [FWD]


def test_negative_em_exits_after_the_burst() -> None:
    core = DriverCore(DriverConfig(rate_hz=10.0, em_s=-0.3), start_s=0.0)
    core.command(0.0, FWD)
    sent = run_until(core, 5.0)
    assert [d for _, d in sent][-10:] == [STOP] * 10
    assert sent[-1][0] == pytest.approx(0.3)
    assert core.exit_requested
    assert core.command(0.4, FWD).send == []
    assert core.advance(0.5).send == []


def test_missed_ticks_are_skipped_not_bunched() -> None:
    core = DriverCore(DriverConfig(rate_hz=10.0, em_s=10.0), start_s=0.0)
    core.advance(0.0)
    step = core.advance(0.55)  # the loop was late by several periods
    assert step.send == [STOP]
    assert core.next_tick_s == pytest.approx(0.6)


@pytest.mark.parametrize("kwargs", [{"rate_hz": 0.0}, {"em_s": 0.0}, {"rate_hz": float("nan")}])
def test_bad_config(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        DriverConfig(**kwargs)


def test_a_changed_command_publishes_its_wheel_speeds_the_moment_it_is_sent() -> None:
    """Issue 29, item 2: the filter learnt a change at the next tick, up to 100 ms late (a turn's
    1.5° of odometry, the follower steering on it); a repeat publishes nothing (the ticks do)."""
    core = DriverCore(DriverConfig(rate_hz=10.0, em_s=3.0), start_s=0.0)
    assert core.advance(0.0).wheel_speeds == WheelSpeeds(0.0, 0.0)
    changed = core.command(0.234, FWD)
    assert changed.send == [FWD] and changed.wheel_speeds == WheelSpeeds(16.72931, 16.7356)
    repeated = core.command(0.25, FWD)
    assert repeated.send == [] and repeated.wheel_speeds is None
    assert core.advance(0.3).wheel_speeds == WheelSpeeds(16.72931, 16.7356)

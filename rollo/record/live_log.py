"""What a live run logs row by row: datagrams, commanded levels, wheel speeds, twists, keys,
emergencies and events. Numbers and strings in, one row each, at the time given (s since the
epoch)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from rollo.record import paths
from rollo.record.columns import scalar_rows
from rollo.record.style import Styles
from rollo.record.timeline import Timelines


class ScalarLog:
    """Scalars of a stream, each entity styled (name, colour, steps) on first use, every row on
    both timelines."""

    def __init__(self, styles: Styles, times: Timelines) -> None:
        self.styles = styles
        self.times = times

    def log(self, rec: rr.RecordingStream, entity: str, value: float | list[float]) -> None:
        self.styles.apply(rec, entity)
        rec.log(entity, rr.Scalars(value))


def log_datagram(
    rec: rr.RecordingStream, scalars: ScalarLog, t_s: float, hex_text: str, mode: str, left_pct: int, right_pct: int
) -> None:
    """One datagram sent: its row and the commanded levels (%)."""
    scalars.times.set(rec, t_s)
    rec.log(paths.DATAGRAM, rr.AnyValues(hex=hex_text, mode=mode, left_pct=left_pct, right_pct=right_pct))
    scalars.log(rec, paths.COMMAND_LEFT_PCT, left_pct)
    scalars.log(rec, paths.COMMAND_RIGHT_PCT, right_pct)


def log_datagrams(
    rec: rr.RecordingStream,
    styles: Styles,
    times: Timelines,
    t_s: np.ndarray,
    hex_texts: list[str],
    modes: list[str],
    left_pct: np.ndarray,
    right_pct: np.ndarray,
) -> None:
    """Datagrams sent, in columns: their rows (as :func:`log_datagram` logs one) and the commanded
    levels (%)."""
    indexes = times.columns(t_s)
    rec.send_columns(
        paths.DATAGRAM,
        indexes=indexes,
        columns=rr.AnyValues.columns(hex=hex_texts, mode=modes, left_pct=left_pct, right_pct=right_pct),
    )
    for entity, values in ((paths.COMMAND_LEFT_PCT, left_pct), (paths.COMMAND_RIGHT_PCT, right_pct)):
        styles.apply(rec, entity)
        rec.send_columns(entity, indexes=indexes, columns=scalar_rows(np.asarray(values, dtype=np.float64)))


def log_wheel_speed_columns(
    rec: rr.RecordingStream,
    styles: Styles,
    times: Timelines,
    t_s: np.ndarray,
    left_rad_s: np.ndarray,
    right_rad_s: np.ndarray,
) -> None:
    """Modelled wheel speeds (rad/s), in columns: (left, right) a row."""
    styles.apply(rec, paths.WHEEL_SPEEDS)
    speeds = np.column_stack([left_rad_s, right_rad_s])
    rec.send_columns(paths.WHEEL_SPEEDS, indexes=times.columns(t_s), columns=scalar_rows(speeds))


def log_wheel_speeds(
    rec: rr.RecordingStream, scalars: ScalarLog, t_s: float, left_rad_s: float, right_rad_s: float
) -> None:
    """Modelled wheel speeds (rad/s)."""
    scalars.times.set(rec, t_s)
    scalars.log(rec, paths.WHEEL_SPEEDS, [left_rad_s, right_rad_s])


def log_command(
    rec: rr.RecordingStream, scalars: ScalarLog, t_s: float, linear: float, angular: float, source: str
) -> None:
    """A velocity command taken by the driver."""
    scalars.times.set(rec, t_s)
    rec.log(paths.COMMAND, rr.AnyValues(linear=linear, angular=angular, source=source))
    scalars.log(rec, paths.TWIST_LINEAR, linear)
    scalars.log(rec, paths.TWIST_ANGULAR, angular)


def log_key(rec: rr.RecordingStream, times: Timelines, t_s: float, key: str, speed: float, turn: float) -> None:
    """A key pressed in teleop and the speed/turn it gave."""
    times.set(rec, t_s)
    rec.log(
        paths.KEY,
        rr.TextLog(f"{key} → speed {speed:+.1f}, turn {turn:+.1f}", level="INFO"),
        rr.AnyValues(key=key, speed=speed, turn=turn),
    )


def log_emergency(rec: rr.RecordingStream, scalars: ScalarLog, t_s: float, active: bool, text: str) -> None:
    scalars.times.set(rec, t_s)
    scalars.log(rec, paths.EMERGENCY, 1.0 if active else 0.0)
    rec.log(paths.EVENTS, rr.TextLog(text, level="WARN" if active else "INFO"))


class Repeats:
    """An event that says what the one before it said is not a line of its own: the repeats are
    counted and told once, at the last repeat's time, when another event comes or the run ends
    ("(the event above 18 more times: mocap: stream lost)")."""

    def __init__(self) -> None:
        self._last: tuple[str, str | None] | None = None
        self._count = 0
        self._last_s = 0.0

    def take(self, t_s: float, text: str, level: str | None) -> list[tuple[float, str, str | None]]:
        """The events to log now for this one: none (a repeat), or the repeats' line and it."""
        if self._last == (text, level):
            self._count += 1
            self._last_s = t_s
            return []
        told = self.flush()
        self._last = (text, level)
        return [*told, (t_s, text, level)]

    def flush(self) -> list[tuple[float, str, str | None]]:
        """The repeats' line, if there were any since the event they repeat."""
        if not self._count or self._last is None:
            return []
        count, self._count = self._count, 0
        text, level = self._last
        return [(self._last_s, f"(the event above {count} more time{'s' if count > 1 else ''}: {text})", level)]


def log_event(rec: rr.RecordingStream, times: Timelines, t_s: float, text: str, level: str | None = "INFO") -> None:
    times.set(rec, t_s)
    rec.log(paths.EVENTS, rr.TextLog(text, level=level))


__all__ = [
    "Repeats",
    "ScalarLog",
    "log_command",
    "log_datagram",
    "log_datagrams",
    "log_emergency",
    "log_event",
    "log_key",
    "log_wheel_speed_columns",
    "log_wheel_speeds",
]

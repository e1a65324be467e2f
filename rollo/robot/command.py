"""Velocity commands from other programs (the ``rollo drive`` wire format), parsed purely.

One UDP datagram, UTF-8, one command:

* text ``V W``: linear and angular velocity in the unit range, separated by spaces or a comma,
  e.g. ``0.3 0`` or ``0.4,-0.3``; ``stop`` is ``0 0``;
* JSON ``{"linear": V, "angular": W}``.

Both values must be finite and within [−1, 1]; anything else is rejected with a reason.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

from rollo.errors import RolloError

MAX_COMMAND_BYTES = 512

#: The loopback command port of ``rollo drive`` (``rollo localize`` takes datagrams on 9920).
DEFAULT_DRIVE_PORT = 9910


class CommandError(RolloError, ValueError):
    """A command datagram that is not a velocity command."""


@dataclass(frozen=True, slots=True)
class Twist:
    """Linear (x) and angular (z) velocity in the unit range."""

    linear: float
    angular: float

    def to_text(self) -> str:
        return f"{self.linear:g} {self.angular:g}"


STOP_TWIST = Twist(0.0, 0.0)


def _value(raw: object, name: str) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float | str):
        raise CommandError(f"{name} must be a number, got {raw!r}")
    try:
        value = float(raw)
    except ValueError:
        raise CommandError(f"{name} must be a number, got {raw!r}") from None
    if not math.isfinite(value):
        raise CommandError(f"{name} must be finite, got {raw!r}")
    if abs(value) > 1.0:
        raise CommandError(f"{name} {value:g} is outside [-1, 1]")
    return value


def parse_command(data: bytes) -> Twist:
    """The twist in one command datagram, or :class:`CommandError` with the reason."""
    if len(data) > MAX_COMMAND_BYTES:
        raise CommandError(f"command of {len(data)} bytes is longer than {MAX_COMMAND_BYTES}")
    try:
        text = data.decode("utf-8").strip()
    except UnicodeDecodeError:
        raise CommandError("command is not UTF-8 text") from None
    if not text:
        raise CommandError("empty command")
    if text.startswith("{"):
        try:
            obj = json.loads(text)
        except json.JSONDecodeError as exc:
            raise CommandError(f"bad JSON: {exc.msg}") from None
        if not isinstance(obj, dict) or set(obj) != {"linear", "angular"}:
            raise CommandError('JSON command must be {"linear": V, "angular": W}')
        return Twist(_value(obj["linear"], "linear"), _value(obj["angular"], "angular"))
    if text.lower() == "stop":
        return STOP_TWIST
    parts = text.replace(",", " ").split()
    if len(parts) != 2:
        raise CommandError(f'expected "V W", "stop" or JSON, got {text[:40]!r}')
    return Twist(_value(parts[0], "linear"), _value(parts[1], "angular"))

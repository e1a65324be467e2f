"""The 3-byte datagram Rollo understands: ``[mode, left, right]``, nothing ever sent back.

Velocities (linear, angular) in the unit range map to a datagram by the original's decoding rule,
with its bugs fixed (see :func:`velocities_to_datagram`); :func:`decode_datagram` is the inverse
view: bytes back to mode and wheel percentages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

from rollo.errors import MalformedDatagramError

DATAGRAM_LENGTH = 3

#: Speed levels (percent of full speed) in index order 0..8.
SPEED_LEVELS_PCT: tuple[int, ...] = (6, 12, 19, 25, 31, 38, 44, 50, 56)
#: Wire byte of each speed level, left wheel.
LEFT_BYTES: tuple[int, ...] = (0x50, 0x55, 0x56, 0x57, 0x59, 0x5F, 0x60, 0x61, 0x62)
#: Wire byte of each speed level, right wheel. 19 % is 0x25: 0x12 makes the firmware misbehave.
RIGHT_BYTES: tuple[int, ...] = (0x10, 0x11, 0x25, 0x13, 0x1A, 0x1B, 0x1C, 0x1D, 0x24)

#: Below this magnitude a linear or angular velocity counts as zero.
VELOCITY_TOLERANCE = 0.01
#: Full-scale span of the speed range in percent (56 − 6) and its step (the minimum level).
SPEED_RANGE_PCT = 50.0
SPEED_STEP_PCT = 6.0
#: Guards ``trunc`` against 4.9999999 when the exact value is a whole level (x = 0.6 → 5, not 4).
_INDEX_EPSILON = 1e-9

_LEFT_PCT_BY_BYTE = dict(zip(LEFT_BYTES, SPEED_LEVELS_PCT, strict=True))
_RIGHT_PCT_BY_BYTE = dict(zip(RIGHT_BYTES, SPEED_LEVELS_PCT, strict=True))


class Mode(IntEnum):
    """First byte of a datagram."""

    STOP = 0x7B
    FORWARD = 0x7C
    BACKWARD = 0x7D
    ROTATE_LEFT = 0x7E  # on the spot, counter-clockwise
    ROTATE_RIGHT = 0x7F  # on the spot, clockwise


@dataclass(frozen=True, slots=True)
class Decoded:
    """A datagram read back: mode and wheel speed levels in percent."""

    mode: Mode
    left_pct: int
    right_pct: int


def level_index(pct: int) -> int:
    """Index 0..8 of a speed level given in percent."""
    try:
        return SPEED_LEVELS_PCT.index(pct)
    except ValueError:
        raise MalformedDatagramError(
            f"{pct} % is not a Rollo speed level (levels: {', '.join(map(str, SPEED_LEVELS_PCT))})"
        ) from None


def encode(mode: Mode, left_pct: int, right_pct: int) -> bytes:
    """Datagram for a mode and a pair of speed levels (percent)."""
    return bytes((int(mode), LEFT_BYTES[level_index(left_pct)], RIGHT_BYTES[level_index(right_pct)]))


#: The stop datagram ``7B 50 10``.
STOP = encode(Mode.STOP, 6, 6)
#: How many times every way out of a run sends :data:`STOP` (a lost datagram must not leave the robot driving).
STOP_BURST = 10


def _clamped_index(value: float) -> int:
    top = len(SPEED_LEVELS_PCT) - 1
    if math.isnan(value):
        return 0
    if value >= top:
        return top
    return max(0, math.trunc(value + _INDEX_EPSILON))


def wheel_indices(linear: float, angular: float) -> tuple[int, int]:
    """Speed-level indices (left, right) for a non-zero linear velocity.

    The original rule with its three bugs fixed: the ±0.001 offsets are gone (so straight driving
    is symmetric and nothing divides by ~0 near z = 0.999), the turn is clamped to [−1, 1], and an
    index past the table clamps to 56 % instead of falling back to 6 % (which reversed fast arcs).
    """
    turn = min(1.0, max(-1.0, angular))
    scale = SPEED_RANGE_PCT * abs(linear) / SPEED_STEP_PCT
    inner, outer = 1.0 - turn, 1.0 + turn
    left = inner / outer * scale if outer > 0.0 else math.inf
    right = outer / inner * scale if inner > 0.0 else math.inf
    return _clamped_index(left), _clamped_index(right)


def velocities_to_datagram(linear: float, angular: float) -> bytes:
    """Datagram for a twist: ``linear`` (x) and ``angular`` (z), both in the unit range [−1, 1].

    ``|linear| < tol``: ``|angular| < tol`` stops, ``angular ≥ tol`` rotates left (CCW),
    ``angular ≤ −tol`` rotates right (CW), both at 6 %/6 %. Otherwise forward (x > 0) or backward
    (x < 0) with the wheel levels of :func:`wheel_indices`.
    """
    if not (math.isfinite(linear) and math.isfinite(angular)):
        return STOP
    if abs(linear) < VELOCITY_TOLERANCE:
        if abs(angular) < VELOCITY_TOLERANCE:
            return STOP
        return encode(Mode.ROTATE_LEFT if angular > 0 else Mode.ROTATE_RIGHT, 6, 6)
    left, right = wheel_indices(linear, angular)
    mode = Mode.FORWARD if linear > 0 else Mode.BACKWARD
    return bytes((int(mode), LEFT_BYTES[left], RIGHT_BYTES[right]))


def decode_datagram(datagram: bytes) -> Decoded:
    """Mode and wheel levels of a datagram; :class:`MalformedDatagramError` if it is not one."""
    if len(datagram) != DATAGRAM_LENGTH:
        raise MalformedDatagramError(
            f"a Rollo datagram is {DATAGRAM_LENGTH} bytes, got {len(datagram)}: {datagram.hex(' ')!r}"
        )
    mode_byte, left_byte, right_byte = datagram
    try:
        mode = Mode(mode_byte)
    except ValueError:
        raise MalformedDatagramError(f"unknown mode byte 0x{mode_byte:02X} in {datagram.hex(' ')}") from None
    if left_byte not in _LEFT_PCT_BY_BYTE:
        raise MalformedDatagramError(f"unknown left-wheel byte 0x{left_byte:02X} in {datagram.hex(' ')}")
    if right_byte not in _RIGHT_PCT_BY_BYTE:
        raise MalformedDatagramError(f"unknown right-wheel byte 0x{right_byte:02X} in {datagram.hex(' ')}")
    return Decoded(mode, _LEFT_PCT_BY_BYTE[left_byte], _RIGHT_PCT_BY_BYTE[right_byte])


def describe(decoded: Decoded) -> str:
    """What a datagram commands, in words: ``forward 19/19 %``, ``rotate_left 12/12 %``, and
    ``stop`` (its level bytes mean nothing)."""
    if decoded.mode is Mode.STOP:
        return "stop"
    return f"{decoded.mode.name.lower()} {decoded.left_pct}/{decoded.right_pct} %"


def hex_string(datagram: bytes) -> str:
    """``7C 55 11`` style rendering used in logs and recordings."""
    return datagram.hex(" ").upper()

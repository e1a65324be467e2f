"""The 3-byte datagram: the original's table and decoding rule, with its bugs fixed."""

from __future__ import annotations

import pytest

from rollo.errors import MalformedDatagramError
from rollo.robot.protocol import (
    LEFT_BYTES,
    RIGHT_BYTES,
    SPEED_LEVELS_PCT,
    STOP,
    Decoded,
    Mode,
    decode_datagram,
    encode,
    velocities_to_datagram,
)

# (linear, angular) → bytes the original also produced (worked by hand from its rule with the
# ±0.001 offsets: none of these rows is touched by a fix).
UNCHANGED_ROWS = [
    ((0.0, 0.0), "7B 50 10"),  # stop
    ((0.0, 0.5), "7E 50 10"),  # rotate left (CCW)
    ((0.0, 1.0), "7E 50 10"),
    ((0.0, -0.5), "7F 50 10"),  # rotate right (CW)
    ((0.0, -1.0), "7F 50 10"),
    ((0.1, 0.0), "7C 50 10"),  # 0.83 → 6 %
    ((0.2, 0.1), "7C 55 25"),  # 1.36 / 2.04 → 12 / 19 %
    ((0.3, 0.0), "7C 56 25"),  # three w from rest: 2.5 → 19 % (right 19 % is 0x25)
    ((0.4, 0.3), "7C 55 1C"),  # key u: 1.79 / 6.20 → 12 / 44 %
    ((0.4, -0.3), "7C 60 11"),  # key o: 6.20 / 1.79 → 44 / 12 %
    ((0.5, 0.2), "7C 56 1C"),  # 2.78 / 6.25 → 19 / 44 %
    ((0.1, 0.5), "7C 50 25"),  # 0.28 / 2.5 → 6 / 19 %
    ((0.9, 0.0), "7C 61 1D"),  # 7.5 → 50 %
    ((1.0, 0.0), "7C 62 24"),  # 8.33 → 56 %
    ((-0.3, 0.0), "7D 56 25"),  # backward
    ((-0.4, 0.3), "7D 55 1C"),  # key m
]

# Rows the fixes change: (twist, fixed bytes, what the original sent).
FIXED_ROWS = [
    ((0.6, 0.0), "7C 5F 1B", "7C 59 1B"),  # straight is symmetric: 38/38, not 31/38
    ((0.0, 0.005), "7B 50 10", "7F 50 10"),  # tiny positive turn is no turn, not a right rotation
    ((1.0, 0.5), "7C 56 24", "7C 56 10"),  # right index 25 clamps to 56 %, not back to 6 %
    ((1.0, 1.0), "7C 50 24", "7C 50 10"),  # full turn: 6/56 %, not straight at 6/6
    ((0.5, 0.999), "7C 50 24", "(division by ~0)"),
    ((2.0, 0.0), "7C 62 24", "7C 50 10"),  # beyond full scale clamps
    ((0.5, 1.5), "7C 50 24", "(out of range)"),  # turn clamps to 1
]


@pytest.mark.parametrize(("twist", "expected"), UNCHANGED_ROWS)
def test_unchanged_rows(twist: tuple[float, float], expected: str) -> None:
    assert velocities_to_datagram(*twist) == bytes.fromhex(expected)


@pytest.mark.parametrize(("twist", "expected", "original"), FIXED_ROWS)
def test_fixed_rows(twist: tuple[float, float], expected: str, original: str) -> None:
    assert velocities_to_datagram(*twist) == bytes.fromhex(expected)
    assert velocities_to_datagram(*twist).hex(" ").upper() != original


def test_tolerance_band_is_stop_or_rotation() -> None:
    assert velocities_to_datagram(0.009, 0.0) == STOP
    assert velocities_to_datagram(-0.009, 0.3) == bytes.fromhex("7E 50 10")
    assert velocities_to_datagram(0.0, -0.01) == bytes.fromhex("7F 50 10")
    assert velocities_to_datagram(0.0, 0.01) == bytes.fromhex("7E 50 10")
    assert velocities_to_datagram(float("nan"), 0.0) == STOP


def test_straight_driving_is_symmetric_at_every_level() -> None:
    for tenths in range(1, 11):
        datagram = velocities_to_datagram(tenths / 10, 0.0)
        decoded = decode_datagram(datagram)
        assert decoded.left_pct == decoded.right_pct, tenths


def test_mirror_turns_mirror_wheels() -> None:
    for x in (0.2, 0.4, 0.7, 1.0):
        for z in (0.1, 0.3, 0.6, 0.9):
            left = decode_datagram(velocities_to_datagram(x, z))
            right = decode_datagram(velocities_to_datagram(x, -z))
            assert (left.left_pct, left.right_pct) == (right.right_pct, right.left_pct)


def test_stop_bytes() -> None:
    assert STOP == b"\x7b\x50\x10"


def test_every_level_round_trips() -> None:
    assert len(SPEED_LEVELS_PCT) == len(LEFT_BYTES) == len(RIGHT_BYTES) == 9
    for mode in Mode:
        for left in SPEED_LEVELS_PCT:
            for right in SPEED_LEVELS_PCT:
                assert decode_datagram(encode(mode, left, right)) == Decoded(mode, left, right)


def test_right_19_percent_is_0x25() -> None:
    assert encode(Mode.FORWARD, 19, 19) == bytes.fromhex("7C 56 25")
    with pytest.raises(MalformedDatagramError, match="right-wheel byte 0x12"):
        decode_datagram(bytes.fromhex("7C 56 12"))


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"", "3 bytes, got 0"),
        (b"\x7b\x50", "3 bytes, got 2"),
        (b"\x7b\x50\x10\x00", "3 bytes, got 4"),
        (b"\x7a\x50\x10", "unknown mode byte 0x7A"),
        (b"\x7c\x51\x10", "unknown left-wheel byte 0x51"),
        (b"\x7c\x50\x00", "unknown right-wheel byte 0x00"),
    ],
)
def test_malformed_datagrams_are_rejected(data: bytes, message: str) -> None:
    with pytest.raises(MalformedDatagramError, match=message):
        decode_datagram(data)


def test_unknown_level_is_rejected() -> None:
    with pytest.raises(MalformedDatagramError, match="13 % is not a Rollo speed level"):
        encode(Mode.FORWARD, 13, 12)


def test_a_datagram_in_words() -> None:
    from rollo.robot.protocol import describe

    assert describe(decode_datagram(bytes.fromhex("7C 56 25"))) == "forward 19/19 %"
    assert describe(decode_datagram(bytes.fromhex("7B 50 10"))) == "stop"  # issue 26: not "stop 6/6 %"

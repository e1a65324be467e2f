"""The rollo drive command format."""

from __future__ import annotations

import pytest

from rollo.robot.command import CommandError, Twist, parse_command


@pytest.mark.parametrize(
    ("data", "twist"),
    [
        (b"0.3 0", Twist(0.3, 0.0)),
        (b"0.4,-0.3\n", Twist(0.4, -0.3)),
        (b"  -1   1  ", Twist(-1.0, 1.0)),
        (b"stop", Twist(0.0, 0.0)),
        (b"STOP\n", Twist(0.0, 0.0)),
        (b'{"linear": 0.2, "angular": -0.1}', Twist(0.2, -0.1)),
        (b'{"angular": 0, "linear": 1}', Twist(1.0, 0.0)),
    ],
)
def test_accepts(data: bytes, twist: Twist) -> None:
    assert parse_command(data) == twist


@pytest.mark.parametrize(
    ("data", "reason"),
    [
        (b"", "empty command"),
        (b"0.3", 'expected "V W"'),
        (b"0.3 0 1", 'expected "V W"'),
        (b"fast left", "linear must be a number"),
        (b"nan 0", "linear must be finite"),
        (b"0 inf", "angular must be finite"),
        (b"1.5 0", "linear 1.5 is outside"),
        (b'{"linear": 0.2}', "JSON command must be"),
        (b'{"linear": true, "angular": 0}', "linear must be a number"),
        (b'{"linear": 0.2, "angular": 0', "bad JSON"),
        (b"\xff\xfe", "not UTF-8"),
        (b"1 " * 400, "longer than 512"),
    ],
)
def test_rejects_with_a_reason(data: bytes, reason: str) -> None:
    with pytest.raises(CommandError, match=reason):
        parse_command(data)

"""The key map: every key, the limits and snapping, the two fixed bugs, arrow sequences."""

from __future__ import annotations

import pytest

from rollo.io.terminal import split_keys
from rollo.robot.keymap import DOWN, LEFT, RIGHT, UP, KeyState, key_name, press, ramp_down
from rollo.robot.protocol import velocities_to_datagram

# key → (speed, turn) published after pressing it from speed 0.5, turn 0.2 (tenths 5, 2)
FROM_MID = {
    "q": (0.6, 0.3),
    "e": (0.6, 0.1),
    "w": (0.6, 0.2),
    "s": (0.4, 0.2),
    "a": (0.5, 0.3),
    "d": (0.5, 0.1),
    "z": (0.4, 0.3),
    "c": (0.4, 0.1),
    "x": (0.5, 0.0),
    "f": (1.0, 0.0),
    "F": (-0.5, 0.0),
    "u": (0.4, 0.3),
    "i": (0.4, 0.0),
    "o": (0.4, -0.3),
    "j": (0.0, 1.0),
    "k": (0.0, 0.0),
    "l": (0.0, -1.0),
    "m": (-0.4, 0.3),
    ",": (-0.4, 0.0),
    ".": (-0.4, -0.3),
    "*": (0.0, 0.0),
    "?": (0.0, 0.0),
    " ": (0.0, 0.0),
    UP: (0.6, 0.2),
    DOWN: (0.4, 0.2),
    LEFT: (0.5, 0.3),
    RIGHT: (0.5, 0.1),
    "\x1bOA": (0.6, 0.2),  # application cursor mode
    "\x1b[1;5C": (0.0, 0.0),  # ctrl-right: an unknown key, so stop
}


@pytest.mark.parametrize(("key", "expected"), FROM_MID.items(), ids=[repr(k) for k in FROM_MID])
def test_every_key(key: str, expected: tuple[float, float]) -> None:
    state = press(KeyState(5, 2), key)
    assert (state.speed, state.turn) == expected


def test_speed_clamps_to_one() -> None:
    state = KeyState()
    for _ in range(15):
        state = press(state, "w")
    assert state.speed == 1.0
    for _ in range(25):
        state = press(state, "s")
    assert state.speed == -1.0
    assert press(press(KeyState(), "f"), "f").speed == 1.0


def test_turn_snaps_past_thresholds() -> None:
    state = KeyState()
    turns = []
    for _ in range(7):
        state = press(state, "a")
        turns.append(state.turn)
    assert turns == [0.1, 0.2, 0.3, 0.4, 0.5, 1.0, 1.0]
    state = KeyState()
    turns = []
    for _ in range(8):
        state = press(state, "d")
        turns.append(state.turn)
    assert turns == [-0.1, -0.2, -0.3, -0.4, -0.5, -0.6, -1.0, -1.0]


def test_stop_after_a_full_turn_really_stops() -> None:
    # The original left the turn at +0.5/−0.6 and the robot kept rotating.
    for full in ("j", "l"):
        for stop in ("k", "*", "?"):
            state = press(press(KeyState(), full), stop)
            assert (state.speed, state.turn) == (0.0, 0.0)
            assert velocities_to_datagram(state.speed, state.turn) == bytes.fromhex("7B 50 10")


def test_tenth_steps_do_not_accumulate_error() -> None:
    # The original: a, a, a, d, d, d gave 2.8e-17 and read as a right rotation.
    state = KeyState()
    for key in "aaaddd":
        state = press(state, key)
    assert state.turn == 0.0
    assert velocities_to_datagram(state.speed, state.turn) == bytes.fromhex("7B 50 10")
    for key in "wwwsss":
        state = press(state, key)
    assert state.speed == 0.0


def test_three_w_from_rest_is_19_percent() -> None:
    state = KeyState()
    datagrams = []
    for key in "www":
        state = press(state, key)
        datagrams.append(velocities_to_datagram(state.speed, state.turn).hex(" ").upper())
    assert datagrams == ["7C 50 10", "7C 55 11", "7C 56 25"]


def test_ramp_down() -> None:
    state = KeyState(3, -2)
    seen = []
    while not state.stopped:
        state = ramp_down(state)
        seen.append((state.speed_tenths, state.turn_tenths))
    assert seen == [(2, -1), (1, 0), (0, 0)]


@pytest.mark.parametrize(
    ("buffer", "keys", "rest"),
    [
        ("www", ["w", "w", "w"], ""),
        ("w\x1b[Aa", ["w", UP, "a"], ""),
        ("\x1b[A\x1b[B\x1b[C\x1b[D", [UP, DOWN, RIGHT, LEFT], ""),
        ("a\x1b", ["a"], "\x1b"),
        ("a\x1b[", ["a"], "\x1b["),
        ("\x1b[1;5", [], "\x1b[1;5"),
        ("\x1b[1;5Cw", ["\x1b[1;5C", "w"], ""),
        ("\x1bx", ["\x1b", "x"], ""),
    ],
)
def test_split_keys(buffer: str, keys: list[str], rest: str) -> None:
    assert split_keys(buffer) == (keys, rest)


def test_key_names() -> None:
    assert [key_name(k) for k in ["w", UP, "\x1bOB", " ", "\x03", "\x1b[1;5C"]] == [
        "w",
        "up",
        "down",
        "space",
        "ctrl-c",
        "\\x1b[1;5C",
    ]


def test_a_message_goes_above_teleop_s_status_line_not_onto_it(monkeypatch: pytest.MonkeyPatch) -> None:
    """Issue 26: "…rrdmocap: stream lost" — a report while the status line is drawn clears it,
    takes a line of its own (the terminal is raw: CR LF) and draws the status again under it."""
    import io
    import sys

    from rollo.run.teleop import StatusLine

    class Screen(io.StringIO):
        def isatty(self) -> bool:
            return True

    screen, errors = Screen(), Screen()
    told: list[str] = []
    monkeypatch.setattr(sys, "stderr", errors)
    status = StatusLine(screen)
    status.draw("speed +0.1 | rec t.rrd")
    status.said(told.append)("mocap: stream lost")
    assert screen.getvalue() == "\r\x1b[2Kspeed +0.1 | rec t.rrd\r\x1b[2Kmocap: stream lost\r\nspeed +0.1 | rec t.rrd"
    assert told == []
    monkeypatch.setattr(sys, "stderr", io.StringIO())  # stderr to a log: the line goes there, as it was
    status.said(told.append)("mocap: stream back")
    assert told == ["mocap: stream back"]

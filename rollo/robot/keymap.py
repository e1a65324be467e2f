"""The keyboard state machine of the original control node (pure), with its two bugs fixed.

State is kept in integer tenths, so 0.1 steps never accumulate float error (the original's
a, a, a, d, d, d gave 2.8e−17 and read as a right rotation). The published turn snaps to ±1
past +0.5 / −0.6 as the original did, but "stop" and every unknown key give exactly (0, 0)
whatever came before (the original left the turn at +0.5/−0.6 after a full turn, and the robot
kept rotating).

Keys: q/e speed +0.1 and turn ±0.1; w/s speed ±0.1; a/d turn ±0.1; z/c speed −0.1 and turn
±0.1; x turn 0; f/F speed ±1 and turn 0; u/i/o speed 0.4, turn +0.3/0/−0.3; j/k/l speed 0,
turn +1/0/−1; m/,/. speed −0.4, turn +0.3/0/−0.3; ↑/↓ as w/s, ←/→ as a/d; anything else stops.
Speed clamps to ±1.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from enum import StrEnum

#: Whole range of speed and turn, in tenths.
LIMIT_TENTHS = 10
#: The published turn snaps to +1 above +0.5 and to −1 below −0.6 (the original's thresholds).
SNAP_POSITIVE_TENTHS = 5
SNAP_NEGATIVE_TENTHS = -6

UP, DOWN, RIGHT, LEFT = "\x1b[A", "\x1b[B", "\x1b[C", "\x1b[D"
QUIT = "\x03"  # Ctrl-C read as a byte (raw terminals)

KEY_HELP = (
    "w/s speed ±0.1  a/d turn ±0.1  q/e z/c both  x turn 0  f/F speed ±1  "
    "u i o / j k l / m , . presets  arrows = w s a d  other key: stop  Ctrl-C: quit"
)


class Action(StrEnum):
    ADD = "add"  # add (speed, turn) tenths
    SET = "set"  # set (speed, turn) tenths
    SET_TURN = "set-turn"  # set turn only
    ADD_SPEED_ZERO_TURN = "add-speed-zero-turn"
    STOP = "stop"


# key → (action, speed tenths, turn tenths)
BINDINGS: dict[str, tuple[Action, int, int]] = {
    "q": (Action.ADD, 1, 1),
    "e": (Action.ADD, 1, -1),
    "w": (Action.ADD, 1, 0),
    "s": (Action.ADD, -1, 0),
    "a": (Action.ADD, 0, 1),
    "d": (Action.ADD, 0, -1),
    "z": (Action.ADD, -1, 1),
    "c": (Action.ADD, -1, -1),
    "x": (Action.SET_TURN, 0, 0),
    "f": (Action.ADD_SPEED_ZERO_TURN, 10, 0),
    "F": (Action.ADD_SPEED_ZERO_TURN, -10, 0),
    "u": (Action.SET, 4, 3),
    "i": (Action.SET, 4, 0),
    "o": (Action.SET, 4, -3),
    "j": (Action.SET, 0, 10),
    "k": (Action.SET, 0, 0),
    "l": (Action.SET, 0, -10),
    "m": (Action.SET, -4, 3),
    ",": (Action.SET, -4, 0),
    ".": (Action.SET, -4, -3),
}
ARROWS = {UP: "w", DOWN: "s", RIGHT: "d", LEFT: "a"}
#: Escape sequences read as arrows: CSI (ESC [) and SS3 (ESC O, application cursor mode).
_ARROW_SEQUENCES = {**ARROWS, **{"\x1bO" + k[-1]: v for k, v in ARROWS.items()}}


def _clamp(tenths: int) -> int:
    return max(-LIMIT_TENTHS, min(LIMIT_TENTHS, tenths))


@dataclass(frozen=True, slots=True)
class KeyState:
    """Speed and turn in tenths; :attr:`speed` and :attr:`turn` are what gets published."""

    speed_tenths: int = 0
    turn_tenths: int = 0

    @property
    def speed(self) -> float:
        return self.speed_tenths / 10

    @property
    def turn(self) -> float:
        if self.turn_tenths > SNAP_POSITIVE_TENTHS:
            return 1.0
        if self.turn_tenths < SNAP_NEGATIVE_TENTHS:
            return -1.0
        return self.turn_tenths / 10

    @property
    def stopped(self) -> bool:
        return self.speed_tenths == 0 and self.turn_tenths == 0


def press(state: KeyState, key: str) -> KeyState:
    """The state after one key (a character, or an arrow's escape sequence)."""
    key = _ARROW_SEQUENCES.get(key, key)
    binding = BINDINGS.get(key)
    if binding is None:
        return KeyState()
    action, speed, turn = binding
    if action is Action.ADD:
        return KeyState(_clamp(state.speed_tenths + speed), _clamp(state.turn_tenths + turn))
    if action is Action.SET:
        return KeyState(speed, turn)
    if action is Action.SET_TURN:
        return replace(state, turn_tenths=turn)
    if action is Action.ADD_SPEED_ZERO_TURN:
        return KeyState(_clamp(state.speed_tenths + speed), 0)
    return KeyState()


def ramp_down(state: KeyState) -> KeyState:
    """One step (0.1) of speed and turn toward zero: the dead-man ramp."""

    def toward_zero(tenths: int) -> int:
        return tenths - 1 if tenths > 0 else tenths + 1 if tenths < 0 else 0

    return KeyState(toward_zero(state.speed_tenths), toward_zero(state.turn_tenths))


def key_name(key: str) -> str:
    """Printable name of a key for logs and recordings."""
    names = {UP: "up", DOWN: "down", RIGHT: "right", LEFT: "left", QUIT: "ctrl-c", " ": "space"}
    names.update({"\x1bO" + k[-1]: v for k, v in names.items() if k.startswith("\x1b[")})
    if key in names:
        return names[key]
    if len(key) == 1 and key.isprintable():
        return key
    return repr(key)[1:-1]

"""Raw keyboard input from a terminal: no Enter, no echo, restored on every way out.

The terminal is put in cbreak mode (no canonical line editing, no echo, no XON/XOFF flow control)
with signals kept, so Ctrl-C still arrives as SIGINT; a ``\\x03`` byte (a terminal without ISIG)
also quits, and Ctrl-S is a key (stop), not a stop of the terminal's output.
"""

from __future__ import annotations

import codecs
import contextlib
import os
import termios
from types import TracebackType
from typing import Any

from rollo.errors import RolloError

#: A lone ESC with nothing after it for this long is the Escape key, not an arrow's start (s).
ESCAPE_WAIT_S = 0.05


def split_keys(buffer: str) -> tuple[list[str], str]:
    """Keys in what the terminal sent, and an unfinished escape sequence left for later.

    Arrows arrive as three bytes (``ESC [ A``); they are one key, not three "unknown key" stops.
    Any other escape sequence (``ESC [ 1 ; 5 C``, a lone ESC) counts as one unknown key.
    """
    keys: list[str] = []
    i = 0
    while i < len(buffer):
        char = buffer[i]
        if char != "\x1b":
            keys.append(char)
            i += 1
            continue
        rest = buffer[i:]
        if len(rest) == 1 or (len(rest) == 2 and rest[1] in "[O"):
            return keys, rest
        if rest[1] not in "[O":
            keys.append("\x1b")
            i += 1
            continue
        # CSI/SS3: parameters and intermediates, then one final byte in @..~
        j = 2
        while j < len(rest) and not ("@" <= rest[j] <= "~"):
            j += 1
        if j >= len(rest):
            return keys, rest
        keys.append(rest[: j + 1])
        i += j + 1
    return keys, ""


class TerminalError(RolloError):
    """No terminal to read keys from."""


class KeyReader:
    """Keys from a terminal file descriptor in cbreak mode (a context manager)."""

    def __init__(self, fd: int) -> None:
        if not os.isatty(fd):
            raise TerminalError("needs a terminal on stdin to read keys (run it in a terminal, not from a pipe)")
        self.fd = fd
        self._saved: list[Any] | None = None
        self._decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        self._pending = ""

    def __enter__(self) -> KeyReader:
        self._saved = termios.tcgetattr(self.fd)
        mode = termios.tcgetattr(self.fd)
        mode[3] &= ~(termios.ICANON | termios.ECHO)  # lflag
        # no XON/XOFF: Ctrl-S would stop the terminal's output (and a program that writes to it)
        # instead of reaching teleop, where it is a key like any other: stop
        mode[0] &= ~termios.IXON  # iflag
        mode[6][termios.VMIN] = 1
        mode[6][termios.VTIME] = 0
        termios.tcsetattr(self.fd, termios.TCSANOW, mode)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.restore()

    def restore(self) -> None:
        """Put the terminal back as it was; a terminal that is gone is ignored."""
        if self._saved is not None:
            with contextlib.suppress(termios.error, OSError):
                termios.tcsetattr(self.fd, termios.TCSANOW, self._saved)  # DRAIN waits on a stopped terminal
            self._saved = None

    @property
    def has_pending(self) -> bool:
        """An unfinished escape sequence waits for more bytes."""
        return bool(self._pending)

    def read(self) -> list[str] | None:
        """Keys now readable (call when the fd is readable); None when the terminal is gone."""
        try:
            data = os.read(self.fd, 256)
        except OSError:
            return None
        if not data:
            return None
        keys, self._pending = split_keys(self._pending + self._decoder.decode(data))
        return keys

    def flush_pending(self) -> list[str]:
        """Give up waiting for the rest of an escape sequence: it is one unknown key."""
        pending, self._pending = self._pending, ""
        return [pending] if pending else []

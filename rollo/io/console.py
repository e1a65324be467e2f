"""Output that never holds the caller: what a driving command prints goes out from a thread of
its own.

A terminal whose output is stopped (Ctrl-S, a ``tcflow``), a pipe nobody reads, a hung ssh
session: a write to any of them blocks until the reader takes it. A driving command prints from
the thread that runs the driver's tick and watchdog, so one blocked write would keep the robot on
its last command. :class:`Console` is a text stream whose ``write`` only queues the text (at most
:data:`CAPACITY_BYTES`; the oldest lines are dropped beyond it, and said so once output moves
again) for a daemon thread that does the blocking write. :func:`install` puts one in place of
``sys.stdout`` and ``sys.stderr`` for the rest of the process, and :func:`drain` gives what is
queued a bounded time to get out at exit: a terminal that never takes it cannot keep the
process alive.

Offline commands (replay, check, eval…) keep Python's streams: their output is their result, and
a pipe that is slow to read must slow them down, not lose lines.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import sys
import threading
import time
from collections import deque

#: Text queued at most per stream; beyond it the oldest lines are dropped (bytes, roughly).
CAPACITY_BYTES = 256 * 1024
#: How long the process's end waits for queued output to get out (s).
EXIT_DRAIN_S = 1.0


class Console(io.TextIOBase):
    """A text stream on a file descriptor that queues what is written; a thread writes it."""

    def __init__(self, fd: int, name: str, capacity_bytes: int = CAPACITY_BYTES) -> None:
        super().__init__()
        self._fd = fd
        self._name = name
        self._capacity = capacity_bytes
        self._pending: deque[str] = deque()
        self._pending_chars = 0
        self._lock = threading.Lock()  # held for deque bookkeeping only, never across a write
        self._wake = threading.Event()
        self._idle = threading.Event()
        self._idle.set()
        self.dropped = 0  # pieces of text dropped because the reader did not take them
        self._untold = 0  # dropped since the last notice
        self._broken = False  # the reader is gone (EPIPE, EBADF…): everything is discarded
        self._isatty = os.isatty(fd)
        self._thread = threading.Thread(target=self._run, name=f"rollo-{name}", daemon=True)
        self._thread.start()

    # --- the text stream ------------------------------------------------------------------

    @property
    def encoding(self) -> str:  # type: ignore[override]
        return "utf-8"

    @property
    def errors(self) -> str:  # type: ignore[override]
        return "replace"

    @property
    def name(self) -> str:
        return self._name

    def writable(self) -> bool:
        return True

    def isatty(self) -> bool:
        return self._isatty

    def fileno(self) -> int:
        return self._fd

    def write(self, text: str | bytes) -> int:
        """Queue ``text`` (click hands bytes to a stream it takes for binary); never waits for
        the reader."""
        if isinstance(text, bytes | bytearray):
            text = bytes(text).decode("utf-8", "replace")
        if not text or self._broken:
            return len(text)
        with self._lock:
            self._pending.append(text)
            self._pending_chars += len(text)
            while self._pending_chars > self._capacity and len(self._pending) > 1:
                self._pending_chars -= len(self._pending.popleft())
                self.dropped += 1
                self._untold += 1
            self._idle.clear()
        self._wake.set()
        return len(text)

    def flush(self) -> None:
        """Nothing to do: the thread writes as soon as it can (see :meth:`drain`)."""

    # --- the writer -----------------------------------------------------------------------

    def _take(self) -> str | None:
        with self._lock:
            if not self._pending:
                self._idle.set()
                return None
            text = "".join(self._pending)
            self._pending.clear()
            self._pending_chars = 0
            untold, self._untold = self._untold, 0
        if untold:
            text = f"[rollo: {untold} lines of output dropped: the {self._name} did not take them]\n" + text
        return text

    def _run(self) -> None:
        while True:
            self._wake.wait()
            self._wake.clear()
            while (text := self._take()) is not None:
                try:
                    self._write_all(text.encode("utf-8", "replace"))
                except Exception:  # the writer must outlive anything: there is nowhere to tell it
                    self._broken = True

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view and not self._broken:
            try:
                view = view[os.write(self._fd, view) :]
            except InterruptedError:
                continue
            except BlockingIOError:
                time.sleep(0.01)  # a descriptor someone else made non-blocking
            except OSError as exc:
                if exc.errno not in (errno.EPIPE, errno.EBADF, errno.EIO, errno.ENXIO):
                    raise
                self._broken = True  # the terminal hung up, the pipe's reader left
                with self._lock:
                    self._pending.clear()
                    self._pending_chars = 0

    def drain(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for everything queued to be written; True when it was."""
        return self._broken or self._idle.wait(timeout_s)


_installed: list[Console] = []


def install() -> None:
    """Put a :class:`Console` in place of ``sys.stdout`` and ``sys.stderr`` (the process's fds 1
    and 2) for the rest of the process; a second call does nothing."""
    if _installed:
        return
    streams = []
    for attribute, fd, name in (("stdout", 1, "standard output"), ("stderr", 2, "standard error")):
        current = getattr(sys, attribute)
        try:
            if current is None or current.fileno() != fd:
                continue  # redirected in this process (a test's capture): left as it is
        except (OSError, ValueError, io.UnsupportedOperation):
            continue
        with contextlib.suppress(OSError, ValueError):
            current.flush()
        console = Console(fd, name)
        setattr(sys, attribute, console)
        streams.append(console)
    _installed.extend(streams)


def installed() -> bool:
    return bool(_installed)


def drain(timeout_s: float = EXIT_DRAIN_S) -> bool:
    """Give the installed consoles up to ``timeout_s`` in all to write what they hold."""
    deadline = time.monotonic() + timeout_s
    return all(console.drain(max(0.0, deadline - time.monotonic())) for console in _installed)


__all__ = ["Console", "drain", "install", "installed"]

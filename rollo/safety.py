"""Every way out of a command that drives the robot sends the stop datagram.

:class:`SignalGuard` turns SIGINT, SIGTERM and SIGHUP into :class:`~rollo.errors.Interrupted`
for the duration of a ``with`` block, so one ``finally`` handles them all. Inside
:meth:`SignalGuard.critical` (send a datagram, then record it) a signal is held back until the
section ends, so the recording never misses a datagram that went out. :func:`stop_robot` sends
the stop burst.
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType, TracebackType

from rollo.errors import Interrupted
from rollo.protocol import STOP

STOP_BURST = 10
_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")


class SignalGuard:
    """Raise :class:`Interrupted` on SIGINT, SIGTERM and SIGHUP inside the ``with`` block."""

    def __init__(self) -> None:
        self._previous: dict[signal.Signals, object] = {}
        self._depth = 0
        self._pending: str | None = None
        self.received: str | None = None

    def _handler(self, signum: int, _frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        self.received = self.received or name
        if self._depth:
            self._pending = self._pending or name
            return
        raise Interrupted(name)

    def __enter__(self) -> SignalGuard:
        for name in _SIGNALS:
            sig = getattr(signal, name, None)
            if sig is not None:
                self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        for sig, old in self._previous.items():
            signal.signal(sig, old)  # type: ignore[arg-type]
        self._previous.clear()

    @contextmanager
    def shield(self) -> Iterator[None]:
        """Hold signals back and drop them: for cleanup that must finish (the stop burst)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
            self._pending = None

    @contextmanager
    def critical(self) -> Iterator[None]:
        """Hold signals back while the block runs; raise the held one at its end."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if not self._depth and self._pending is not None:
            name, self._pending = self._pending, None
            raise Interrupted(name)


def stop_robot(send: Callable[[bytes], None], repeats: int = STOP_BURST) -> int:
    """Send the stop datagram ``repeats`` times; return how many went out."""
    sent = 0
    for _ in range(repeats):
        try:
            send(STOP)
        except OSError:
            continue
        sent += 1
    return sent

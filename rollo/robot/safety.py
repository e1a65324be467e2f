"""Every way out of a command that drives the robot sends the stop datagram.

:class:`SignalGuard` turns SIGINT, SIGTERM and SIGHUP into :class:`~rollo.errors.Interrupted`
for the duration of a ``with`` block, so one ``finally`` handles them all. Inside
:meth:`SignalGuard.critical` (send a datagram, then record it) a signal is held back until the
section ends, so the recording never misses a datagram that went out. :func:`stop_robot` sends
the stop burst.

A signal is latched as well as raised: Python runs a handler between any two bytecodes, also
inside a weakref callback or a ``__del__``, where the exception is printed as "ignored" and
dropped. :func:`install_process_handlers` (the ``rollo`` entry point) keeps the first signal
of the process; a guard entered later takes it over, and every :meth:`SignalGuard.critical`
section raises once a signal has come, so a swallowed one still ends the run at the next tick.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType, TracebackType

from rollo.errors import Interrupted
from rollo.robot.protocol import STOP, STOP_BURST

_SIGNALS = ("SIGINT", "SIGTERM", "SIGHUP")

#: The signals the process got before a guard took them over (see install_process_handlers).
_early_signals: list[str] = []


def _early_handler(signum: int, _frame: FrameType | None) -> None:
    name = signal.Signals(signum).name
    _early_signals.append(name)
    raise Interrupted(name)


def _unraisable(hook: Callable[[sys.UnraisableHookArgs], object]) -> Callable[[sys.UnraisableHookArgs], None]:
    def quiet(unraisable: sys.UnraisableHookArgs) -> None:
        # a signal raised where Python drops exceptions: it is latched, the run ends at its next tick
        if not isinstance(unraisable.exc_value, Interrupted):
            hook(unraisable)

    return quiet


def install_process_handlers() -> None:
    """SIGINT, SIGTERM and SIGHUP raise :class:`Interrupted` in every phase, and are latched."""
    for name in _SIGNALS:
        sig = getattr(signal, name, None)
        if sig is not None:
            signal.signal(sig, _early_handler)
    sys.unraisablehook = _unraisable(sys.unraisablehook)


def raise_if_signalled() -> None:
    """Raise :class:`Interrupted` if the process got a signal that was swallowed on its way."""
    if _early_signals:
        raise Interrupted(_early_signals[0])


def _take_early_signal() -> str | None:
    name = _early_signals[0] if _early_signals else None
    _early_signals.clear()
    return name


class SignalGuard:
    """Raise :class:`Interrupted` on SIGINT, SIGTERM and SIGHUP inside the ``with`` block."""

    def __init__(self) -> None:
        self._previous: dict[signal.Signals, object] = {}
        self._depth = 0
        self.received: str | None = None

    def _handler(self, signum: int, _frame: FrameType | None) -> None:
        name = signal.Signals(signum).name
        self.received = self.received or name
        if not self._depth:
            raise Interrupted(name)

    def __enter__(self) -> SignalGuard:
        self.received = self.received or _take_early_signal()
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
        """Hold signals back: for cleanup that must finish (the stop burst)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1

    @contextmanager
    def critical(self) -> Iterator[None]:
        """Hold signals back while the block runs; at its end raise if a signal has come (held
        back, or raised elsewhere and swallowed)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if not self._depth and self.received is not None:
            raise Interrupted(self.received)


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

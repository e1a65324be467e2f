"""Work handed to a thread of its own, in order, without waiting: what a live loop must not do
itself (write a recording, feed a viewer) while it keeps the robot's tick.

:meth:`Background.submit` only appends to a bounded queue (a ``deque``: no lock is taken that the
worker could hold for long); the worker runs the calls one by one. A queue that is full drops the
call and counts it (:attr:`Background.dropped`): the loop is never held, whatever the worker
waits on. The first error a call raises is kept (:meth:`Background.take_error`); later calls
still run.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

#: Calls queued at most (a live run makes a few hundred a second).
DEFAULT_CAPACITY = 200_000
#: How long the worker sleeps when there is nothing to do (s): a wake-up costs nothing then, and
#: submit need not signal it (an Event's lock would be one more thing a loop could wait on).
_IDLE_POLL_S = 0.02


class Background:
    """An in-order worker thread behind a bounded, lock-free queue."""

    def __init__(self, name: str, capacity: int = DEFAULT_CAPACITY) -> None:
        self._queue: deque[tuple[Callable[..., Any], tuple[Any, ...], dict[str, Any]]] = deque()
        self._capacity = capacity
        self._stopping = False
        self._busy = False
        self.dropped = 0
        self.done = 0
        self._error: BaseException | None = None
        self._error_taken = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def thread(self) -> threading.Thread:
        return self._thread

    def submit(self, call: Callable[..., Any], *args: Any, **kwargs: Any) -> bool:
        """Queue ``call(*args, **kwargs)``; False when the queue is full (or stopped) and the call
        is dropped."""
        if self._stopping or len(self._queue) >= self._capacity:
            self.dropped += 1
            return False
        self._queue.append((call, args, kwargs))
        return True

    def _run(self) -> None:
        while True:
            try:
                call, args, kwargs = self._queue.popleft()
            except IndexError:
                if self._stopping:
                    return
                time.sleep(_IDLE_POLL_S)
                continue
            self._busy = True
            try:
                call(*args, **kwargs)
            except BaseException as exc:  # kept for the owner: this thread has no one to tell
                if self._error is None:
                    self._error = exc
            finally:
                self._busy = False
                self.done += 1

    def idle(self) -> bool:
        return not self._queue and not self._busy

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait until everything queued has run, at most ``timeout_s``; True when it has."""
        deadline = time.monotonic() + timeout_s
        while not self.idle():
            if time.monotonic() >= deadline or not self._thread.is_alive():
                return self.idle()
            time.sleep(0.002)
        return True

    @property
    def pending(self) -> int:
        return len(self._queue)

    def take_error(self) -> BaseException | None:
        """The first error a call raised, the first time it is asked for; later None."""
        if self._error is None or self._error_taken:
            return None
        self._error_taken = True
        return self._error

    def stop(self, timeout_s: float) -> bool:
        """Take no more calls; run what is queued (at most ``timeout_s``); True when the worker
        ended. A worker stuck in a call is left behind (a daemon: it cannot hold the exit)."""
        self._stopping = True
        self._thread.join(timeout=timeout_s)
        return not self._thread.is_alive()


__all__ = ["Background"]

"""A pool of local worker processes (spawned), started when a command starts, so that they are
ready when its work comes; under :func:`~rollo.process.switch.one_process` the work runs here."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from functools import partial
from typing import TypeVar

from rollo.io.files import remove_open_partials
from rollo.process.allocator import keep_freed_memory
from rollo.process.imports import without_unused_packages
from rollo.process.lifetime import die_with_parent
from rollo.process.switch import one_process

T = TypeVar("T")
R = TypeVar("R")


def in_order(results: Iterable[R], total: int, progress: Callable[[int, int], None] | None) -> list[R]:
    """The results as they come (in the items' order), ``progress(done, total)`` told after each."""
    gathered: list[R] = []
    for done, result in enumerate(results, start=1):
        gathered.append(result)
        if progress is not None:
            progress(done, total)
    return gathered


@contextmanager
def _interrupts_left_to_this_process() -> Iterator[None]:
    """Processes started inside ignore SIGINT (an ignored signal stays ignored across ``exec``):
    a Ctrl-C, which the terminal sends to every process of the command, is this process's to
    handle (it stops the pool), instead of each worker printing its own traceback. A SIGINT that
    comes meanwhile waits, blocked, for the handler's return."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _start_worker(initializer: Callable[[], object] | None, parent_pid: int) -> None:
    """A spawned worker's start: it dies with the command (:func:`rollo.process.lifetime.die_with_parent`:
    a SIGKILL of the command leaves no worker holding its outputs), the allocator and the imports
    as in the command (:mod:`rollo.process.allocator`, :mod:`rollo.process.imports`), then the
    pool's own initializer."""
    die_with_parent(parent_pid)
    signal.signal(signal.SIGTERM, _stopped)
    keep_freed_memory()
    without_unused_packages()
    if initializer is not None:
        initializer()


def _stopped(_signum: int, _frame: object) -> None:
    """A worker stopped by its command (an interruption, an error): the outputs it was writing
    are removed, and it ends at once (its task's result is no one's)."""
    remove_open_partials()
    os._exit(128 + signal.SIGTERM)


#: How long a worker stopped at once has to remove its partial outputs before it is killed (s).
STOP_GRACE_S = 0.5


def _ready() -> None:
    """A task that makes the pool start a worker (it starts one per task while none is idle)."""


class WorkerPool:
    """``workers`` local processes (spawned), started at once, each running ``initializer`` (the
    filter's kernels: :func:`rollo.filter.batch.warm_up`) as it starts; ``with_this_process``: this
    process is one more worker (``--jobs N``: this one and N − 1 started, so that on N cores no
    core starts a process it then waits on). Opened before a command reads its inputs, the workers
    start while it reads and are ready when the work comes, instead of each paying its start
    (about 1 s) then."""

    def __init__(
        self, workers: int, initializer: Callable[[], object] | None = None, *, with_this_process: bool = False
    ) -> None:
        self.with_this_process = with_this_process
        self._executor: ProcessPoolExecutor | None = None
        self._initializer = initializer
        if one_process():
            return
        # spawn, not fork: the parent may hold threads (Rerun's) that a forked child must not inherit
        context = multiprocessing.get_context("spawn")
        self._executor = ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=partial(_start_worker, initializer, os.getpid())
        )
        with _interrupts_left_to_this_process():
            for _ in range(workers):
                self._executor.submit(_ready)  # each submit starts a worker, here and now

    def map(
        self, work: Callable[[T], R], items: Sequence[T], progress: Callable[[int, int], None] | None = None
    ) -> list[R]:
        """``work`` of every item, in the items' order: on the workers, and the last item here
        while they work when this process is a worker too."""
        if self._executor is None:
            return in_order((work(item) for item in self._prepared(items)), len(items), progress)
        local = self.with_this_process and len(items) > 1
        futures = [self._executor.submit(work, item) for item in (items[:-1] if local else items)]
        last = [work(items[-1])] if local else []
        results = in_order((future.result() for future in futures), len(items), progress)
        if local and progress is not None:
            progress(len(items), len(items))
        return results + last

    def start(self, work: Callable[[T], R], items: Sequence[T]) -> list[Future[R]]:
        """``work`` of every item on the workers, started; each future holds its result."""
        if self._executor is None:
            return [_done(work, item) for item in self._prepared(items)]
        return [self._executor.submit(work, item) for item in items]

    def close(self, *, now: bool = False) -> None:
        """Stop the workers: after their running tasks, or ``now`` (an interruption, an error:
        the command must end within a second, and leave no worker behind)."""
        if self._executor is None:
            return
        # the executor has no public way to stop a running task (Python 3.14 adds one)
        running = list((getattr(self._executor, "_processes", None) or {}).values()) if now else []
        for process in running:
            process.terminate()  # SIGTERM: it removes what it was writing and ends (_stopped)
        deadline = time.monotonic() + STOP_GRACE_S
        for process in running:
            process.join(timeout=max(0.0, deadline - time.monotonic()))
            if process.exitcode is None:
                process.kill()
        self._executor.shutdown(wait=not now, cancel_futures=True)
        for process in running:
            process.join(timeout=1.0)  # reaped: none is left behind

    def _prepared(self, items: Sequence[T]) -> Sequence[T]:
        """The items, once this process has done what each worker does as it starts."""
        initializer, self._initializer = self._initializer, None
        if initializer is not None:
            initializer()
        return items

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, error: type[BaseException] | None, *_: object) -> None:
        self.close(now=error is not None)


def _done(work: Callable[[T], R], item: T) -> Future[R]:
    """``work(item)``, done here, as a future."""
    future: Future[R] = Future()
    try:
        future.set_result(work(item))
    except Exception as exc:
        future.set_exception(exc)
    return future


__all__ = ["STOP_GRACE_S", "WorkerPool", "in_order"]

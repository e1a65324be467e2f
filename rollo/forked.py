"""Work done in a forked child, its answer pickled back through a pipe (POSIX).

Two uses. The recording reader (:func:`rollo.record.reader.contained`): Rerun's native reader can
abort the process on a corrupt file, so it runs where that ends only the child. And a replay's
filter (:class:`Worker`): numba loads in a child forked before the command imports Rerun, so the
two loads (0.3 s each) run on two cores, and the command itself never holds numba's 110 MB.

The answer, or the error the child raised, streams back: the parent never holds the pickle and
the value at once. A child's exceptions come back as themselves when they survive a pickle, else
as the nearest class of theirs that does, made from their message.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import faulthandler
import fcntl
import io
import os
import pickle
import select
import signal
import time
from collections.abc import Callable, Iterator
from typing import Any, Generic, NoReturn, TypeVar

T = TypeVar("T")


class NoAnswerError(Exception):
    """The child did not answer before the deadline; it has been killed."""


class EndedError(Exception):
    """The child ended without an answer; ``signal_name`` is the signal that ended it, if one did."""

    def __init__(self, signal_name: str | None) -> None:
        super().__init__(f"ended by {signal_name}" if signal_name else "ended without an answer")
        self.signal_name = signal_name


def sendable(error: Exception) -> Exception:
    """``error`` if it comes back from a pickle, else the nearest of its classes that does, made
    from its message (an error with an ``__init__`` of its own may not)."""
    for kind in type(error).__mro__:
        if not issubclass(kind, Exception):
            break
        candidate = error if kind is type(error) else kind(str(error))
        try:
            pickle.loads(pickle.dumps(candidate))
        except Exception:
            continue
        return candidate
    return RuntimeError(str(error))


def _as_raised(error: Exception) -> Exception:
    return error


#: The pipes' size (B): an answer of 15 MB crosses a 64 KiB pipe (Linux's default) in 240 turns
#: of the two processes, 0.03 s; a 1 MiB one in 15.
PIPE_BYTES = 1 << 20


def pipe() -> tuple[int, int]:
    """``os.pipe()``, made :data:`PIPE_BYTES` large where the system lets it."""
    receive, send = os.pipe()
    with contextlib.suppress(OSError, AttributeError):  # a smaller pipe-max-size, not Linux
        fcntl.fcntl(send, fcntl.F_SETPIPE_SZ, PIPE_BYTES)
    return receive, send


class _Incoming(io.RawIOBase):
    """The parent's end of the pipe, each read bounded by the deadline (None: unbounded)."""

    def __init__(self, fd: int, deadline: float | None) -> None:
        super().__init__()
        self._fd, self._deadline = fd, deadline

    def readable(self) -> bool:
        return True

    def close(self) -> None:
        if not self.closed:
            os.close(self._fd)
        super().close()

    def readinto(self, buffer: Any) -> int:
        if self._deadline is not None:
            ready, _, _ = select.select([self._fd], [], [], max(0.0, self._deadline - time.monotonic()))
            if not ready:
                raise NoAnswerError
        data = os.read(self._fd, len(buffer))
        buffer[: len(data)] = data
        return len(data)


class Child(Generic[T]):
    """A forked child working on one answer. :meth:`answer` waits for it; :meth:`stop` kills and
    reaps it (a no-op once it has answered): call it on every way out."""

    def __init__(self, work: Callable[[], T], failed: Callable[[Exception], Exception] = _as_raised) -> None:
        """Fork; the child runs ``work()`` and sends what it returns, or ``failed(exception)``
        of what it raised (a :class:`BaseException` such as an interrupt ends it unanswered).
        Its standard error goes to /dev/null: native code's own messages are not rollo's."""
        receive, send = pipe()
        self.pid: int | None = None
        self._receive: int | None = receive
        # the ending signals wait, blocked, across the fork: one that came between the fork and a
        # ``try`` would run the parent's code in the child (its cleanup, its exit), or leave the
        # child running unseen; the child takes them once inside its ``try``, this process once
        # the child is in ``self``
        _reap_answered(wait=False)
        held = signal.pthread_sigmask(signal.SIG_BLOCK, _ENDING)
        parent_pid = os.getpid()
        try:
            pid = os.fork()
            if pid == 0:
                _answer_and_exit(receive, send, work, failed, held, parent_pid)
            self.pid = pid
        finally:
            os.close(send)
            try:
                signal.pthread_sigmask(signal.SIG_SETMASK, held)
            except BaseException:
                self.stop()  # a signal held back across the fork: the child goes with this process
                raise

    def answer(self, timeout_s: float | None = None) -> T:
        """The child's answer, raised if it is an error, once it has come whole (the child is
        reaped later, see :func:`_reap_later`); :class:`NoAnswerError` after ``timeout_s``
        (None: no limit), :class:`EndedError` if it died before answering whole."""
        assert self._receive is not None and self.pid is not None, "answered already"
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        answered: tuple[bool, Any] | None = None
        try:
            with io.BufferedReader(_Incoming(self._receive, deadline), 1 << 20) as incoming:
                self._receive = None  # the reader closes it
                try:
                    answered = pickle.load(incoming)
                except NoAnswerError:
                    raise
                except Exception:
                    pass  # a cut pickle: the child died mid-answer, its exit status says how
        except BaseException:
            self.stop()
            raise
        pid, self.pid = self.pid, None
        if answered is None:  # how it ended says why there is no answer
            _, status = os.waitpid(pid, 0)
            raise EndedError(signal.Signals(os.WTERMSIG(status)).name if os.WIFSIGNALED(status) else None)
        _reap_later(pid)
        ok, value = answered
        if not ok:
            raise value
        return value  # type: ignore[no-any-return]

    def stop(self) -> None:
        """Kill and reap the child if it has not answered; close the pipe."""
        if self._receive is not None:
            os.close(self._receive)
            self._receive = None
        if self.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self.pid = None


#: Children that answered and may not have ended yet: reaped at the next fork, or at exit.
_answered: set[int] = set()


def _reap_later(pid: int) -> None:
    """A child that answered whole ends on its own, but its end takes a while (5 ms for a reader
    of an hour's recording: its memory torn down); it is not waited for here."""
    _answered.add(pid)
    _reap_answered(wait=False)


def _reap_answered(wait: bool) -> None:
    for pid in list(_answered):
        try:
            ended, _ = os.waitpid(pid, 0 if wait else os.WNOHANG)
        except ChildProcessError:  # reaped by someone else (a test's own waitpid)
            ended = pid
        if ended:
            _answered.discard(pid)


atexit.register(_reap_answered, True)

#: The signals that end a rollo command (rollo.safety's): held back across a fork.
_ENDING = {signal.SIGINT, signal.SIGTERM, signal.SIGHUP}


_PR_SET_PDEATHSIG = 1


def die_with_parent(parent_pid: int | None = None) -> None:
    """This process gets SIGKILL when its parent dies, however the parent dies (SIGKILL too): a
    worker must not outlive the command, holding its stdout and stderr (a pipe that a CI step
    reads to its end would wait forever). Linux only (elsewhere nothing happens); ``parent_pid``
    (the parent's, as it knew it) ends this process at once if the parent is gone already."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    ppid = os.getppid()
    if ppid == 1 or (parent_pid is not None and ppid != parent_pid):
        os._exit(1)  # the parent went before the death signal was set


@contextlib.contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait (blocked) until the block ends, then arrive: for cleanup
    that must finish whole (a partial output removed, a bag folder put in place)."""
    held = signal.pthread_sigmask(signal.SIG_BLOCK, _ENDING)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, held)


def _answer_and_exit(
    receive: int,
    send: int,
    work: Callable[[], object],
    failed: Callable[[Exception], Exception],
    held: set[int | signal.Signals],
    parent_pid: int,
) -> NoReturn:
    status = 0
    try:
        die_with_parent(parent_pid)
        os.close(receive)
        faulthandler.disable()  # an abort here is an answer for the parent, not a crash to report
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)  # a signal now ends this child, here
        try:
            outcome: tuple[bool, object] = (True, work())
        except Exception as exc:
            outcome = (False, sendable(failed(exc)))
        with os.fdopen(send, "wb") as out:
            pickle.dump(outcome, out, protocol=pickle.HIGHEST_PROTOCOL)
    except BaseException:
        status = 1
    finally:
        os._exit(status)  # never the parent's cleanup: its atexit handlers, its files' buffers


class Worker:
    """A forked process that runs ``prepare()`` now and one call later (:meth:`run`): what it
    prepares (numba's kernels) loads while this process does other work (imports Rerun, reads
    the input). A context manager: leaving it stops the worker if it is still running. A worker
    whose parent dies ends when its preparation does (its job's pipe is closed)."""

    def __init__(self, prepare: Callable[[], object]) -> None:
        jobs_in, jobs_out = pipe()

        def work() -> object:
            os.close(jobs_out)
            prepare()
            with os.fdopen(jobs_in, "rb") as jobs:
                call, args = pickle.load(jobs)
            return call(*args)

        self._jobs: int | None = jobs_out
        try:
            self._child: Child[object] = Child(work)
        except BaseException:
            os.close(jobs_out)
            raise
        finally:
            os.close(jobs_in)

    def run(self, call: Callable[..., T], *args: object, meanwhile: Callable[[], object] | None = None) -> T:
        """``call(*args)`` in the worker (a module-level function: it is sent by name), its result
        or its error; once. ``meanwhile()`` runs here while the worker works (an error it raises
        leaves the worker to :meth:`close`)."""
        assert self._jobs is not None, "a worker runs one call"
        jobs, self._jobs = self._jobs, None
        try:
            with os.fdopen(jobs, "wb") as out:
                pickle.dump((call, args), out, protocol=pickle.HIGHEST_PROTOCOL)
        except BrokenPipeError:
            pass  # the worker died before its job: its answer says how
        if meanwhile is not None:
            meanwhile()
        result: T = self._child.answer()  # type: ignore[assignment]  # what call gave, in the worker
        return result

    def close(self) -> None:
        if self._jobs is not None:
            os.close(self._jobs)
            self._jobs = None
        self._child.stop()

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


__all__ = ["Child", "EndedError", "NoAnswerError", "Worker", "die_with_parent", "sendable", "signals_held"]

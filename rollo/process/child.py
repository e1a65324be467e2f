"""Work done in a forked child, its answer pickled back through a pipe (POSIX).

Two uses. The recording reader (:func:`rollo.record.reader.contained`): Rerun's native reader can
abort the process on a corrupt file, so it runs where that ends only the child. And a prepared
worker (:class:`Worker`): numba loads in a child forked before the command imports Rerun, so the
two loads (0.3 s each) run on two cores, and the command itself never holds numba's 110 MB.

The answer, or the error the child raised, streams back: the parent never holds the pickle and
the value at once. A child's exceptions come back as themselves when they survive a pickle, else
as the nearest class of theirs that does, made from their message; either way with the child's
own traceback as their cause (:class:`ChildTraceback`, shown under ``ROLLO_DEBUG=1``). What the
child writes on its standard error reaches this process's once it has answered (see
:class:`Child`). Under :func:`~rollo.process.switch.one_process` the work runs here instead.
"""

from __future__ import annotations

import atexit
import contextlib
import faulthandler
import fcntl
import io
import os
import pickle
import select
import signal
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from typing import IO, Any, Generic, NoReturn, TypeVar

from rollo.process.lifetime import ENDING, die_with_parent
from rollo.process.switch import one_process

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


class ChildTraceback(Exception):  # noqa: N818  (a cause shown with its error, not an error)
    """Where in the child an error came from: the cause of the error raised here."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return f"the child's traceback:\n{self.text}"


def _with_child_traceback(error: BaseException, text: str | None) -> BaseException:
    if text and error.__cause__ is None:
        error.__cause__ = ChildTraceback(text)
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
    reaps it (a no-op once it has answered): call it on every way out.

    The child's standard error goes to a file of its own, copied to this process's standard
    error once the child has answered (or raised): its warnings reach the user, unmixed with this
    process's lines. A child that died without an answer (a native abort on a corrupt file) is
    told by :class:`EndedError`; what it wrote then is copied only under ``ROLLO_DEBUG=1``."""

    def __init__(self, work: Callable[[], T], failed: Callable[[Exception], Exception] = _as_raised) -> None:
        """Fork; the child runs ``work()`` and sends what it returns, or ``failed(exception)``
        of what it raised (a :class:`BaseException` such as an interrupt ends it unanswered).
        Under :func:`~rollo.process.switch.one_process`, ``work()`` runs here and now."""
        self.pid: int | None = None
        self._receive: int | None = None
        self._stderr: IO[bytes] | None = None
        self._here: tuple[bool, Any] | None = None
        if one_process():
            try:
                self._here = (True, work())
            except Exception as exc:
                self._here = (False, failed(exc))
            return
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115  (closed by answer or stop)
        receive, send = pipe()
        self._receive = receive
        # the ending signals wait, blocked, across the fork: one that came between the fork and a
        # ``try`` would run the parent's code in the child (its cleanup, its exit), or leave the
        # child running unseen; the child takes them once inside its ``try``, this process once
        # the child is in ``self``
        _reap_answered(wait=False)
        held = signal.pthread_sigmask(signal.SIG_BLOCK, ENDING)
        parent_pid = os.getpid()
        try:
            pid = os.fork()
            if pid == 0:
                _answer_and_exit(receive, send, self._stderr.fileno(), work, failed, held, parent_pid)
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
        if self._here is not None:
            (ok, value), self._here = self._here, None
            if not ok:
                raise value
            return value  # type: ignore[no-any-return]
        assert self._receive is not None and self.pid is not None, "answered already"
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        answered: tuple[bool, Any, str | None] | None = None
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
            self._pass_on_stderr(shown=bool(os.environ.get("ROLLO_DEBUG")))
            raise EndedError(signal.Signals(os.WTERMSIG(status)).name if os.WIFSIGNALED(status) else None)
        _reap_later(pid)
        self._pass_on_stderr(shown=True)
        ok, value, child_traceback = answered
        if not ok:
            raise _with_child_traceback(value, child_traceback)
        return value  # type: ignore[no-any-return]

    def _pass_on_stderr(self, shown: bool) -> None:
        written, self._stderr = self._stderr, None
        if written is None:
            return
        with written:
            written.seek(0)
            text = written.read()
        if shown and text:
            with contextlib.suppress(OSError, ValueError):
                sys.stderr.flush()
                sys.stderr.buffer.write(text)
                sys.stderr.flush()

    def stop(self) -> None:
        """Kill and reap the child if it has not answered; close the pipe."""
        self._here = None
        if self._receive is not None:
            os.close(self._receive)
            self._receive = None
        if self.pid is not None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, signal.SIGKILL)
            os.waitpid(self.pid, 0)
            self.pid = None
        if self._stderr is not None:
            self._stderr.close()
            self._stderr = None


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


def _answer_and_exit(
    receive: int,
    send: int,
    stderr: int,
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
        os.dup2(stderr, 2)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)  # a signal now ends this child, here
        try:
            outcome: tuple[bool, object, str | None] = (True, work(), None)
        except Exception as exc:
            outcome = (False, sendable(failed(exc)), "".join(traceback.format_exception(exc)))
        with os.fdopen(send, "wb") as out:
            pickle.dump(outcome, out, protocol=pickle.HIGHEST_PROTOCOL)
    except BaseException:
        status = 1
    finally:
        with contextlib.suppress(OSError, ValueError):
            sys.stderr.flush()
        os._exit(status)  # never the parent's cleanup: its atexit handlers, its files' buffers


class Worker:
    """A forked process that runs ``prepare()`` now and one call later (:meth:`start`, then
    :meth:`result`): what it prepares (numba's kernels) loads while this process does other work
    (imports Rerun, reads the input), and what this process does between the two calls runs
    beside the call. A context manager: leaving it stops the worker if it is still running. A
    worker whose parent dies ends when its preparation does (its job's pipe is closed). Under
    :func:`~rollo.process.switch.one_process`, ``prepare()`` and the call run here, at
    :meth:`result`."""

    def __init__(self, prepare: Callable[[], object]) -> None:
        self._prepare = prepare
        self._job: tuple[Callable[..., object], tuple[object, ...]] | None = None
        self._jobs: int | None = None
        self._child: Child[object] | None = None
        if one_process():
            return
        jobs_in, jobs_out = pipe()

        def work() -> object:
            os.close(jobs_out)
            prepare()
            with os.fdopen(jobs_in, "rb") as jobs:
                call, args = pickle.load(jobs)
            return call(*args)

        self._jobs = jobs_out
        try:
            self._child = Child(work)
        except BaseException:
            os.close(jobs_out)
            self._jobs = None
            raise
        finally:
            os.close(jobs_in)

    def start(self, call: Callable[..., object], *args: object) -> None:
        """Hand the worker ``call(*args)`` (a module-level function: it is sent by name); once."""
        assert self._job is None, "a worker runs one call"
        self._job = (call, args)
        if self._jobs is None:
            return
        jobs, self._jobs = self._jobs, None
        try:
            with os.fdopen(jobs, "wb") as out:
                pickle.dump((call, args), out, protocol=pickle.HIGHEST_PROTOCOL)
        except BrokenPipeError:
            pass  # the worker died before its job: its answer says how

    def result(self) -> Any:
        """What the call returned, or its error, raised (the child's traceback as its cause)."""
        assert self._job is not None, "start a call first"
        if self._child is None:
            self._prepare()
            call, args = self._job
            return call(*args)
        return self._child.answer()

    def run(self, call: Callable[..., T], *args: object) -> T:
        """:meth:`start` and :meth:`result` at once."""
        self.start(call, *args)
        result: T = self.result()
        return result

    def close(self) -> None:
        if self._jobs is not None:
            os.close(self._jobs)
            self._jobs = None
        if self._child is not None:
            self._child.stop()

    def __enter__(self) -> Worker:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


__all__ = ["PIPE_BYTES", "Child", "ChildTraceback", "EndedError", "NoAnswerError", "Worker", "pipe", "sendable"]

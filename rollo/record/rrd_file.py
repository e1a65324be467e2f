"""Where a recording's bytes go: a temporary file beside the target, renamed into place at the end.

Rerun's own file sink, on a full disk, logs an error from its writer thread, makes every later
flush hang and leaves a file its reader cannot open. So the sink writes into a pipe instead, and
:class:`RrdFile` moves the pipe's bytes to the file itself (``splice``: from the pipe to the file
in the kernel, never through Python's memory; read and write where splice is not supported):

- a write error is kept and reported (:meth:`RrdFile.take_error`) instead of stalling Rerun: the
  pipe is drained whatever happens, so flushing and closing the stream never hang;
- the file is then cut back to its last whole message (the framing of rerun-sdk 0.41's RRF2
  encoding: a 12-byte stream header, then messages of a 16-byte header — kind and length, u64
  little-endian — and their payload; the stream footer comes last, when the sink closes), so what
  is kept of a failed recording reads back;
- the recording (and its blueprint, ``NAME.rbl``) is written to a hidden partial file beside
  the target (:func:`rollo.io.files.partial_path`) and renamed over it only when the stream is
  closed whole (:meth:`RrdFile.commit`), so an older recording of that name survives every run
  that fails before it records anything (:meth:`RrdFile.discard`), and every run whose writes
  failed: an older recording stays as it was, and the new one's whole messages are kept beside
  it as ``NAME.incomplete.rrd``.
"""

from __future__ import annotations

import contextlib
import errno
import os
import threading
import traceback
from pathlib import Path

import rerun.blueprint as rrb

from rollo.io.files import blueprint_path, closed_partial, keep_beside, opened_partial, partial_path
from rollo.process import PIPE_BYTES, pipe, signals_held

STREAM_MAGIC = b"RRF2"
STREAM_HEADER_BYTES = 12
MESSAGE_HEADER_BYTES = 16
#: How long closing waits for the pump to write the last bytes (s).
_JOIN_TIMEOUT_S = 10.0
#: How long discarding waits for it: nothing it writes is kept, so it is not waited for.
_DISCARD_JOIN_S = 0.05


def whole_length(fd: int, size: int) -> int:
    """How many of the first ``size`` bytes of the file open as ``fd`` (readable) are whole
    pieces of an .rrd stream: the stream header, then whole messages. A file that does not start
    with the stream header is not cut (a format this code does not know)."""
    if size < STREAM_HEADER_BYTES:
        return 0
    if os.pread(fd, len(STREAM_MAGIC), 0) != STREAM_MAGIC:
        return size
    offset = STREAM_HEADER_BYTES
    while offset + MESSAGE_HEADER_BYTES <= size:
        header = os.pread(fd, MESSAGE_HEADER_BYTES, offset)
        end = offset + MESSAGE_HEADER_BYTES + int.from_bytes(header[8:16], "little")
        if len(header) < MESSAGE_HEADER_BYTES or end > size:
            break
        offset = end
    return offset


class RrdFile:
    """The pipe a Rerun file sink writes to, and the thread that writes it to disk."""

    def __init__(self, target: Path, blueprint: tuple[str, rrb.Blueprint] | None = None) -> None:
        """Open the partial file. ``blueprint`` (application id, blueprint) is written beside it
        now, through an RrdFile of its own (Rerun's blueprint file writer hangs on a full disk
        too), and put in place with the recording. OSError when it cannot be written; nothing is
        left behind then."""
        self.target = target
        self.temp = partial_path(target)
        self.written_bytes = 0
        self._error: OSError | None = None
        self._reported = False
        self._discarded = False
        self._blueprint = None if blueprint is None else _saved_blueprint(blueprint_path(target), *blueprint)
        try:
            # read and written: a failed write is cut back to the last whole message it reads
            opened_partial(self.temp)
            self._fd = os.open(self.temp, os.O_RDWR | os.O_CREAT | os.O_TRUNC, 0o644)
        except BaseException:
            closed_partial(self.temp)
            if self._blueprint is not None:
                self._blueprint.discard()
            raise
        # a large pipe: the sink writes on while the pump waits for the GIL (64 KiB, Linux's
        # default, held back Rerun's writer, and so the end of every long replay)
        self._read_fd, self._write_fd = pipe()
        self._thread = threading.Thread(target=self._pump, name="rollo-rrd-writer", daemon=True)
        self._thread.start()

    @property
    def sink_path(self) -> str:
        """The path to give ``rr.FileSink``: the pipe's write end."""
        return f"/proc/self/fd/{self._write_fd}"

    def _close_pipe(self) -> None:
        """Once the sink has closed its end: this one too, so the pump sees the stream's end."""
        if self._write_fd >= 0:
            os.close(self._write_fd)
            self._write_fd = -1

    def take_error(self) -> OSError | None:
        """The write error, the first time it is asked for after it happened; later None."""
        if self._error is None or self._reported:
            return None
        self._reported = True
        return self._error

    def _failed(self, error: OSError) -> None:
        """Keep the write error; cut the file back to its last whole message."""
        self._error = error
        with contextlib.suppress(OSError):
            # the file's own size: a write cut short wrote some of its bytes
            self.written_bytes = whole_length(self._fd, os.fstat(self._fd).st_size)
            os.ftruncate(self._fd, self.written_bytes)

    def _pump(self) -> None:
        move = _spliced
        drained = -1  # /dev/null, once the file is given up (an error, a discard)
        try:
            while True:
                giving_up = self._error is not None or self._discarded
                if giving_up and drained < 0:
                    drained = os.open(os.devnull, os.O_WRONLY)
                try:
                    count = move(self._read_fd, drained if giving_up else self._fd)
                except _NoSpliceError:
                    move = _copied
                    continue
                except OSError as exc:
                    if giving_up:
                        break  # the pipe itself failed: nothing more will come
                    self._failed(exc)
                    continue
                if not count:
                    break  # the sink closed the stream
                if not giving_up:
                    self.written_bytes += count
        finally:
            # the pump closes the ends it uses: closing them under it could reuse the numbers
            for fd in (self._read_fd, self._fd, drained):
                if fd >= 0:
                    with contextlib.suppress(OSError):
                        os.close(fd)

    def finish(self, timeout_s: float = _JOIN_TIMEOUT_S) -> None:
        """After the sink has closed: wait for the last bytes and the file's close."""
        self._close_pipe()
        self._thread.join(timeout=timeout_s)

    def replace_blueprint(self, application_id: str, blueprint: rrb.Blueprint) -> None:
        """Write ``blueprint`` instead of the one of the opening (OSError when it cannot be)."""
        if self._blueprint is not None:
            self._blueprint.discard()
            self._blueprint = None
        self._blueprint = _saved_blueprint(blueprint_path(self.target), application_id, blueprint)

    @property
    def error(self) -> OSError | None:
        """The write error, if one happened (told or not): what is kept is cut back to its last
        whole message."""
        return self._error

    def commit(self) -> Path:
        """Put the recording (and its blueprint) in place of the target, and return where it
        went: a recording whose writes failed does not replace an older one (it is kept beside
        it, see :func:`rollo.io.files.keep_beside`)."""
        self.finish()
        with signals_held():  # put in place whole, or not at all
            return self._put_in_place()

    def _put_in_place(self) -> Path:
        try:
            if self._error is not None and self.target.exists():
                if self._blueprint is not None:
                    self._blueprint.discard()
                    self._blueprint = None
                return keep_beside(self.temp, self.target)
            if self._blueprint is not None:
                self._blueprint.commit()
            os.replace(self.temp, self.target)
            return self.target
        finally:
            closed_partial(self.temp)

    def discard(self) -> None:
        """Nothing was recorded that matters: remove the temporary files, leave the target alone.
        Not waited for: a stream that is still open (one an exception's traceback holds) keeps
        its end of the pipe, and the pump drains it unwritten until that stream goes."""
        self._discarded = True
        self.finish(_DISCARD_JOIN_S)
        with signals_held():  # nothing of it left behind, whatever signal comes now
            self.temp.unlink(missing_ok=True)
            closed_partial(self.temp)
            if self._blueprint is not None:
                self._blueprint.discard()


class _NoSpliceError(Exception):
    """splice() cannot move these bytes (not Linux, or a file system without it)."""


def _spliced(source: int, target: int) -> int:
    """Up to :data:`PIPE_BYTES` from the pipe ``source`` to ``target``, in the kernel (what
    could not be written stays in the pipe); 0 at the pipe's end."""
    try:
        count = os.splice(source, target, PIPE_BYTES)
    except (AttributeError, OSError) as exc:
        if isinstance(exc, AttributeError) or exc.errno in (errno.EINVAL, errno.ENOSYS):
            raise _NoSpliceError from None
        raise
    return count


def _copied(source: int, target: int) -> int:
    """:func:`_spliced` through this process's memory."""
    data = os.read(source, PIPE_BYTES)
    view = memoryview(data)
    while view:
        written = os.write(target, view)
        if written == 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        view = view[written:]
    return len(data)


def _saved_blueprint(path: Path, application_id: str, blueprint: rrb.Blueprint) -> RrdFile:
    """A blueprint saved (whole, or an OSError) into its partial file, to be committed."""
    saved = RrdFile(path)
    try:
        blueprint.save(application_id, saved.sink_path)
    except BaseException as exc:
        # a signal that lands in save() after its stream opened the pipe: the stream lives in
        # the traceback's frames, so they are cleared to end it before the pipe is let go
        traceback.clear_frames(exc.__traceback__)
        saved.discard()
        raise
    saved.finish()
    error = saved.take_error()
    if error is not None:
        saved.discard()
        raise error
    return saved

"""The recording sink: one .rrd per run, its default blueprint embedded and a .rbl beside it.

:class:`RecordingSink` owns the file, the Rerun stream and the lock; what goes into it is logged
by the functions of :mod:`~rollo.record.live_log`, :mod:`~rollo.record.pose_log`,
:mod:`~rollo.record.filter_log` and :mod:`~rollo.record.summary_log`, each taking arrays (or
numbers) and the stream, and knowing only Rerun and the entity paths. The file sink writes as it
goes, so a run that stops early (Ctrl-C, an error) still leaves a readable recording once
:meth:`RecordingSink.close` has run.

A viewer is never a sink of the file's stream: Rerun feeds all the sinks of a stream from one
batcher, and a viewer that accepts the connection and never reads (or a frozen one) stops it
after about 150 MB, file and all, and makes the stream's flush and disconnect wait forever. A
live run's viewer is fed by a process of its own (:mod:`rollo.run.viewer_relay`), whose stream
is a :class:`RecordingSink` without a file (``path=None``).
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from rollo.errors import RecordingError
from rollo.io.files import blueprint_path
from rollo.record import paths
from rollo.record.columns import PiecewiseStream
from rollo.record.rrd_file import RrdFile

DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
#: How long closing a recording waits for its viewers (s); the file does not wait on them.
STREAM_FLUSH_TIMEOUT_S = 3.0


class RecordingSink:
    """Writes one recording. Thread-safe: the real-time simulator logs from its own thread."""

    def __init__(
        self,
        path: Path | None,
        application_id: str,
        blueprint: rrb.Blueprint | None,
        *,
        spawn_viewer: bool = False,
        connect_url: str | None = None,
        recording_id: str | None = None,
        footer: bool = True,
    ) -> None:
        """A recording to ``path`` (None: a viewer's stream only, ``spawn_viewer`` and
        ``connect_url`` its sinks; with a file they must not be given, see the module).
        ``footer``: the file ends with Rerun's footer, the list of its chunks that readers use to
        read only some entities. Rerun keeps each chunk's entry in memory until the file is closed
        (2 GB an hour of a live run), so a run that may last hours writes none: its file is whole
        without it, and read from its start."""
        if path is not None and (spawn_viewer or connect_url is not None):
            raise ValueError("a recording file's stream has no viewer sinks: feed the viewer from its own stream")
        self.path = path
        self.application_id = application_id
        self.blueprint_path = None if path is None else blueprint_path(path)
        self._lock = threading.Lock()
        self._closed = False
        self._file: RrdFile | None = None
        if path is not None:
            try:
                self._file = RrdFile(path, None if blueprint is None else (application_id, blueprint))
            except (OSError, RuntimeError) as exc:
                raise RecordingError(f"cannot write {str(path)!r}: {_reason(exc)}") from None
        self._rec: rr.RecordingStream = PiecewiseStream(application_id, recording_id=recording_id)
        try:
            sinks: list[rr.FileSink | rr.GrpcSink] = []
            if self._file is not None:
                sinks.append(rr.FileSink(self._file.sink_path, write_footer=footer))
            if spawn_viewer:
                rr.spawn(connect=False)
                sinks.append(rr.GrpcSink(DEFAULT_VIEWER_URL))
            if connect_url is not None:
                sinks.append(rr.GrpcSink(connect_url))
            self._rec.set_sinks(*sinks, default_blueprint=blueprint)
            self._rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        except BaseException:
            # a signal (or a failed spawn) half way: no one else can close what opened so far
            self._closed = True
            self._end_stream()
            if self._file is not None:
                self._file.discard()
            raise

    @property
    def recording_id(self) -> str:
        """The stream's recording id: a viewer's stream of the same run takes it too."""
        return str(self._rec.get_recording_id())

    @contextlib.contextmanager
    def writing(self) -> Iterator[rr.RecordingStream]:
        """The stream, under the lock, with the file's health: a failed write is raised once, at
        the first log call after it (later calls go on: their data is dropped, so cleanup code
        can still run)."""
        with self._lock:
            self._raise_write_error()
            yield self._rec

    @property
    def stream(self) -> rr.RecordingStream:
        """The stream without the lock: for offline runs that log from one thread."""
        return self._rec

    def _raise_write_error(self) -> None:
        error = None if self._file is None else self._file.take_error()
        if error is not None:
            raise RecordingError(f"cannot write {str(self.path)!r}: {_reason(error)}; {self._kept()}")

    def _kept(self) -> str:
        assert self._file is not None and self.path is not None
        recorded = f"the {self._file.written_bytes / 1024:.0f} KiB recorded before it"
        if self.path.exists():  # an older recording of that name: it stays until a new one is whole
            return f"{str(self.path)!r} is kept as it was, and {recorded} are kept beside it (NAME.incomplete.rrd)"
        return f"{recorded} are kept in {str(self.path)!r}"

    def close(
        self,
        last: Callable[[rr.RecordingStream], None] | None = None,
        final_blueprint: Callable[[], rrb.Blueprint | None] | None = None,
    ) -> Path | None:
        """Log ``last`` (what is drawn once the run is over), close the stream and put the
        recording in place of the target; safe to call twice. ``final_blueprint``, when it gives
        one, replaces the blueprint of the opening (if any), in the stream and in the .rbl beside
        (a replay opens its recording while it reads its input: its layout comes only here). A write
        error not raised yet is raised here, after what was written before it has been kept.
        Returns where the recording went (None: no file, or closed already)."""
        with self._lock:
            if self._closed:
                return None
            self._closed = True
            if last is not None:
                last(self._rec)
            blueprint = None if final_blueprint is None else final_blueprint()
            if blueprint is not None:
                self._rec.send_blueprint(blueprint, make_active=True, make_default=True)
        self._end_stream()
        if self._file is None:
            return None
        blueprint_error: OSError | None = None
        if blueprint is not None and self._file.error is None:
            try:
                self._file.replace_blueprint(self.application_id, blueprint)
            except OSError as exc:  # the recording is kept all the same (its stream has the blueprint)
                blueprint_error = exc
        try:
            kept = self._file.commit()
        except OSError as exc:
            raise RecordingError(f"cannot write {str(self.path)!r}: {_reason(exc)}") from None
        error = self._file.take_error()  # None when it was raised already, at a log call
        if error is not None or kept != self.path:
            where = (
                f"the recording is kept in {str(kept)!r}"
                if kept == self.path
                else f"{str(self.path)!r} is kept as it was; this run's whole messages are in {str(kept)!r}"
            )
            reason = _reason(error or self._file.error or OSError("a write failed"))
            raise RecordingError(f"cannot write {str(self.path)!r}: {reason}; {where}")
        if blueprint_error is not None:
            raise RecordingError(
                f"cannot write {str(self.blueprint_path)!r}: {_reason(blueprint_error)}; the recording is kept"
            )
        return kept

    def discard(self) -> None:
        """Close without keeping anything (the run failed before it recorded anything): an older
        file of that name stays as it was."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._end_stream()
        if self._file is not None:
            self._file.discard()

    def _end_stream(self) -> None:
        # the file's stream has no viewer sink (see the module): its flush and disconnect are the
        # file's, bounded by the pump; a viewer's stream is in a process that can be killed
        with contextlib.suppress(RuntimeError):
            self._rec.flush(timeout_sec=STREAM_FLUSH_TIMEOUT_S)
        self._rec.disconnect()


def _reason(exc: BaseException) -> str:
    return (exc.strerror if isinstance(exc, OSError) and exc.strerror else None) or str(exc)


__all__ = ["DEFAULT_VIEWER_URL", "RecordingSink"]

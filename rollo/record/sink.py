"""The recording sink: one .rrd per run, its default blueprint embedded and a .rbl beside it.

:class:`RecordingSink` owns the file, the Rerun stream and the lock; what goes into it is logged
by the functions of :mod:`~rollo.record.live_log`, :mod:`~rollo.record.pose_log`,
:mod:`~rollo.record.filter_log` and :mod:`~rollo.record.summary_log`, each taking arrays (or
numbers) and the stream, and knowing only Rerun and the entity paths. The file sink writes as it
goes, so a run that stops early (Ctrl-C, an error) still leaves a readable recording once
:meth:`RecordingSink.close` has run.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from rollo.errors import RecordingError
from rollo.files import blueprint_path
from rollo.record import paths
from rollo.record.rrd_file import RrdFile

DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
#: How long closing a recording waits for its viewers (s); the file does not wait on them.
STREAM_FLUSH_TIMEOUT_S = 3.0


class RecordingSink:
    """Writes one recording. Thread-safe: the real-time simulator logs from its own thread."""

    def __init__(
        self,
        path: Path,
        application_id: str,
        blueprint: rrb.Blueprint | None,
        *,
        spawn_viewer: bool = False,
        connect_url: str | None = None,
    ) -> None:
        self.path = path
        self.application_id = application_id
        self.blueprint_path = blueprint_path(path)
        self._has_blueprint = blueprint is not None
        self._blueprint_later: rrb.Blueprint | None = None  # set_blueprint's: written beside at close
        self._lock = threading.Lock()
        self._closed = False
        try:
            self._file = RrdFile(path, None if blueprint is None else (application_id, blueprint))
        except (OSError, RuntimeError) as exc:
            raise RecordingError(f"cannot write {str(path)!r}: {_reason(exc)}") from None
        self._rec = rr.RecordingStream(application_id)
        try:
            sinks: list[rr.FileSink | rr.GrpcSink] = [rr.FileSink(self._file.sink_path)]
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
            self._file.discard()
            raise

    def set_blueprint(self, blueprint: rrb.Blueprint) -> None:
        """The blueprint of a recording opened without one (a replay opens its recording while it
        reads its input, and frames its map on the filter's result): sent now as the default and
        active one, and written beside as ``NAME.rbl`` when the recording is closed."""
        with self._lock:
            self._rec.send_blueprint(blueprint, make_active=True, make_default=True)
            self._has_blueprint = True
            self._blueprint_later = blueprint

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
        error = self._file.take_error()
        if error is not None:
            raise RecordingError(f"cannot write {str(self.path)!r}: {_reason(error)}; {self._kept()}")

    def _kept(self) -> str:
        return f"the {self._file.written_bytes / 1024:.0f} KiB recorded before it are kept in {str(self.path)!r}"

    def close(
        self,
        last: Callable[[rr.RecordingStream], None] | None = None,
        final_blueprint: Callable[[], rrb.Blueprint | None] | None = None,
    ) -> None:
        """Log ``last`` (what is drawn once the run is over), close the stream and put the
        recording in place of the target; safe to call twice. ``final_blueprint``, when it gives
        one, replaces the blueprint of the opening, in the stream and in the .rbl beside. A write
        error not raised yet is raised here, after what was written before it has been put in
        place."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            if last is not None:
                last(self._rec)
            blueprint = None if final_blueprint is None or not self._has_blueprint else final_blueprint()
            if blueprint is not None:
                self._rec.send_blueprint(blueprint, make_active=True, make_default=True)
            else:
                blueprint = self._blueprint_later  # sent already: only its file is left to write
        blueprint_error: OSError | None = None
        if blueprint is not None:
            try:
                self._file.replace_blueprint(self.application_id, blueprint)
            except OSError as exc:  # the recording is kept all the same (its stream has the blueprint)
                blueprint_error = exc
        self._end_stream()
        try:
            self._file.commit()
        except OSError as exc:
            raise RecordingError(f"cannot write {str(self.path)!r}: {_reason(exc)}") from None
        with self._lock:
            self._raise_write_error()
        if blueprint_error is not None:
            raise RecordingError(
                f"cannot write {str(self.blueprint_path)!r}: {_reason(blueprint_error)}; the recording is kept"
            )

    def discard(self) -> None:
        """Close without keeping anything (the run failed before it recorded anything): an older
        file of that name stays as it was."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._end_stream()
        self._file.discard()

    def _end_stream(self) -> None:
        # a viewer that went away must not hold the run's end: the file sink never blocks
        with contextlib.suppress(RuntimeError):
            self._rec.flush(timeout_sec=STREAM_FLUSH_TIMEOUT_S)
        self._rec.disconnect()


def _reason(exc: BaseException) -> str:
    return (exc.strerror if isinstance(exc, OSError) and exc.strerror else None) or str(exc)


__all__ = ["DEFAULT_VIEWER_URL", "RecordingSink"]

"""A live run's viewer, fed from a process of its own: a viewer may lose data, never hold the run.

Rerun feeds every sink of a stream from one batcher: a viewer named with ``--connect`` that
accepts the connection and never reads (or a frozen one) stops the stream after about 150 MB,
file and all, and its flush and disconnect then wait forever, in native code that holds the
thread (no signal is handled in it). So the recording file has a stream of its own, and the
viewer another, in a child process (``python -m rollo.run.viewer_relay``):

- the run's recorder hands each of its calls (its name and arguments, pickled) to
  :class:`ViewerRelay`, which writes them to the child's stdin from a thread of its own, through
  a bounded queue (:class:`rollo.process.background.Background`): when the child falls behind, calls are
  dropped (counted), never waited for;
- the child replays them on a :class:`~rollo.run.recording.Recorder` whose sink has no file
  (the same code draws both), on a stream with the run's recording id, so the viewer shows the
  run as one recording;
- at the end the parent sends the final blueprint, gives the child :data:`EXIT_WAIT_S` to flush,
  then kills it. The child also dies with the parent (``PR_SET_PDEATHSIG``) and when its stdin
  ends.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import struct
import subprocess
import sys
from dataclasses import dataclass
from typing import Any, BinaryIO

import rerun.blueprint as rrb

from rollo.process import die_with_parent
from rollo.process.background import Background

#: How long a run's end waits for its viewer's process to flush and go (s); then it is killed.
EXIT_WAIT_S = 2.0
#: Calls queued for the viewer at most; more are dropped while it falls behind.
RELAY_CAPACITY = 20_000
_LENGTH = struct.Struct("<I")


@dataclass(frozen=True, slots=True)
class RelayStart:
    """What the child needs to open the viewer's stream."""

    application_id: str
    recording_id: str
    spawn: bool
    connect_url: str | None
    blueprint: rrb.Blueprint | None
    origin_s: float
    framing: tuple[float, float, float] | None


class ViewerRelay:
    """The parent's end: calls in, pickled to the child's stdin from a thread of its own."""

    def __init__(self, start: RelayStart) -> None:
        env = dict(os.environ)
        read_end, self._fd = os.pipe()
        try:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "rollo.run.viewer_relay", str(os.getpid())],
                stdin=read_end,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,  # a terminal's Ctrl-C is the run's to handle
                env=env,
            )
        except BaseException:
            os.close(self._fd)
            raise
        finally:
            os.close(read_end)
        self._writer = Background("rollo-viewer-relay", RELAY_CAPACITY)
        self._writer.submit(self._write, ("start", (start,), {}))

    @property
    def dropped(self) -> int:
        return self._writer.dropped

    def _write(self, call: tuple[str, tuple[Any, ...], dict[str, Any]]) -> None:
        """One call to the child, whole (a blocking write on this thread only); a child that is
        gone loses it."""
        payload = pickle.dumps(call, protocol=pickle.HIGHEST_PROTOCOL)
        data = memoryview(_LENGTH.pack(len(payload)) + payload)
        with contextlib.suppress(OSError):
            while data:
                data = data[os.write(self._fd, data) :]

    def call(self, name: str, args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
        """Hand the recorder's call ``name(*args, **kwargs)`` to the viewer; never waits."""
        self._writer.submit(self._write, (name, args, kwargs))

    def close(self, final_blueprint: rrb.Blueprint | None, wait_s: float = EXIT_WAIT_S) -> None:
        """The end: the final blueprint, then the child flushes and goes, or is killed after
        ``wait_s``. Never waits longer."""
        self._writer.submit(self._write, ("close", (final_blueprint,), {}))
        self._writer.stop(wait_s / 2)
        self._end(wait_s / 2)

    def kill(self) -> None:
        """The run failed before it recorded anything: the viewer's process goes at once."""
        self._writer.stop(0.0)
        self._end(0.0)

    def _end(self, wait_s: float) -> None:
        try:
            self.process.wait(timeout=wait_s)
        except subprocess.TimeoutExpired:
            self.process.kill()  # a write blocked on its pipe fails now, and the writer ends
            self.process.wait()
        # the pipe is closed only once the writer is gone: a number closed under it could be
        # reused by a file it would then write into
        if self._writer.stop(1.0) and self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


def _read_call(stream: BinaryIO) -> tuple[str, tuple[Any, ...], dict[str, Any]] | None:
    header = stream.read(_LENGTH.size)
    if len(header) < _LENGTH.size:
        return None
    (length,) = _LENGTH.unpack(header)
    data = stream.read(length)
    if len(data) < length:
        return None
    call: tuple[str, tuple[Any, ...], dict[str, Any]] = pickle.loads(data)
    return call


def main() -> None:
    """The child: a viewer's stream, fed the parent's recorder calls until the close or EOF."""
    die_with_parent(int(sys.argv[1]) if len(sys.argv) > 1 else None)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    from rollo.record.sink import RecordingSink
    from rollo.run.recording import Recorder

    stream = sys.stdin.buffer
    first = _read_call(stream)
    if first is None or first[0] != "start":
        return
    start: RelayStart = first[1][0]
    sink = RecordingSink(
        None,
        start.application_id,
        start.blueprint,
        spawn_viewer=start.spawn,
        connect_url=start.connect_url,
        recording_id=start.recording_id,
    )
    recorder = Recorder(sink, start.origin_s, start.framing)
    final: rrb.Blueprint | None = None
    while (call := _read_call(stream)) is not None:
        name, args, kwargs = call
        if name == "close":
            final = args[0]
            break
        with contextlib.suppress(Exception):  # a call the viewer cannot draw: the next one may
            getattr(recorder, name)(*args, **kwargs)
    with contextlib.suppress(Exception):
        recorder.close_viewer(final)


if __name__ == "__main__":
    main()
    os._exit(0)  # a viewer that never answers must not hold this process at Rerun's atexit

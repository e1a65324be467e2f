"""The pump from Rerun's file sink to the recording's file (:class:`rollo.record.rrd_file.RrdFile`):
the stream reaches the file whole, by splice and by plain copies alike; on a full disk the file is
cut back to its last whole message, and the pipe is drained so that Rerun never blocks."""

from __future__ import annotations

import errno
from pathlib import Path

import pytest

from rollo.record import rrd_file
from rollo.record.rrd_file import MESSAGE_HEADER_BYTES, STREAM_HEADER_BYTES, RrdFile

PAYLOAD_BYTES = 300_000


def _stream(count: int) -> list[bytes]:
    """The stream header and ``count`` messages of :data:`PAYLOAD_BYTES` each (RRF2 framing)."""
    messages = [b"RRF2" + bytes(8)]
    for k in range(count):
        messages.append((1).to_bytes(8, "little") + PAYLOAD_BYTES.to_bytes(8, "little") + bytes([k]) * PAYLOAD_BYTES)
    return messages


@pytest.fixture(params=["splice", "copy"])
def mover(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    if request.param == "copy":  # as where splice() is not supported

        def no_splice(source: int, target: int) -> int:
            raise rrd_file._NoSpliceError

        monkeypatch.setattr(rrd_file, "_spliced", no_splice)
    return str(request.param)


def _through(file: RrdFile, messages: list[bytes]) -> None:
    with open(file.sink_path, "wb") as sink:  # what Rerun's file sink does with the path
        for message in messages:
            sink.write(message)
    file.commit()


def test_the_stream_reaches_the_file_whole(tmp_path: Path, mover: str) -> None:
    messages = _stream(12)  # 3.6 MB: more than the pipe holds
    file = RrdFile(tmp_path / "run.rrd")
    _through(file, messages)
    assert (tmp_path / "run.rrd").read_bytes() == b"".join(messages)
    assert file.written_bytes == sum(map(len, messages)) and file.take_error() is None
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # no partial file left


def test_on_a_full_disk_the_file_is_cut_at_its_last_whole_message(small_disk: Path, mover: str) -> None:
    messages = _stream(12)  # 3.6 MB on a 2 MiB disk
    file = RrdFile(small_disk / "run.rrd")
    _through(file, messages)  # returns: the pipe was drained after the failure
    error = file.take_error()
    assert error is not None and error.errno == errno.ENOSPC
    kept = (small_disk / "run.rrd").read_bytes()
    whole = (len(kept) - STREAM_HEADER_BYTES) // (MESSAGE_HEADER_BYTES + PAYLOAD_BYTES)
    assert 4 <= whole <= 6  # 2 MiB hold 6 of them, less what the file system keeps for itself
    assert kept == b"".join(messages[: 1 + whole]) and file.written_bytes == len(kept)

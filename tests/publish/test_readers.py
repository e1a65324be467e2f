"""The readers docs/publish.md shows, run as they are written (issue 29, item 1: "a few lines in
docs showing it from plain Python"), and the library's reader, against the real publisher."""

from __future__ import annotations

import re
import socket
import subprocess
import sys
import time
from select import select

import numpy as np
import pytest

from rollo.filter.types import FilterResult
from rollo.io.link import Endpoint
from rollo.numerics.trajectory import Trajectory
from rollo.publish import EstimatePublisher, EstimateReader, EstimateStatus
from tests.conftest import ROOT, free_udp_port

DOC = ROOT / "docs" / "publish.md"
#: Bounds, not timings: how long a reader may take to start and answer.
READER_TIMEOUT_S = 30.0


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", DOC.read_text(), re.DOTALL)


def _rows(n: int) -> FilterResult:
    t = 1798099904.0 + np.arange(n) * 0.04
    pose = np.column_stack([0.001 * np.arange(n), -0.002 * np.arange(n), np.full(n, 0.5)])
    covariance = np.tile(np.diag([1e-6, 2e-6, 3e-5]), (n, 1, 1))
    status = np.zeros(n, dtype=np.int8)
    return FilterResult(Trajectory(t, pose, covariance), pose, np.zeros((n, 3)), np.zeros(n), status == 0, status)


def _lines_of(code: str, expected: int) -> list[str]:
    """Run a docs block on a free port; publish rows until it printed ``expected`` lines."""
    port = free_udp_port()
    assert "9930" in code
    reader = subprocess.Popen(
        [sys.executable, "-c", code.replace("9930", str(port))], stdout=subprocess.PIPE, text=True, bufsize=1
    )
    publisher = EstimatePublisher(Endpoint("127.0.0.1", port))
    lines: list[str] = []
    try:
        deadline = time.monotonic() + READER_TIMEOUT_S
        rows = _rows(200)
        k = 0
        assert reader.stdout is not None
        while len(lines) < expected:
            assert time.monotonic() < deadline, f"the docs' reader printed {lines} in {READER_TIMEOUT_S:g} s"
            assert reader.poll() is None, "the docs' reader ended"
            publisher.rows(rows.select(slice(k, k + 1)))  # sent until the reader has bound its port
            k = (k + 1) % len(rows)  # row k is datagram seq k, modulo the rows
            while select([reader.stdout], [], [], 0.05)[0] and len(lines) < expected:
                lines.append(reader.stdout.readline().strip())
    finally:
        reader.kill()
        reader.wait()
        publisher.close()
    return lines


@pytest.mark.slow
def test_the_plain_python_reader_decodes_every_field() -> None:
    plain = next(block for block in _python_blocks() if "struct.unpack_from" in block)
    lines = _lines_of(plain, 3)
    # the first datagrams can go before the reader has bound: the lines are consecutive from any seq
    seqs = [int(line.split()[0]) for line in lines]
    assert seqs == list(range(seqs[0], seqs[0] + 3))
    rows = _rows(200)
    for line, seq in zip(lines, seqs, strict=True):
        k = seq % len(rows)
        expected = (
            f"{seq} {rows.t_s[k]:.3f} x {rows.x[k, 0]:.4f} y {rows.x[k, 1]:.4f} theta 0.5000 var_x 1.000e-06 status 0"
        )
        assert line == expected


@pytest.mark.slow
def test_the_library_reader_the_docs_show_reads_the_estimates() -> None:
    library = next(block for block in _python_blocks() if "EstimateReader" in block)
    lines = _lines_of(library, 4)  # an estimate's line and its covariance's three
    seq, stamp, x, y, status = lines[0].split()
    rows = _rows(200)
    k = int(seq) % len(rows)
    assert (float(stamp), float(x), float(y), status) == (rows.t_s[k], rows.x[k, 0], rows.x[k, 1], "TRACKING")
    assert lines[1].startswith("[[1.e-06") and lines[3].endswith("3.e-05]]")


def test_the_reader_skips_what_is_not_an_estimate_and_times_out() -> None:
    with EstimateReader(Endpoint("127.0.0.1", 0)) as reader:
        publisher = EstimatePublisher(reader.endpoint)
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
                other.sendto(b"7C 55 11", ("127.0.0.1", reader.endpoint.port))
            publisher.rows(_rows(2))
            first, second = reader.read(READER_TIMEOUT_S), reader.read(READER_TIMEOUT_S)
            assert first is not None and second is not None
            assert (first.seq, second.seq) == (0, 1) and reader.skipped == 1
            assert first.status is EstimateStatus.TRACKING and first.mocap_stamp_s == first.stamp_s
            assert reader.read(0.05) is None
            assert publisher.sent == 2 and publisher.dropped == 0
        finally:
            publisher.close()


def test_a_publisher_with_no_listener_neither_waits_nor_fails() -> None:
    publisher = EstimatePublisher(Endpoint("127.0.0.1", free_udp_port()))  # nothing listens there
    try:
        for _ in range(3):  # Linux answers with "port unreachable": never an error to the filter
            publisher.rows(_rows(50))
        assert publisher.sent + publisher.dropped == 150
    finally:
        publisher.close()

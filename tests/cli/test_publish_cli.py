"""``--publish udp://HOST:PORT`` (issue 29, item 1): every row of the live filter goes out as a
datagram, the same numbers the recording holds, from the virtual-clock square and from a live
localize on the wall clock (the NatNet client's thread); an outage is told in the status."""

from __future__ import annotations

import math
import signal
import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import click
import numpy as np
import pytest

from rollo.cli.main import cli
from rollo.filter.types import DEFAULT_TIMEOUT_S
from rollo.publish import Estimate, EstimateStatus, decode
from rollo.record import paths
from rollo.record.reader import read_recording
from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import LISTEN_ANY, invoke_rollo, run_rollo, start_rollo

#: Linux's SO_RCVBUFFORCE (Python's socket module does not name it).
SO_RCVBUFFORCE = 33
#: Bounds, not timings.
RUN_TIMEOUT_S = 240.0
QUIET_S = 2.0  # the run has ended: what is still queued comes at once


class Listener:
    """A plain UDP socket taking every datagram on a thread (a buffer big enough for a
    virtual-clock run's burst: root may force it past ``rmem_max``)."""

    def __init__(self) -> None:
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.socket.setsockopt(socket.SOL_SOCKET, SO_RCVBUFFORCE, 64 << 20)
        except PermissionError:
            self.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 64 << 20)
        self.socket.bind(("127.0.0.1", 0))
        self.port = int(self.socket.getsockname()[1])
        self.data: list[bytes] = []
        self.ended = threading.Event()
        self.grew = threading.Event()  # set at each datagram
        self._thread = threading.Thread(target=self._take, daemon=True)
        self._thread.start()

    def _take(self) -> None:
        self.socket.settimeout(0.2)
        while not self.ended.is_set():
            try:
                self.data.append(self.socket.recv(65536))
            except TimeoutError:
                continue
            self.grew.set()

    def estimates(self) -> list[Estimate]:
        """Everything that came, once the run has ended and the queue is drained."""
        self.socket.settimeout(QUIET_S)
        self.ended.set()
        self._thread.join()
        while True:
            try:
                self.data.append(self.socket.recv(65536))
            except TimeoutError:
                break
        self.socket.close()
        return [decode(d) for d in self.data]


@contextmanager
def listener() -> Iterator[Listener]:
    taking = Listener()
    try:
        yield taking
    finally:
        taking.ended.set()


def _same_as_the_recording(estimates: list[Estimate], output: Path) -> None:
    """Every datagram in order, none lost, each the recording's row at its stamp: x, y, θ and the
    covariance, to the bit."""
    assert [e.seq for e in estimates] == list(range(len(estimates)))
    recording = read_recording(output)
    rows = recording.estimate_rows()
    upper = recording.scalar_rows(paths.ESTIMATE_COVARIANCE, len(paths.COVARIANCE_FIELDS))
    stamps = np.array([e.stamp_s for e in estimates])
    assert np.all(np.diff(stamps) > 0)  # no revisions here: the simulator's samples come in order
    np.testing.assert_array_equal(stamps, rows.t_s)
    pose = np.array([(e.x_m, e.y_m, e.theta_rad) for e in estimates])
    np.testing.assert_array_equal(pose[:, :2], rows.pose[:, :2])
    np.testing.assert_allclose(pose[:, 2], rows.pose[:, 2], rtol=0, atol=1e-12)  # read back re-wrapped
    assert np.all((pose[:, 2] > -math.pi) & (pose[:, 2] <= math.pi))
    covariance = np.array([e.covariance_matrix for e in estimates])
    np.testing.assert_array_equal(covariance, np.transpose(covariance, (0, 2, 1)))
    i, j = np.triu_indices(3)
    np.testing.assert_array_equal(covariance[:, i, j], upper)
    for e in estimates:
        if e.status in (EstimateStatus.TRACKING, EstimateStatus.RESET):
            assert e.mocap_stamp_s == e.stamp_s


@pytest.mark.slow
def test_a_square_publishes_every_estimate_it_records_and_its_outage(tmp_path: Path) -> None:
    output = tmp_path / "sq.rrd"
    outage_start_s, outage_s = 40.0, 8.0
    with listener() as taking:
        plan = ["--order", "1", "--mocap-outage", f"{outage_start_s},{outage_s}"]
        result = run_rollo(
            ["square", *plan, "--publish", f"udp://:{taking.port}", "-o", str(output)], timeout_s=RUN_TIMEOUT_S
        )
        assert result.returncode == 0, result.stderr
        estimates = taking.estimates()
    assert f"estimates to udp://127.0.0.1:{taking.port}" in result.stderr
    assert f"estimates: {len(estimates)} datagrams sent to udp://127.0.0.1:{taking.port}\n" in result.stderr
    assert len(estimates) > 2500  # 124 s at 25 Hz
    _same_as_the_recording(estimates, output)
    # the outage: one run of predictions from the filter's timeout on, the last measurement's stamp
    # held through it, tracking again after
    status = np.array([e.status for e in estimates])
    predicting = np.flatnonzero(status == EstimateStatus.PREDICTING)
    assert len(predicting) and np.all(np.diff(predicting) == 1)
    before, first, last = estimates[predicting[0] - 1], estimates[predicting[0]], estimates[predicting[-1]]
    assert before.status is EstimateStatus.TRACKING
    assert first.stamp_s - before.stamp_s == pytest.approx(DEFAULT_TIMEOUT_S, abs=0.05)
    assert {estimates[k].mocap_stamp_s for k in predicting} == {before.stamp_s}
    assert last.stamp_s - before.stamp_s == pytest.approx(outage_s, abs=0.1)
    after = estimates[predicting[-1] + 1]
    assert after.status is EstimateStatus.TRACKING and after.mocap_stamp_s == after.stamp_s
    assert after.covariance[0] < first.covariance[0] < last.covariance[0]  # it grew, then shrank
    start_s = estimates[0].stamp_s
    assert before.stamp_s - start_s == pytest.approx(outage_start_s, abs=0.1)


@pytest.mark.slow
def test_a_live_localize_publishes_from_the_natnet_thread_what_it_records(tmp_path: Path) -> None:
    output = tmp_path / "loc.rrd"
    with listener() as taking:
        process = start_rollo(
            ["localize", "--listen", LISTEN_ANY, "--publish", f"udp://127.0.0.1:{taking.port}", "-o", str(output)]
        )
        try:
            wait_for_line(process.stderr, "rollo localize: commands on udp", 60.0)
            # two seconds of estimates, counted as they come (bounded: the run's own bound)
            deadline = time.monotonic() + RUN_TIMEOUT_S
            while len(taking.data) < 50:
                assert process.poll() is None and time.monotonic() < deadline
                taking.grew.wait(1.0)
                taking.grew.clear()
            process.send_signal(signal.SIGINT)
            _, err = process.communicate(timeout=60)
        finally:
            process.kill()
        estimates = taking.estimates()
    assert process.returncode == 130
    assert f"estimates: {len(estimates)} datagrams sent" in err
    _same_as_the_recording(estimates, output)
    assert {e.status for e in estimates} == {EstimateStatus.TRACKING}


@pytest.mark.parametrize("command", ["localize", "drive", "teleop", "square", "follow"])
def test_every_command_with_a_live_filter_takes_publish(command: str) -> None:
    found = cli.get_command(click.Context(cli), command)
    assert found is not None
    option = next(p for p in found.params if p.name == "publish")
    assert option.metavar == "udp://HOST:PORT" and option.default is None


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("tcp://127.0.0.1:9930", "bad --publish 'tcp://127.0.0.1:9930': expected udp://HOST:PORT"),
        ("udp://127.0.0.1:70000", "bad port '70000'"),
        ("127.0.0.1:9930", "expected udp://HOST:PORT"),
    ],
)
def test_a_bad_publish_address_is_a_one_line_usage_error(value: str, message: str, tmp_path: Path) -> None:
    result = invoke_rollo(["square", "--publish", value, "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert message in lines[-1] and not (tmp_path / "x.rrd").exists()

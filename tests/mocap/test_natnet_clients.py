"""The Motive stand-in read by the clients labs run (issue 14, items 1 and 2).

Each case runs ``tests/mocap/natnet_probe.py`` in a private network namespace that the test makes
(``unshare -n``, only ``lo`` in it, brought up, multicast on, 224.0.0.0/4 routed to it), so no
packet can leave the machine: ``rollo sim`` serves on Motive's own ports (1510/1511, and the group
239.255.42.99 for multicast), an independent client reads it, then rollo's own client does.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from rollo.io.link import Endpoint
from rollo.mocap.client import NatNetClient, NatNetSettings
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.sim.natnet_server import NatNetServer
from rollo.sim.robot import SimSamples

pytestmark = pytest.mark.wallclock

ROOT = Path(__file__).resolve().parents[2]
#: Mocap samples the stand-in streams in the probe's 1.5 s of listening (120 Hz).
EXPECTED = 180


def _private_network_probe(mode: str, command: str | None = None) -> dict[str, dict[str, object]]:
    """What ``natnet_probe MODE`` (or ``command``) printed, run in a private network namespace."""
    if shutil.which("unshare") is None or shutil.which("ip") is None:
        pytest.skip("needs unshare and ip (util-linux, iproute2) to make a private network namespace")
    trial = subprocess.run(["unshare", "-n", "true"], capture_output=True, text=True, check=False)
    if trial.returncode:
        pytest.skip(f"cannot make a private network namespace here: {trial.stderr.strip() or 'unshare -n failed'}")
    setup = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"
    run = command or f"{sys.executable} -m tests.mocap.natnet_probe {mode}"
    done = subprocess.run(
        ["unshare", "-n", "sh", "-c", f"{setup} && exec {run}"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    if command is not None:
        return {}
    result: dict[str, dict[str, object]] = json.loads(done.stdout.strip().splitlines()[-1])
    print(json.dumps(result))
    return result


def _assert_rollo_client(received: dict[str, object]) -> None:
    assert abs(int(str(received["samples"])) - EXPECTED) <= 3  # every frame once
    assert received["increasing"] is True and received["duplicates"] == 0
    assert float(str(received["rate_hz"])) == pytest.approx(120.0, rel=0.02)


@pytest.mark.skipif(
    importlib.util.find_spec("motioncapture") is None, reason="libmotioncapture (motioncapture) is not installed"
)
def test_multicast_reaches_libmotioncapture_and_rollos_client() -> None:
    result = _private_network_probe("multicast")
    independent = result["independent"]
    # libmotioncapture keeps the newest frame of each read: frames that come in a burst are lost
    # to it; paced as Motive paces them (issue 28, item 4) it takes ≥ 95 % of those due
    share = int(str(independent["frames"])) / (float(str(independent["seconds"])) * 120.0)
    assert share >= 0.95, independent
    assert float(str(independent["height_m"])) == pytest.approx(0.12, abs=1e-6)  # Motive's Y up: the height
    _assert_rollo_client(result["rollo"])
    assert result["rollo"]["data_socket"] is True  # the group joined at the data port


@pytest.mark.skipif(importlib.util.find_spec("natnet") is None, reason="the natnet package is not installed")
def test_unicast_reaches_the_natnet_package_and_rollos_client() -> None:
    result = _private_network_probe("unicast")
    independent = result["independent"]
    # the SDK 4 sample's way: frames read on the socket its connect and keep-alives came from
    assert int(str(independent["frames"])) >= EXPECTED - 5, independent
    assert float(str(independent["height_m"])) == pytest.approx(0.12, abs=1e-6)
    _assert_rollo_client(result["rollo"])
    assert result["rollo"]["data_socket"] is False  # the data port is the server's own, on one host


class _BothConventions(NatNetServer):
    """A server that sends every frame twice: to the client's own address (Motive) and to its
    host at the data port (the older convention)."""

    def _send_due(self, now_s: float) -> None:
        clients = dict(self.clients)
        self.clients.update({(host, self.data_port): heard for (host, _port), heard in clients.items()})
        try:
            super()._send_due(now_s)
        finally:
            self.clients = clients


def test_rollos_client_takes_a_frame_that_comes_twice_once() -> None:
    server = _BothConventions(Endpoint("127.0.0.1", 0))
    stamps: list[float] = []
    lock = threading.Lock()

    def samples(t: np.ndarray, _pose: np.ndarray, _valid: np.ndarray) -> None:
        with lock:
            stamps.extend(t.tolist())

    # the client on another loopback address: its data socket can take the data port there
    settings = NatNetSettings(server.endpoint, interface="127.0.0.2")
    client = NatNetClient(settings, time.time, samples, lambda _t, _text: None)
    server.start()
    try:
        client.connect()
        assert client._data is not None and client._data.getsockname() == ("127.0.0.2", server.data_port)
        client.start()
        n = 60
        t = time.time() + 0.1 + np.arange(n) / 120.0
        server.publish(
            SimSamples(mocap=Trajectory(t, np.zeros((n, 3))), mocap_arrival_s=t, mocap_valid=np.ones(n, bool))
        )
        deadline = time.monotonic() + 3.0
        while client.duplicates < n and time.monotonic() < deadline:
            time.sleep(0.01)
    finally:
        client.close()
        server.close()
    assert len(stamps) == n and client.duplicates == n


def test_a_live_command_reads_its_simulator_over_multicast(tmp_path: Path) -> None:
    # --natnet-multicast among the simulator options: the wall-clock square's own stand-in streams
    # to the group and its live filter reads it there
    output = tmp_path / "square.rrd"
    args = [sys.executable, "-m", "rollo", "square", "--realtime", "--forward-time", "1", "--turn-time", "1"]
    args += ["--natnet-multicast", "239.255.42.99", "-o", str(output)]
    _private_network_probe("", command=" ".join(args))
    recording = read_recording(output)
    t = recording.estimate_rows().t_s
    assert len(t) > 25 * 6  # the live filter's rows: mocap came in at 25 Hz over the 8 s of commands
    events = " ".join(str(row) for row in recording.column(paths.EVENTS, "text"))
    assert "multicast 239.255.42.99" in events

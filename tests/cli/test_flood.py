"""A command flood on ``rollo drive`` and ``rollo localize``: the tick holds, no false emergency,
the newest command wins within a tick, rejections are counted, not printed one by one."""

from __future__ import annotations

import itertools
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.cli.test_drive_cli import FWD, STOP, TICK_S
from tests.cli.test_natnet_cli import start_motive_stand_in
from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import LISTEN_ANY, Receiver, port_in, start_rollo

pytestmark = [pytest.mark.wallclock, pytest.mark.alone]

FLOOD_S = 2.0
#: The largest tick gap allowed during the flood (s): the tick (0.1 s) and the slack of a 2-core
#: machine that also runs two busy processes beside the suite (a flooder and the command share
#: what is left; 0.185 s was seen once in two such runs).
MAX_GAP_S = TICK_S + 0.1
FAST = bytes.fromhex("7C 5F 1B")  # 0.6 0: forward 38/38 %
#: Floods from a process of its own as fast as Python sends (bounded in time and count), then
#: sends the final command (five times, 20 ms apart) and prints how many it sent and when the
#: final one first went.
FLOODER = """
import socket, sys, time
port, seconds = int(sys.argv[1]), float(sys.argv[4])
raw = sys.argv[5] == "hex"
text, final = (bytes.fromhex(a) if raw else a.encode() for a in sys.argv[2:4])
tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
sent, end = 0, time.monotonic() + seconds
while sent < 5_000_000 and time.monotonic() < end:
    for _ in range(100):
        tx.sendto(text, ("127.0.0.1", port))
    sent += 100
t = time.monotonic()
for _ in range(5):  # as a real client repeats: a full receive buffer may drop a datagram
    tx.sendto(final, ("127.0.0.1", port))
    time.sleep(0.02)
print(sent, t, flush=True)
"""


def flood(port: int, text: str, final: str, *, hex_bytes: bool, seconds: float = FLOOD_S) -> tuple[int, float]:
    """(datagrams sent, time.monotonic() of the final one)."""
    result = subprocess.run(
        [sys.executable, "-c", FLOODER, str(port), text, final, str(seconds), "hex" if hex_bytes else "text"],
        capture_output=True,
        text=True,
        timeout=seconds + 20,
        check=True,
    )
    sent, final_t = result.stdout.split()
    return int(sent), float(final_t)


@pytest.mark.parametrize(
    ("command", "flood_text", "final", "garbage"),
    [("drive", "0.3 0", "0.6 0", "fast"), ("localize", "7C 56 25", "7C 5F 1B", "7A")],
)
def test_a_flood_keeps_the_tick(
    receiver: Receiver, tmp_path: Path, command: str, flood_text: str, final: str, garbage: str
) -> None:
    args = [command, "--listen", LISTEN_ANY, "--robot", f"127.0.0.1:{receiver.port}", "--em", "0.5"]
    hex_bytes = command == "localize"
    mocap = None
    if hex_bytes:  # localize a robot it does not simulate: its mocap from a Motive stand-in
        mocap, natnet_port = start_motive_stand_in(tmp_path)
        args += ["--mocap", f"natnet://127.0.0.1:{natnet_port}"]
    process = start_rollo([*args, "-o", str(tmp_path / "run.rrd")])
    try:
        port = port_in(wait_for_line(process.stderr, f"rollo {command}: commands on udp", 30.0))
        started = time.monotonic()
        sent, final_t = flood(port, flood_text, final, hex_bytes=hex_bytes)
        receiver.collect(count=10_000_000, timeout_s=0.5)
        arrivals = receiver.arrivals
        during = [a for a in arrivals if started + 0.2 <= a.t_s <= final_t]
        gaps = [b.t_s - a.t_s for a, b in itertools.pairwise(during)]
        after = [(round(a.t_s - final_t, 3), a.data.hex()) for a in arrivals if a.t_s >= final_t - 0.3]
        applied = next((a for a in arrivals if a.t_s >= final_t and a.data == FAST), None)
        assert applied is not None, after
        print(
            f"{command}: flood {sent / FLOOD_S:.0f}/s; at the robot {len(during)} datagrams, max gap {max(gaps):.3f} s,"
            f" {sum(a.data == STOP for a in during)} stops; newest command after {applied.t_s - final_t:.3f} s"
        )
        assert sent / FLOOD_S > 20_000  # a flood, not a trickle
        assert max(gaps) <= MAX_GAP_S
        assert all(a.data == FWD for a in during)  # no (false) emergency stop, nothing older
        assert applied.t_s - final_t <= TICK_S
        flood(port, garbage, garbage, hex_bytes=hex_bytes, seconds=1.5)
    finally:
        process.send_signal(signal.SIGTERM)
        _, err = process.communicate(timeout=20)
        if mocap is not None:
            mocap.send_signal(signal.SIGTERM)
            mocap.communicate(timeout=20)
    # garbage: the first rejection at once, then a count a second, never a line each
    rejected = [line for line in err.splitlines() if "rejected" in line]
    assert 2 <= len(rejected) <= 5, rejected
    assert any(" more rejected in " in line for line in rejected), rejected

"""The live estimate's latency: from a NatNet frame's arrival to the estimate datagram it brings.

``rollo sim --natnet`` serves 120 Hz frames of the simulator (unicast). Two clients connect: the
design under test, and this benchmark's bare socket, which stamps each frame's arrival on the
monotonic clock (the server sends each frame to both back to back, microseconds apart). The
design publishes its estimates to this benchmark's second socket, stamped there as they come.

* **rollo**: ``rollo localize --robot 127.0.0.1:SINK --mocap natnet://… --publish udp://…``
  (the sink is a socket here that takes the datagrams it drives).
* **the original's design**: ``benchmarks/original_timing.py``: the mocap node's 25 Hz timer,
  the driver's 10 Hz wheel speeds, the EKF node updating when both are newer (see there).

Two figures per estimate, p50 / p99 / max:

* **frame → datagram**: from the arrival of the frame that made the estimate due (the last one
  before the datagram) to the datagram. It is the design's own delay.
* **pose age**: from the arrival of the frame whose pose is the estimate's measurement (its
  ``mocap_stamp_s``, matched to the frames' stamps) to the datagram. rollo's preprocessor takes
  at each 25 Hz tick the latest sample, as the original did: it is known only when a sample
  after the tick has come, so 4 ticks in 5 this is one frame period (8.3 ms) more.

Issue 29, item 1: frame → datagram p99 ≤ 2 ms idle. ``--loads 0,2`` adds busy loops beside it.
Loopback only; every loop is bounded.

Run: ``python benchmarks/publish_latency.py [--seconds 10] [--loads 0,2]``.
"""

from __future__ import annotations

import argparse
import os
import select
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.busy import busy_loops  # noqa: E402
from benchmarks.natnet_pacing import start_sim  # noqa: E402
from rollo.io.clock import WallClock  # noqa: E402
from rollo.mocap.client import ClockMap  # noqa: E402
from rollo.mocap.natnet import NAT_FRAMEOFDATA, NAT_KEEPALIVE, connect_request, decode_frame, message, split_message  # noqa: E402
from rollo.publish import EstimateStatus, decode  # noqa: E402
from rollo.sim.natnet_server import CLOCK_HZ  # noqa: E402

TARGET_P99_MS = 2.0
WARM_UP_S = 2.0  # estimates before this are not counted: the start-up
#: A pose's stamp matches a frame's within this (s): frames are 8.3 ms apart.
MATCH_S = 0.002


def _socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


def _design(name: str, natnet_port: int, publish_port: int, sink_port: int, seconds: float, folder: Path) -> list[str]:
    if name == "rollo":
        return [
            sys.executable, "-m", "rollo", "localize", "--listen", "127.0.0.1:0",
            "--robot", f"127.0.0.1:{sink_port}", "--mocap", f"natnet://127.0.0.1:{natnet_port}",
            "--publish", f"udp://127.0.0.1:{publish_port}", "--duration", f"{seconds:g}",
            "-o", str(folder / "latency.rrd"), "--overwrite",
        ]  # fmt: skip
    return [
        sys.executable, "-m", "benchmarks.original_timing", "--mocap", f"127.0.0.1:{natnet_port}",
        "--publish", f"127.0.0.1:{publish_port}", "--duration", f"{seconds:g}",
    ]  # fmt: skip


def measure(name: str, load: int, seconds: float) -> dict[str, float | int]:
    """Run one design for ``seconds`` beside ``load`` busy loops; its latencies."""
    frames_sock, estimates_sock, sink = _socket(), _socket(), _socket()
    clock, clock_map = WallClock(), ClockMap()
    frame_arrival: list[float] = []  # monotonic s
    frame_stamp: list[float] = []  # the frame's exposure mapped on this host's wall clock, as rollo maps it
    estimates: list[tuple[float, int, float, float, int]] = []  # (arrival, seq, stamp, mocap stamp, status)

    def take(sock: socket.socket, packet: bytes, now: float, wall: float) -> None:
        """A packet, stamped as it was read: a frame or an estimate (the robot's sink: dropped)."""
        if sock is frames_sock:
            message_id, payload = split_message(packet)
            if message_id == NAT_FRAMEOFDATA:
                frame_arrival.append(now)
                frame_stamp.append(clock_map.host_time_s(decode_frame(payload, (3, 0)), CLOCK_HZ, wall))
        elif sock is estimates_sock:
            e = decode(packet)
            mocap = np.nan if e.mocap_stamp_s is None else e.mocap_stamp_s
            estimates.append((now, e.seq, e.stamp_s, mocap, int(e.status)))

    try:
        with busy_loops(load, seconds + 20.0), tempfile.TemporaryDirectory() as folder:
            sim, natnet_port = start_sim(sys.executable, [], seconds + 15.0)
            frames_sock.sendto(connect_request(), ("127.0.0.1", natnet_port))
            ports = (estimates_sock.getsockname()[1], sink.getsockname()[1])
            command = _design(name, natnet_port, *ports, seconds, Path(folder))
            design = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            end = time.monotonic() + seconds + 30.0  # a bound: the design ends itself after ``seconds``
            keepalive = time.monotonic()
            try:
                while design.poll() is None and time.monotonic() < end:
                    if time.monotonic() > keepalive:  # a unicast client keeps alive, or its frames stop
                        frames_sock.sendto(message(NAT_KEEPALIVE), ("127.0.0.1", natnet_port))
                        keepalive += 1.0
                    ready, _, _ = select.select([frames_sock, estimates_sock, sink], [], [], 0.2)
                    for sock in ready:
                        while True:  # each packet stamped as it is read (a batch's read would delay them)
                            try:
                                packet = sock.recv(65536)
                            except (BlockingIOError, ConnectionRefusedError):
                                break
                            take(sock, packet, time.monotonic(), clock.now_s())
            finally:
                if design.poll() is None:
                    design.terminate()
                _, err = design.communicate(timeout=60)
            if design.returncode not in (0, 130):
                raise SystemExit(f"{name} exited {design.returncode}: {err.strip().splitlines()[-3:]}")
            sim.terminate()
            sim.wait(timeout=20)
    finally:
        for sock in (frames_sock, estimates_sock, sink):
            sock.close()
    return _figures(np.array(frame_arrival), np.array(frame_stamp), np.array(estimates).reshape(-1, 5))


def _figures(frame_arrival: np.ndarray, frame_stamp: np.ndarray, estimates: np.ndarray) -> dict[str, float | int]:
    arrival, seq, mocap, status = estimates[:, 0], estimates[:, 1], estimates[:, 3], estimates[:, 4]
    counted = (arrival > frame_arrival[0] + WARM_UP_S) & (status == int(EstimateStatus.TRACKING))
    arrival, mocap = arrival[counted], mocap[counted]
    # the frame that made it due: the last to arrive before the datagram
    last = np.searchsorted(frame_arrival, arrival, side="right") - 1
    due_ms = (arrival - frame_arrival[last]) * 1e3
    # the frame whose pose it holds: the one its measurement's stamp is
    nearest = np.clip(np.searchsorted(frame_stamp, mocap), 1, len(frame_stamp) - 1)
    before_is_nearer = np.abs(frame_stamp[nearest - 1] - mocap) < np.abs(frame_stamp[nearest] - mocap)
    nearest = np.where(before_is_nearer, nearest - 1, nearest)
    matched = np.abs(frame_stamp[nearest] - mocap) < MATCH_S
    age_ms = (arrival[matched] - frame_arrival[nearest[matched]]) * 1e3
    return {
        "estimates": int(counted.sum()),
        "rate_hz": float(counted.sum() / (arrival[-1] - arrival[0])) if len(arrival) > 1 else 0.0,
        "lost": int(seq.max() - seq.min() + 1 - len(seq)) if len(seq) else 0,
        "due_p50": float(np.percentile(due_ms, 50)),
        "due_p99": float(np.percentile(due_ms, 99)),
        "due_max": float(due_ms.max()),
        "age_p50": float(np.percentile(age_ms, 50)),
        "age_p99": float(np.percentile(age_ms, 99)),
        "age_max": float(age_ms.max()),
        "unmatched": int((~matched).sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="each design's run (s)")
    parser.add_argument("--loads", default="0,2", help="busy loops beside it, e.g. 0,2")
    parser.add_argument("--designs", default="rollo,original", help="rollo, original or both")
    args = parser.parse_args()
    loads = [int(n) for n in args.loads.split(",")]
    print(f"{os.cpu_count()} cores; 120 Hz frames on loopback; {args.seconds:g} s a run,", end=" ")
    print(f"the first {WARM_UP_S:g} s not counted")
    header = f"{'':<20}{'load':>5}{'estimates':>11}{'lost':>6}"
    print(f"{header}   frame → datagram p50/p99/max (ms)   pose age p50/p99/max (ms)")
    for load in loads:
        for name in args.designs.split(","):
            r = measure(name, load, args.seconds)
            label = "rollo" if name == "rollo" else "original's design"
            print(
                f"{label:<20}{load:>5}{r['estimates']:>6} {r['rate_hz']:>3.0f}/s{r['lost']:>6}"
                f"   {r['due_p50']:>8.2f} {r['due_p99']:>7.2f} {r['due_max']:>7.2f}"
                f"              {r['age_p50']:>7.2f} {r['age_p99']:>7.2f} {r['age_max']:>7.2f}"
                + (f"  ({r['unmatched']} unmatched)" if r["unmatched"] else "")
            )
    print(f"target: rollo's frame → datagram p99 ≤ {TARGET_P99_MS:g} ms idle")


if __name__ == "__main__":
    main()

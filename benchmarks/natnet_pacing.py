"""The Motive stand-in's pacing: the interval between its frames, idle and beside busy loops.

``rollo sim --natnet 127.0.0.1:0`` serves 120 Hz frames; a bare UDP client (no rollo client:
a socket that sends NatNet's connect request and takes what comes to it, stamped on the
monotonic clock as each packet is read) listens for ``--listen-s``. Printed per load: the frames
received against those due, the interval error |Δt − 1/120 s| at p50, p99 and its maximum, the
share of frames < 1 ms after the previous one (a burst), the longest gap, and whether frame
numbers count up by one. Then libmotioncapture (which keeps the newest frame per read) reading
the multicast stream in a private network namespace (``unshare -n``): its share of the frames.

Issue 28, item 4: p99 interval error ≤ 2 ms idle, ≤ 5 ms with two busy loops beside it;
libmotioncapture ≥ 95 % of the frames. ``--python OTHER_VENV/bin/python`` measures another
install's stand-in in the same run (before and after). Loopback only; every loop is bounded.

Run: ``python benchmarks/natnet_pacing.py [--listen-s 5] [--python OTHER/bin/python]``.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.busy import busy_loops  # noqa: E402
from rollo.mocap.natnet import NAT_FRAMEOFDATA, connect_request, decode_frame, split_message  # noqa: E402

RATE_HZ = 120.0
TARGETS_MS = {0: 2.0, 2: 5.0}
TARGET_SHARE = 0.95
#: The interval error's histogram: its bins (ms).
HISTOGRAM_MS = [0.0, 0.5, 1.0, 2.0, 5.0, 10.0, np.inf]


def _free_port_pair() -> int:
    """A UDP port on loopback free with the one after it (the stand-in's command and data ports)."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as first:
            first.bind(("127.0.0.1", 0))
            port = int(first.getsockname()[1])
            if port < 65535:
                with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as second:
                    try:
                        second.bind(("127.0.0.1", port + 1))
                    except OSError:
                        continue
                    return port
    raise SystemExit("no free pair of UDP ports on loopback")


def start_sim(python: str, extra: list[str], seconds: float) -> tuple[subprocess.Popen[str], int]:
    """``rollo sim`` with a NatNet stand-in; its command port, once it says it is up."""
    command = [python, "-m", "rollo", "sim", "--natnet", f"127.0.0.1:{_free_port_pair()}", "--listen", "127.0.0.1:0"]
    command += ["--duration", f"{seconds:g}", *extra]
    sim = subprocess.Popen(command, stderr=subprocess.PIPE, text=True, cwd="/")
    assert sim.stderr is not None
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        line = sim.stderr.readline()
        found = re.search(r"NatNet \S+ \(Motive stand-in\) on udp 127\.0\.0\.1:(\d+)", line)
        if found:
            return sim, int(found.group(1))
        if not line and sim.poll() is not None:
            break
    sim.kill()
    raise SystemExit("the stand-in did not come up")


def listen(port: int, seconds: float) -> tuple[np.ndarray, list[int]]:
    """(arrival s on the monotonic clock, frame numbers) of the frames sent to a bare client."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    sock.sendto(connect_request(), ("127.0.0.1", port))
    sock.settimeout(0.5)
    arrivals: list[float] = []
    numbers: list[int] = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            packet = sock.recv(65536)
        except TimeoutError:
            continue
        now = time.monotonic()
        message_id, payload = split_message(packet)
        if message_id == NAT_FRAMEOFDATA:
            arrivals.append(now)
            numbers.append(decode_frame(payload, (3, 0)).frame_number)
    sock.close()
    return np.array(arrivals), numbers


def pacing(python: str, load: int, listen_s: float) -> dict[str, float | int | bool | str]:
    with busy_loops(load, listen_s + 8.0):
        sim, port = start_sim(python, [], listen_s + 6.0)
        try:
            time.sleep(0.5)  # past the start-up
            arrivals, numbers = listen(port, listen_s)
        finally:
            sim.terminate()
            sim.wait(timeout=20)
    interval = np.diff(arrivals)
    error_ms = np.abs(interval - 1.0 / RATE_HZ) * 1e3
    counts, _ = np.histogram(error_ms, bins=HISTOGRAM_MS)
    return {
        "histogram": " ".join(f"{c / len(error_ms):.1%}" for c in counts),
        "frames": len(arrivals),
        "due": round(listen_s * RATE_HZ),
        "p50_ms": float(np.percentile(error_ms, 50)),
        "p99_ms": float(np.percentile(error_ms, 99)),
        "max_ms": float(error_ms.max()),
        "burst_share": float(np.mean(interval < 1e-3)),
        "longest_gap_ms": float(interval.max() * 1e3),
        "numbers_by_one": bool(np.all(np.diff(numbers) == 1)),
        "first_number": numbers[0] if numbers else 0,
    }


def libmotioncapture_share(python: str, load: int) -> str:
    """libmotioncapture's frames over those due, in a private network namespace (multicast)."""
    if shutil.which("unshare") is None:
        return "n/a (no unshare)"
    setup = "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo"
    probe = f"{sys.executable} -m tests.mocap.natnet_probe share {python}"  # libmotioncapture: this venv's
    with busy_loops(load, 20.0):
        done = subprocess.run(
            ["unshare", "-n", "sh", "-c", f"{setup} && exec {probe}"],
            capture_output=True, text=True, timeout=120, cwd=ROOT, check=False,
        )  # fmt: skip
    if done.returncode:
        return f"failed: {done.stderr.strip().splitlines()[-1] if done.stderr.strip() else done.returncode}"
    result = json.loads(done.stdout.strip().splitlines()[-1])["independent"]
    if "error" in result:
        return f"failed: {result['error']}"
    share = result["frames"] / (result["seconds"] * RATE_HZ)
    return f"{share:.1%} ({result['frames']} frames in {result['seconds']:.2f} s)"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--listen-s", type=float, default=5.0)
    parser.add_argument("--python", action="append", default=[], help="also measure this interpreter's rollo")
    parser.add_argument("--loads", default="0,2", help="busy loops beside the stand-in, e.g. 0,2")
    args = parser.parse_args()
    loads = [int(n) for n in args.loads.split(",")]
    pythons = [sys.executable, *args.python]
    print(f"the stand-in's {RATE_HZ:g} Hz frames to a bare unicast client for {args.listen_s:g} s")
    header = f"{'':<34}{'load':>5}{'frames':>12}{'p50':>8}{'p99':>8}{'max':>8}{'<1 ms':>8}{'gap':>8}  numbers"
    print(header)
    for python in pythons:
        name = "this checkout" if python == sys.executable else python
        for load in loads:
            r = pacing(python, load, args.listen_s)
            print(
                f"{name[:33]:<34}{load:>5}{r['frames']:>6}/{r['due']:<5}{r['p50_ms']:>6.2f}ms{r['p99_ms']:>6.2f}ms"
                f"{r['max_ms']:>6.1f}ms{r['burst_share']:>7.1%}{r['longest_gap_ms']:>6.1f}ms"
                f"  {'by one' if r['numbers_by_one'] else 'skips'} from {r['first_number']}"
            )
            print(f"{'':<34}  interval error in ms, 0–0.5 0.5–1 1–2 2–5 5–10 >10: {r['histogram']}")
    for python in pythons:
        name = "this checkout" if python == sys.executable else python
        for load in loads:
            print(f"libmotioncapture, multicast, {name}, load {load}: {libmotioncapture_share(python, load)}")
    targets = ", ".join(f"{ms:g} ms with {n} busy loops" for n, ms in TARGETS_MS.items())
    print(f"targets: p99 interval error ≤ {targets}; libmotioncapture ≥ {TARGET_SHARE:.0%} of the frames")


if __name__ == "__main__":
    main()

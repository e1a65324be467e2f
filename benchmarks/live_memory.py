"""A live run's memory over time (issue 23, item 13): ``rollo localize`` on a robot whose mocap
comes over NatNet at 120 Hz (``rollo sim --natnet``, the robot and Motive on loopback), and
``rollo drive`` on the built-in simulator, each driven by a program sending commands at 10 Hz;
their RSS (and the simulator's) printed at fixed times of the run. Loopback only.

    python benchmarks/live_memory.py --minutes 60 --at 1,10,60
    python benchmarks/live_memory.py --command drive --minutes 10 --at 1,5,10

The peer is the run's own first minute: memory must stay flat after it.
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROLLO = [sys.executable, "-m", "rollo"]


def rss_mb(pid: int) -> float:
    match = re.search(r"VmRSS:\s+(\d+)", Path(f"/proc/{pid}/status").read_text())
    return int(match.group(1)) / 1024 if match else float("nan")


def _wait_file(path: Path, timeout_s: float) -> str:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if path.exists() and path.read_text().strip():
            return path.read_text().strip()
        time.sleep(0.05)
    raise RuntimeError(f"no {path} within {timeout_s} s")


def _start_sim(folder: Path, seconds: float) -> tuple[subprocess.Popen[str], int, int]:
    """``rollo sim --natnet`` for the run: (process, robot port, NatNet command port)."""
    sim = subprocess.Popen(
        [*ROLLO, "sim", "--listen", "127.0.0.1:0", "--natnet", "127.0.0.1:19510", "--duration", str(seconds),
         "-o", str(folder / "sim.rrd")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert sim.stderr is not None
    robot = natnet = None
    deadline = time.monotonic() + 60
    while (robot is None or natnet is None) and time.monotonic() < deadline:
        line = sim.stderr.readline()
        if not line:
            raise RuntimeError("rollo sim ended before it served")
        if found := re.search(r"listening on udp 127\.0\.0\.1:(\d+)", line):
            robot = int(found.group(1))
        if found := re.search(r"Motive stand-in\) on udp 127\.0\.0\.1:(\d+)", line):
            natnet = int(found.group(1))
    assert robot is not None and natnet is not None
    threading.Thread(target=lambda: sim.stderr.read() if sim.stderr else None, daemon=True).start()
    return sim, robot, natnet


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--command", choices=["localize", "drive"], default="localize")
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--at", default="1,5,10", help="minutes at which to print the RSS")
    args = parser.parse_args()
    at_s = sorted(float(m) * 60 for m in args.at.split(","))
    seconds = args.minutes * 60
    with tempfile.TemporaryDirectory(prefix="rollo-live-memory-") as tmp:
        folder = Path(tmp)
        ready = folder / "port"
        sim = None
        run = [*ROLLO, args.command, "--listen", "127.0.0.1:0", "--ready-file", str(ready), "-o", str(folder / "r.rrd")]
        if args.command == "localize":
            sim, robot, natnet = _start_sim(folder, seconds + 120)
            run += ["--robot", f"127.0.0.1:{robot}", "--mocap", f"natnet://127.0.0.1:{natnet}"]
        process = subprocess.Popen(run, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        port = int(_wait_file(ready, 60).rsplit(":", 1)[1])
        commands = (
            [bytes.fromhex("7C 5F 1B"), bytes.fromhex("7E 55 11")]
            if args.command == "localize"
            else [b"0.3 0.1", b"0.3 -0.1"]
        )
        print(f"rollo {args.command}, {args.minutes:g} min, commands at 10 Hz", flush=True)
        started = time.monotonic()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for k in range(int(seconds * 10) + 1):
                tx.sendto(commands[(k // 40) % 2], ("127.0.0.1", port))
                elapsed = time.monotonic() - started
                while at_s and elapsed >= at_s[0]:
                    line = f"{at_s.pop(0) / 60:6.1f} min: rollo {args.command} RSS {rss_mb(process.pid):6.1f} MB"
                    if sim is not None:
                        line += f", rollo sim RSS {rss_mb(sim.pid):6.1f} MB"
                    print(line, flush=True)
                time.sleep(max(0.0, started + (k + 1) * 0.1 - time.monotonic()))
        process.send_signal(2)
        process.wait(timeout=120)
        print(f"recording: {os.path.getsize(folder / 'r.rrd') / 2**20:.0f} MB", flush=True)
        if sim is not None:
            sim.send_signal(2)
            sim.wait(timeout=120)


if __name__ == "__main__":
    main()

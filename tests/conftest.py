"""Shared test helpers: a loopback UDP receiver and a way to run the real ``rollo`` command.

Every loop here is bounded in count and in time; every socket is on 127.0.0.1.
"""

from __future__ import annotations

import atexit
import os
import select
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest
import rerun as rr

ROOT = Path(__file__).resolve().parents[1]
DATASETS = Path(os.environ.get("ROLLO_DATASETS", ROOT.parent / "shared" / "datasets"))


@pytest.fixture(autouse=True)
def _strict_rerun() -> None:
    rr.set_strict_mode(True)


@dataclass(frozen=True)
class Arrival:
    t_s: float  # time.monotonic() at receipt
    data: bytes


class Receiver:
    """A UDP socket on 127.0.0.1 that records what arrives, stamped on arrival by its own thread."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port: int = self.sock.getsockname()[1]
        self._arrivals: list[Arrival] = []
        self._lock = threading.Lock()
        self._closed = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._closed.is_set():
            ready, _, _ = select.select([self.sock], [], [], 0.05)
            if ready:
                data = self.sock.recv(2048)
                arrival = Arrival(time.monotonic(), data)
                with self._lock:
                    self._arrivals.append(arrival)

    @property
    def arrivals(self) -> list[Arrival]:
        with self._lock:
            return list(self._arrivals)

    def collect(self, *, count: int, timeout_s: float) -> list[Arrival]:
        """Wait until ``count`` datagrams have arrived in total, or ``timeout_s`` has passed."""
        deadline = time.monotonic() + timeout_s
        while len(self.arrivals) < count and time.monotonic() < deadline:
            time.sleep(0.005)
        return self.arrivals

    def wait_for(self, data: bytes, *, timeout_s: float, after_s: float = 0.0) -> Arrival | None:
        """The first arrival of ``data`` at or after ``after_s``, waiting up to ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while True:
            hit = next((a for a in self.arrivals if a.t_s >= after_s and a.data == data), None)
            if hit is not None or time.monotonic() >= deadline:
                return hit
            time.sleep(0.005)

    def close(self) -> None:
        self._closed.set()
        self._thread.join(timeout=2.0)
        self.sock.close()


@pytest.fixture
def receiver() -> Iterator[Receiver]:
    rx = Receiver()
    yield rx
    rx.close()


def rollo_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "rollo", *args]


_SCRATCH: list[Path] = []


def _scratch_folder() -> Path:
    """Where a ``rollo`` started without ``cwd`` runs: a forgotten ``-o`` lands there, not in the clone."""
    if not _SCRATCH:
        _SCRATCH.append(Path(tempfile.mkdtemp(prefix="rollo-tests-")))
        atexit.register(shutil.rmtree, _SCRATCH[0], True)
    return _SCRATCH[0]


def run_rollo(
    args: Sequence[str], *, timeout_s: float = 60.0, cwd: Path | None = None
) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.run(
        rollo_command(*args),
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=cwd or _scratch_folder(),
        env=env,
        check=False,
    )


def start_rollo(args: Sequence[str], *, cwd: Path | None = None) -> subprocess.Popen[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.Popen(
        rollo_command(*args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd or _scratch_folder(),
        env=env,
    )


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])

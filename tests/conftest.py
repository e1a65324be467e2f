"""Shared test helpers: a loopback UDP receiver and a way to run the real ``rollo`` command.

Every loop here is bounded in count and in time; every socket is on 127.0.0.1.
"""

from __future__ import annotations

import atexit
import contextlib
import os
import re
import select
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import pytest
import rerun as rr

ROOT = Path(__file__).resolve().parents[1]
DATASETS = Path(os.environ.get("ROLLO_DATASETS", ROOT.parent / "shared" / "datasets"))


def _private_home() -> None:
    """The suite writes nothing to the user's home and sends no telemetry: ``HOME`` and the XDG
    folders are one temporary folder per session (its xdist workers and every command they start
    inherit it), and ``CI`` is set, which turns the Rerun binary's analytics off (it writes
    nothing then, not even its settings). The controller removes the folder at its exit."""
    if "ROLLO_TEST_HOME" in os.environ:
        return
    home = tempfile.mkdtemp(prefix="rollo-tests-home-")
    os.environ |= {"ROLLO_TEST_HOME": home, "HOME": home, "CI": "1"}
    os.environ |= {
        f"XDG_{kind}_HOME": os.path.join(home, kind.lower()) for kind in ("CONFIG", "DATA", "CACHE", "STATE")
    }
    atexit.register(shutil.rmtree, home, True)


_private_home()


def pytest_sessionstart(session: pytest.Session) -> None:
    """The clone's bytecode (:func:`_compile_the_tree`) and the filter's and the smoother's kernels
    compiled into numba's cache once, by the controller, before any worker or command starts: on a
    fresh install the first filter run would compile in whichever test ran it first, and say so
    on its stderr."""
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller did it
        return
    _compile_the_tree()
    from rollo.filter.batch import warm_up
    from rollo.filter.smoother import warm_up as warm_up_smoother

    warm_up()
    warm_up_smoother()


def _compile_the_tree() -> None:
    """The clone's modules compiled to bytecode once, so that the few hundred ``rollo`` processes
    the suite starts read it: where ``PYTHONDONTWRITEBYTECODE`` is set (this sandbox sets it) no
    process writes any, and each compiled rollo's modules again (0.15–0.2 s of every command).
    ``compileall`` writes whatever that variable says; only what changed is compiled."""
    import compileall

    for folder in ("rollo", "cli", "blueprints", "tests", "benchmarks"):
        compileall.compile_dir(ROOT / folder, quiet=1)


@pytest.fixture(autouse=True)
def _strict_rerun() -> None:
    rr.set_strict_mode(True)


def _lock_folder() -> Path:
    """One folder per test session, shared by its xdist workers: in the session's private home,
    which the controller made before it started them and removes at its exit."""
    folder = Path(os.environ["ROLLO_TEST_HOME"]) / "locks"
    folder.mkdir(exist_ok=True)
    return folder


@pytest.fixture(autouse=True)
def _wallclock_tests_run_alone(request: pytest.FixtureRequest) -> Iterator[None]:
    """An ``alone`` test runs with no other test of the session beside it (the suite runs on
    xdist workers): the flood tests load both cores themselves, and their tick bound is the
    program's, not the other worker's load. A readers-writer lock over files: every test holds
    ``data`` shared, an alone test exclusive; the ``turnstile`` keeps a waiting alone test from
    starving behind a stream of others."""
    if "PYTEST_XDIST_WORKER" not in os.environ:
        yield
        return
    import fcntl

    folder = _lock_folder()
    alone = request.node.get_closest_marker("alone") is not None
    with (folder / "turnstile").open("a") as turnstile, (folder / "data").open("a") as data:
        fcntl.flock(turnstile, fcntl.LOCK_EX)
        try:
            fcntl.flock(data, fcntl.LOCK_EX if alone else fcntl.LOCK_SH)
        finally:
            fcntl.flock(turnstile, fcntl.LOCK_UN)
        try:
            yield
        finally:
            fcntl.flock(data, fcntl.LOCK_UN)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    # the slow tests handed out first: the two workers finish together, not one with a long
    # test left at the end (the order within each kind is the collection's)
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)
    for item in items:
        # wall-clock tests on one worker, one after another: they never load each other
        if item.get_closest_marker("wallclock") is not None:
            item.add_marker(pytest.mark.xdist_group("wallclock"))
        # a test that skips without ../shared/datasets is a dataset test
        if any(str(DATASETS) in str(mark.kwargs.get("reason", "")) for mark in item.iter_markers("skipif")):
            item.add_marker(pytest.mark.dataset)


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

    def ending_with(self, tail: Sequence[bytes], *, timeout_s: float) -> list[Arrival]:
        """The arrivals once the last of them are ``tail`` (a command's stop burst, read off the
        socket after the command exited), or when ``timeout_s`` has passed."""
        deadline = time.monotonic() + timeout_s
        while [a.data for a in self.arrivals[-len(tail) :]] != list(tail) and time.monotonic() < deadline:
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


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """A 2 MiB tmpfs (root only; skipped where mounting is not permitted)."""
    mount = tmp_path / "disk"
    mount.mkdir()
    made = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(mount)], check=False, capture_output=True
    )
    if made.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {made.stderr.decode().strip()}")
    yield mount
    subprocess.run(["umount", str(mount)], check=False)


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


def invoke_rollo(args: Sequence[str], *, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    """``rollo ARGS`` in this process, through click's CliRunner: for error paths, which need no
    process of their own (a subprocess pays the interpreter's start and the imports). The same
    answer as :func:`run_rollo`: exit code, stdout, stderr."""
    from click.testing import CliRunner

    from rollo.cli.main import cli

    runner = CliRunner()
    with contextlib.chdir(cwd or _scratch_folder()):
        result = runner.invoke(cli, list(args), env={"DISPLAY": None, "WAYLAND_DISPLAY": None}, prog_name="rollo")
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return subprocess.CompletedProcess(["rollo", *args], result.exit_code, result.stdout, result.stderr)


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


#: What a test gives ``--listen``: any free port, bound by the command and read back from its
#: ready line (``port_in``), so no other program can take it between a probe and the bind.
LISTEN_ANY = "127.0.0.1:0"


def port_in(line: str) -> int:
    """The port of the first ``127.0.0.1:PORT`` in a command's ready line (or ready file)."""
    match = re.search(r"127\.0\.0\.1:(\d+)", line)
    assert match is not None, f"no 127.0.0.1:PORT in {line!r}"
    return int(match.group(1))


def free_udp_port() -> int:
    """A port free now, for what a test itself binds or names as a robot (its receiver is gone
    by then: nothing listens there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


#: /proc/net/tcp's state of a listening socket.
TCP_LISTEN = "0A"


def udp_sockets_of(pid: int) -> list[tuple[str, int]]:
    """The local (address, port) of a process's IPv4 UDP sockets."""
    return inet_sockets_of(pid, "udp")


def inet_sockets_of(pid: int, table: str, state: str | None = None) -> list[tuple[str, int]]:
    """The local (address, port) of a process's IPv4 sockets in /proc/net/``table`` (udp, tcp),
    in ``state`` if given (e.g. :data:`TCP_LISTEN`): its fds' inodes looked up there."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        with contextlib.suppress(OSError):
            target = os.readlink(fd)
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    found = []
    for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
        fields = line.split()
        if fields[9] in inodes and (state is None or fields[3] == state):
            address, port = fields[1].split(":")
            found.append((".".join(str(b) for b in reversed(bytes.fromhex(address))), int(port, 16)))
    return found


def udp_ports_of(pid: int) -> set[int]:
    """The local ports of a process's IPv4 UDP sockets."""
    return {port for _, port in udp_sockets_of(pid)}


def marked_env() -> tuple[dict[str, str], str]:
    """The environment of a command a test starts, with a mark of the test's own: the command's
    processes, and every one they start, carry it (see :func:`processes_marked`)."""
    mark = uuid.uuid4().hex
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["ROLLO_TEST_MARK"] = mark
    return env, mark


def processes_marked(mark: str) -> list[int]:
    """Live processes (not zombies) whose environment carries ``mark``: what a command left."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / "environ").read_bytes()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if f"ROLLO_TEST_MARK={mark}".encode() in environ and state != "Z":
            found.append(int(entry.name))
    return found

"""A viewer in any browser: Rerun's viewer binary serving its web viewer over HTTP and a gRPC
proxy the run streams to (``--serve-web [HOST:]PORT``), or recordings (``rollo view --web``).

Rerun's Python ``serve_grpc``/``serve_web_viewer`` bind every interface and take no address, so
the binary is run with ``--bind``: loopback unless the user names another address. The web
viewer listens on PORT and the stream on PORT + 1 (any free ports for 0); the URL printed opens
the one with the other. The server dies with the command.
"""

from __future__ import annotations

import contextlib
import importlib.util
import os
import re
import select
import shutil
import socket
import subprocess
import threading
import time
import urllib.parse
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from rollo.errors import EndpointError, Interrupted, RecordingError
from rollo.io.link import LOOPBACK_HOST, Endpoint, is_loopback, parse_endpoint
from rollo.process import die_with_parent

#: The server has this long to say it listens (s): a bound, not a timing.
READY_TIMEOUT_S = 30.0
#: How long a server asked to stop has before it is killed (s).
STOP_WAIT_S = 5.0
#: What the binary says once each server listens (Rerun 0.41's log lines).
_WEB_READY = re.compile(r"Hosting a web-viewer at http://(?P<host>\S+?):(?P<port>\d+)")
_GRPC_READY = re.compile(r"Listening for gRPC connections on (?P<host>\S+?):(?P<port>\d+)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def parse_serve_web(text: str) -> Endpoint:
    """``PORT`` (loopback) or ``HOST:PORT`` (``[V6]:PORT``) where the web viewer listens."""
    text = text.strip()
    if text.isdigit():
        text = f"{LOOPBACK_HOST}:{text}"
    endpoint = parse_endpoint(text, -1, listening=True)
    if endpoint.port < 0:
        raise EndpointError(f"bad --serve-web {text!r}: expected [HOST:]PORT")
    if endpoint.port == 65535:
        raise EndpointError(f"bad --serve-web {text!r}: the stream takes the port after it")
    return endpoint


def exposure_warning(bind: Endpoint) -> str | None:
    """The one-line warning for an address others can reach (None on loopback)."""
    try:
        if is_loopback(bind.host):
            return None
    except ValueError:
        pass  # a host name: reachable as whatever it resolves to
    return (
        f"warning: the web viewer listens on {bind.host} (ports {bind.port or 'any'} and the next): anyone who can"
        " reach this machine on that network can watch the run"
    )


def rerun_executable() -> str:
    """Rerun's viewer binary itself: rerun-sdk's ``rerun`` script is a Python wrapper that runs it
    as a child, which a stopped wrapper would leave running (with the ports)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        binary = Path(spec.origin).parent / "rerun"
        if binary.is_file():
            return str(binary)
    found = shutil.which("rerun")
    if found is None:
        raise RecordingError("the rerun viewer binary is not installed (it comes with rerun-sdk)")
    return found


@dataclass(frozen=True, slots=True)
class Served:
    """Where a started server listens."""

    bind: Endpoint
    web_port: int
    grpc_port: int

    @property
    def _shown_host(self) -> str:
        host = self.bind.host
        if host in ("0.0.0.0", "::"):
            return socket.gethostname()
        return f"[{host}]" if ":" in host else host

    @property
    def url(self) -> str:
        """The page to open: the web viewer, connected to the stream."""
        host = self._shown_host
        stream = f"rerun+http://{host}:{self.grpc_port}/proxy"
        return f"http://{host}:{self.web_port}/?url={urllib.parse.quote(stream, safe='')}"

    @property
    def connect_url(self) -> str:
        """Where this machine streams a run to (loopback when the server takes every interface)."""
        host = self.bind.host
        local = LOOPBACK_HOST if host in ("0.0.0.0", "::") else (f"[{host}]" if ":" in host else host)
        return f"rerun+http://{local}:{self.grpc_port}/proxy"


class WebViewer:
    """Rerun's binary serving the web viewer and a gRPC proxy on ``bind`` (and ``files``)."""

    def __init__(self, bind: Endpoint, files: Sequence[Path] = ()) -> None:
        grpc_port = bind.port + 1 if bind.port else 0
        command = [
            rerun_executable(), "--serve-web", "--bind", bind.host,
            "--web-viewer-port", str(bind.port), "--port", str(grpc_port), *map(str, files),
        ]  # fmt: skip
        # the ready lines are the binary's INFO log (rollo's own RUST_LOG keeps Rerun at warnings)
        env = dict(os.environ, RUST_LOG="warn,re_sdk::web_viewer=info,re_grpc_server=info")
        try:
            self._process = subprocess.Popen(
                command,
                env=env,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                preexec_fn=die_with_parent,  # noqa: PLW1509 - before any thread of ours starts
            )
        except OSError as exc:
            raise RecordingError(f"cannot start the web viewer {command[0]}: {exc.strerror or exc}") from None
        self._said: deque[str] = deque(maxlen=20)
        self._partial = b""
        try:
            self.served = self._wait_ready(bind)
        except BaseException:
            self.close()
            raise
        # the server's log is read to its end, or a full pipe would stop it
        threading.Thread(target=self._drain, name="rollo-web-viewer-log", daemon=True).start()

    def _lines(self, until: float) -> list[str]:
        """The whole lines the server has written by ``until`` (its own reads: a buffered
        readline would hide a second line from select)."""
        assert self._process.stderr is not None
        fd = self._process.stderr.fileno()
        ready, _, _ = select.select([fd], [], [], max(0.0, until - time.monotonic()))
        if not ready:
            return []
        chunk = os.read(fd, 65536)
        if not chunk:
            return []
        self._partial += chunk
        *whole, self._partial = self._partial.split(b"\n")
        lines = [_ANSI.sub("", line.decode(errors="replace")).strip() for line in whole]
        self._said.extend(lines)
        return lines

    def _wait_ready(self, bind: Endpoint) -> Served:
        deadline = time.monotonic() + READY_TIMEOUT_S
        web = grpc = None
        while web is None or grpc is None:
            if time.monotonic() > deadline:
                raise RecordingError(f"the web viewer said nothing of listening in {READY_TIMEOUT_S:g} s")
            for line in self._lines(deadline):
                if (found := _WEB_READY.search(line)) is not None:
                    web = int(found["port"])
                if (found := _GRPC_READY.search(line)) is not None:
                    grpc = int(found["port"])
            if self._process.poll() is not None and (web is None or grpc is None):
                last = next((line for line in reversed(self._said) if line), "no output")
                raise RecordingError(f"the web viewer on {bind} did not start: {last}")
        return Served(bind, web, grpc)

    def _drain(self) -> None:
        assert self._process.stderr is not None
        fd = self._process.stderr.fileno()
        with contextlib.suppress(OSError):
            while chunk := os.read(fd, 65536):
                self._said.append(_ANSI.sub("", chunk.decode(errors="replace")).strip()[-500:])

    @property
    def pid(self) -> int:
        return self._process.pid

    @property
    def running(self) -> bool:
        return self._process.poll() is None

    def close(self) -> None:
        """Stop the server (killed if it has not gone in :data:`STOP_WAIT_S`)."""
        if self._process.poll() is None:
            self._process.terminate()
            try:
                self._process.wait(timeout=STOP_WAIT_S)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()


#: The servers this command started: they serve until the command ends (and, once a run is
#: over, until Ctrl-C: its viewers may not have opened the page yet).
_SERVING: list[WebViewer] = []


def start_serving(bind: Endpoint, files: Sequence[Path] = ()) -> Served:
    """A server for this command (stopped by :func:`stop_serving`)."""
    viewer = WebViewer(bind, files)
    _SERVING.append(viewer)
    return viewer.served


def serving() -> list[Served]:
    return [viewer.served for viewer in _SERVING]


def serve_until_interrupted(report: Callable[[str], None]) -> None:
    """Keep serving what the command served until Ctrl-C (or SIGTERM, SIGHUP): its end."""
    for served in serving():
        report(f"serving {served.url} until Ctrl-C")
    with contextlib.suppress(Interrupted, KeyboardInterrupt):
        while all(viewer.running for viewer in _SERVING):
            time.sleep(0.5)
    stop_serving()


def stop_serving() -> None:
    while _SERVING:
        _SERVING.pop().close()


__all__ = [
    "Served",
    "WebViewer",
    "exposure_warning",
    "parse_serve_web",
    "rerun_executable",
    "serve_until_interrupted",
    "serving",
    "start_serving",
    "stop_serving",
]

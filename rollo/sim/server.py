"""The simulated robot on the network: a UDP port that speaks Rollo's 3-byte protocol.

:class:`DatagramServer` is the socket. :class:`SimHarness` runs a :class:`SimulatedRollo`
behind it, either on a :class:`~rollo.io.clock.VirtualClock` (driven by the clock's advance hook,
deterministic) or on the wall clock (a background thread).
"""

from __future__ import annotations

import select
import threading
import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import dataclass

from rollo.errors import MalformedDatagramError, UnsafeTargetError
from rollo.io.clock import Clock, VirtualClock
from rollo.io.link import COMMAND_RECEIVE_BUFFER_BYTES, MAX_BATCH, Endpoint, bind_udp, bound_endpoint, drain
from rollo.sim.robot import SimSamples, SimulatedRollo

#: How long the virtual-clock harness waits for a datagram known to be in flight (s).
IN_FLIGHT_TIMEOUT_S = 1.0
MAX_DATAGRAM_BYTES = 2048


@dataclass(frozen=True, slots=True)
class Received:
    """A datagram as the simulated robot saw it."""

    t_s: float
    datagram: bytes
    sender: str
    error: str | None = None  # set when the robot ignored it as malformed


class DatagramServer:
    """A bound UDP socket; :meth:`receive` returns what has arrived."""

    def __init__(self, endpoint: Endpoint) -> None:
        try:  # the simulated robot is a local service: loopback only
            self._socket = bind_udp(endpoint, loopback_only=True, receive_buffer_bytes=COMMAND_RECEIVE_BUFFER_BYTES)
        except UnsafeTargetError:
            raise UnsafeTargetError(f"the simulator listens on loopback only, not {endpoint}") from None
        self.received = 0

    @property
    def endpoint(self) -> Endpoint:
        return bound_endpoint(self._socket)

    def receive(self, timeout_s: float = 0.0) -> list[tuple[bytes, str]]:
        """What is queued (at most :data:`MAX_BATCH`: under a flood the robot's integration step
        still comes on time), waiting up to ``timeout_s`` for the first datagram."""
        ready, _, _ = select.select([self._socket], [], [], max(0.0, timeout_s))
        out: list[tuple[bytes, str]] = []
        if not ready:
            return out
        for data, sender in drain(self._socket, MAX_DATAGRAM_BYTES, MAX_BATCH):
            self.received += 1
            out.append((data, f"{sender[0]}:{sender[1]}"))
        return out

    def close(self) -> None:
        self._socket.close()


class SimHarness:
    """A simulated robot behind a datagram server, on a virtual or the wall clock."""

    def __init__(
        self,
        robot: SimulatedRollo,
        server: DatagramServer,
        *,
        on_samples: Callable[[SimSamples], None] | None = None,
        on_datagram: Callable[[Received], None] | None = None,
    ) -> None:
        self.robot = robot
        self.server = server
        self._on_samples = on_samples
        self._on_datagram = on_datagram
        self._expected: Callable[[], int] | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self.ignored = 0

    # --- shared ---------------------------------------------------------------------------

    def _apply(self, batch: list[tuple[bytes, str]], t_s: float) -> None:
        for data, sender in batch:
            error = None
            try:
                self.robot.command(data)
            except MalformedDatagramError as exc:
                error = str(exc)
                self.ignored += 1
            if self._on_datagram is not None:
                self._on_datagram(Received(t_s, data, sender, error))

    def _advance(self, t_s: float) -> None:
        samples = self.robot.advance_to(t_s)
        if self._on_samples is not None and len(samples.truth):
            self._on_samples(samples)

    # --- virtual clock --------------------------------------------------------------------

    def attach(self, clock: VirtualClock, expected_datagrams: Callable[[], int]) -> None:
        """Drive the robot from ``clock``: before each advance, take every datagram sent so far
        (``expected_datagrams()`` says how many; loopback delivers them at once) at the current
        time, then integrate to the target."""
        self._expected = expected_datagrams
        self._advance(clock.now_s())
        clock.on_advance(self._virtual_advance)

    def _drain_expected(self) -> list[tuple[bytes, str]]:
        batch = self.server.receive(0.0)
        expected = self._expected() if self._expected else 0
        deadline = time.monotonic() + IN_FLIGHT_TIMEOUT_S
        while self.server.received < expected and time.monotonic() < deadline:
            batch += self.server.receive(0.01)
        return batch

    def _virtual_advance(self, target_s: float) -> None:
        self._apply(self._drain_expected(), self.robot.t_s)
        self._advance(target_s)

    def settle(self, t_s: float) -> None:
        """Take what is still in flight and integrate up to ``t_s`` (end of a virtual run)."""
        self._virtual_advance(t_s)

    # --- wall clock -----------------------------------------------------------------------

    def start(self, clock: Clock) -> None:
        """Run on the wall clock in a background thread until :meth:`stop`."""
        self._advance(clock.now_s())
        self._thread = threading.Thread(target=self._run, args=(clock,), name="rollo-sim", daemon=True)
        self._thread.start()

    def run(
        self,
        clock: Clock,
        until_s: float | None = None,
        critical: Callable[[], AbstractContextManager[None]] | None = None,
    ) -> None:
        """Run on the wall clock in this thread until ``until_s`` or :meth:`stop`. ``critical``
        (a signal guard's) makes each receive-and-apply step whole, so a signal never drops a
        datagram that was already taken off the socket."""
        self._advance(clock.now_s())
        self._run(clock, until_s, critical)

    def _run(
        self,
        clock: Clock,
        until_s: float | None = None,
        critical: Callable[[], AbstractContextManager[None]] | None = None,
    ) -> None:
        step_s = self.robot.step_s
        while not self._stop.is_set():
            now = clock.now_s()
            if until_s is not None and now >= until_s:
                break
            timeout = step_s if until_s is None else min(step_s, until_s - now)
            with critical() if critical is not None else nullcontext():
                batch = self.server.receive(timeout)
                now = clock.now_s()
                with self._lock:
                    self._advance(now)
                    self._apply(batch, now)

    # --- a Motive stand-in's pacing (rollo.sim.natnet_server.SampleSource) ---------------------

    def next_sample_s(self) -> float:
        """When the robot's next mocap sample is taken."""
        return self.robot.next_sample_s

    def catch_up(self, t_s: float) -> None:
        """Move the robot to ``t_s`` now (from another thread: a stand-in whose frame is due),
        its samples out as every advance's are."""
        with self._lock:
            if t_s > self.robot.t_s:
                self._advance(t_s)

    def stop(self, clock: Clock | None = None) -> None:
        """Stop the background thread and take the last datagrams (e.g. the final stop burst)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if clock is not None:
            now = clock.now_s()
            batch = self.server.receive(0.0)
            with self._lock:
                self._advance(now)
                self._apply(batch, now)

"""The estimate out over UDP: the publisher a live run sends its filter's rows with, and a reader.

Safety: the publisher sends only where the user's ``--publish udp://HOST:PORT`` says, loopback
when no host is given. It never waits: its socket does not block, and a datagram the kernel
cannot take now is dropped and counted (the filter's thread, or on a virtual clock the
driver's, sends it).
"""

from __future__ import annotations

from collections.abc import Iterator

from rollo.errors import EndpointError
from rollo.filter.types import FilterResult
from rollo.io.link import (
    LOOPBACK_HOST,
    Endpoint,
    bind_udp,
    bound_endpoint,
    parse_endpoint,
    resolve,
    route_bound_socket,
)
from rollo.publish.schema import SIZE, Estimate, decode, encode_rows

#: ``--publish``'s scheme.
SCHEME = "udp://"
#: The port when ``--publish udp://HOST`` names none.
DEFAULT_PUBLISH_PORT = 9930


def parse_publish_url(text: str) -> Endpoint:
    """``udp://HOST[:PORT]`` or ``udp://:PORT`` (loopback) → where the estimates go."""
    if not text.startswith(SCHEME):
        raise EndpointError(f"bad --publish {text!r}: expected udp://HOST:PORT (or udp://:PORT for loopback)")
    rest = text[len(SCHEME) :].rstrip("/")
    if rest.startswith(":") and rest.count(":") == 1:
        rest = LOOPBACK_HOST + rest
    if not rest:
        rest = LOOPBACK_HOST
    return parse_endpoint(rest, DEFAULT_PUBLISH_PORT)


class EstimatePublisher:
    """Sends a datagram per filter row to one endpoint; ``sent`` and ``dropped`` count them.
    Called from one thread at a time (where the filter's rows are made)."""

    def __init__(self, endpoint: Endpoint) -> None:
        family, address = resolve(endpoint)
        self.endpoint = endpoint
        self.address = address
        self.sent = 0
        self.dropped = 0
        self._seq = 0
        self._mocap_stamp_s: float | None = None
        self._socket = route_bound_socket(family, address)
        self._socket.setblocking(False)

    def __str__(self) -> str:
        return f"{SCHEME}{self.endpoint}"

    def rows(self, rows: FilterResult) -> None:
        """One datagram per row, in order."""
        encoded = encode_rows(rows, self._seq, self._mocap_stamp_s)
        self._seq, self._mocap_stamp_s = encoded.next_seq, encoded.mocap_stamp_s
        send, address = self._socket.sendto, self.address
        for datagram in encoded.datagrams:
            try:
                send(datagram, address)
            except OSError:  # a full buffer, no listener's ICMP, a route gone: never wait, never fail
                self.dropped += 1
            else:
                self.sent += 1

    def close(self) -> None:
        self._socket.close()


class EstimateReader:
    """Receives estimate datagrams on ``endpoint`` (``127.0.0.1:0``: any free loopback port, in
    :attr:`endpoint`); what is not an estimate is skipped and counted in ``skipped``."""

    def __init__(self, endpoint: Endpoint | None = None) -> None:
        endpoint = endpoint or Endpoint(LOOPBACK_HOST, DEFAULT_PUBLISH_PORT)
        self._socket = bind_udp(endpoint, receive_buffer_bytes=1 << 20)
        self.endpoint = bound_endpoint(self._socket)
        self.skipped = 0

    def read(self, timeout_s: float | None = None) -> Estimate | None:
        """The next estimate, or None when none came within ``timeout_s`` (None: wait for one)."""
        self._socket.settimeout(timeout_s)
        try:
            while True:
                try:
                    data = self._socket.recv(65536)
                except TimeoutError:
                    return None
                except ConnectionRefusedError:
                    continue
                try:
                    return decode(data)
                except ValueError:
                    self.skipped += 1
        finally:
            self._socket.setblocking(False)

    def __iter__(self) -> Iterator[Estimate]:
        """Every estimate as it comes (until the reader is closed or interrupted)."""
        while (estimate := self.read()) is not None:
            yield estimate

    def close(self) -> None:
        self._socket.close()

    def __enter__(self) -> EstimateReader:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


__all__ = ["DEFAULT_PUBLISH_PORT", "SCHEME", "SIZE", "EstimatePublisher", "EstimateReader", "parse_publish_url"]

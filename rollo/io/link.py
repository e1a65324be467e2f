"""The UDP robot link: datagrams to ``HOST:PORT`` over IPv4 or IPv6, nothing received back.

Safety: a link opened without ``explicit_robot`` (the user's ``--robot``) refuses any address
that is not loopback, so defaults, tests and the simulator can never reach a real robot.
"""

from __future__ import annotations

import ipaddress
import select
import socket
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from rollo.errors import EndpointError, UnsafeTargetError
from rollo.io.clock import Clock

LOOPBACK_HOST = "127.0.0.1"


@dataclass(frozen=True, slots=True)
class Endpoint:
    """A host and a UDP port as the user wrote them."""

    host: str
    port: int

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


def parse_endpoint(text: str, default_port: int, *, listening: bool = False) -> Endpoint:
    """Parse ``HOST``, ``HOST:PORT``, ``[V6]``, ``[V6]:PORT`` or a bare IPv6 address. An address
    to listen on may give port 0: any free port, told in the command's ready line."""
    text = text.strip()
    if not text:
        raise EndpointError("empty address: expected HOST[:PORT]")
    host, port_text = text, ""
    if text.startswith("["):
        close = text.find("]")
        if close < 0:
            raise EndpointError(f"bad address {text!r}: missing ']' after the IPv6 address")
        host, rest = text[1:close], text[close + 1 :]
        if rest:
            if not rest.startswith(":"):
                raise EndpointError(f"bad address {text!r}: expected [V6]:PORT")
            port_text = rest[1:]
    elif text.count(":") == 1:
        host, port_text = text.split(":")
    if not host:
        raise EndpointError(f"bad address {text!r}: no host")
    port = default_port
    if port_text:
        lowest = 0 if listening else 1
        if not port_text.isdigit() or not lowest <= int(port_text) < 65536:
            raise EndpointError(f"bad port {port_text!r} in {text!r}: expected {lowest}..65535")
        port = int(port_text)
    return Endpoint(host, port)


def resolve(endpoint: Endpoint) -> tuple[socket.AddressFamily, tuple[str, int] | tuple[str, int, int, int]]:
    """Address family and socket address of an endpoint (first UDP result of getaddrinfo)."""
    try:
        infos = socket.getaddrinfo(endpoint.host, endpoint.port, type=socket.SOCK_DGRAM)
    except (socket.gaierror, UnicodeError) as exc:
        raise EndpointError(f"cannot resolve host {endpoint.host!r}: {exc}") from None
    family, _, _, _, address = infos[0]
    return family, address  # type: ignore[return-value]


def route_source(family: socket.AddressFamily, address: tuple[str, int] | tuple[str, int, int, int]) -> str:
    """The local address the route to ``address`` leaves from (a connected UDP socket says it;
    nothing is sent)."""
    probe = socket.socket(family, socket.SOCK_DGRAM)
    try:
        probe.connect(address)
        return str(probe.getsockname()[0])
    except OSError as exc:
        raise EndpointError(f"no route to {address[0]}: {exc.strerror or exc}") from None
    finally:
        probe.close()


def ip_of(address: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address:
    """An IP address without its zone (``%wlan0``), an IPv4-mapped IPv6 one as its IPv4;
    ValueError when it is not an address."""
    ip = ipaddress.ip_address(address.split("%", maxsplit=1)[0])
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped
    return ip


def is_loopback(address: str) -> bool:
    """True for 127.0.0.0/8 and ::1 (and IPv4-mapped loopback)."""
    return ip_of(address).is_loopback


def route_bound_socket(
    family: socket.AddressFamily, address: tuple[str, int] | tuple[str, int, int, int]
) -> socket.socket:
    """A UDP socket bound where the route to ``address`` leaves, not on every interface (0.0.0.0,
    which a first sendto would bind): nothing can reach it from another network."""
    sock = socket.socket(family, socket.SOCK_DGRAM)
    try:
        sock.bind((route_source(family, address), 0))
    except BaseException:
        sock.close()
        raise
    return sock


class UdpLink:
    """Sends datagrams to one endpoint. Counts what it sent."""

    def __init__(self, endpoint: Endpoint, *, explicit_robot: bool = False) -> None:
        family, address = resolve(endpoint)
        if not explicit_robot and not is_loopback(address[0]):
            raise UnsafeTargetError(f"refusing to send to {endpoint} ({address[0]}): not loopback and no --robot given")
        self.endpoint = endpoint
        self.address = address
        self.sent = 0
        self._socket = route_bound_socket(family, address)

    def send(self, datagram: bytes) -> None:
        """Send one datagram."""
        self._socket.sendto(datagram, self.address)
        self.sent += 1

    def close(self) -> None:
        self._socket.close()

    def __enter__(self) -> UdpLink:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()


def bind_udp(
    endpoint: Endpoint,
    *,
    loopback_only: bool = False,
    receive_buffer_bytes: int | None = None,
    reuse_address: bool = False,
) -> socket.socket:
    """A non-blocking UDP socket bound to ``endpoint`` (a clear error when it cannot be);
    ``reuse_address``: other sockets that ask for it may bind the same port (multicast
    listeners on the host of a multicast sender)."""
    family, address = resolve(endpoint)
    if loopback_only and not is_loopback(address[0]):
        raise UnsafeTargetError(f"listens on loopback only, not {endpoint}")
    sock = socket.socket(family, socket.SOCK_DGRAM)
    if receive_buffer_bytes is not None:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, receive_buffer_bytes)
    if reuse_address:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise EndpointError(f"cannot listen on {endpoint}: {exc.strerror or exc}") from None
    sock.setblocking(False)
    return sock


#: At most this many datagrams are taken off a socket at once: under a flood the loop still gets
#: back to its tick (the kernel drops what a small receive buffer cannot hold).
MAX_BATCH = 256
#: Receive buffer of the command ports: a flood is shed by the kernel, so the newest command is
#: never behind more than a few hundred old ones.
COMMAND_RECEIVE_BUFFER_BYTES = 64 * 1024


def drain(sock: socket.socket, max_bytes: int, limit: int | None = None) -> list[tuple[bytes, Any]]:
    """The datagrams queued on a non-blocking socket (at most ``limit``), with their senders'
    addresses. A "port unreachable" report of an earlier send (ConnectionRefusedError on Linux)
    is not a datagram: it is skipped."""
    out: list[tuple[bytes, Any]] = []
    while limit is None or len(out) < limit:
        try:
            data, sender = sock.recvfrom(max_bytes)
        except BlockingIOError:
            return out
        except ConnectionRefusedError:
            continue
        out.append((data, sender))
    return out


def bound_endpoint(sock: socket.socket) -> Endpoint:
    host, port = sock.getsockname()[:2]
    return Endpoint(host, port)


def wait_readable(clock: Clock, fds: Sequence[int], until_s: float) -> list[int]:
    """Wait on the wall clock until one of ``fds`` is readable or ``until_s``; return the ready ones."""
    timeout = max(0.0, until_s - clock.now_s())
    if not fds:
        clock.sleep_until(until_s)
        return []
    ready, _, _ = select.select(list(fds), [], [], timeout)
    return list(ready)

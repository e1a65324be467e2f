"""The UDP link: real datagrams to loopback over IPv4 and IPv6, nothing elsewhere by default."""

from __future__ import annotations

import socket

import pytest

from rollo.errors import EndpointError, UnsafeTargetError
from rollo.io.link import Endpoint, UdpLink, is_loopback, parse_endpoint
from rollo.robot.protocol import STOP


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("127.0.0.1", Endpoint("127.0.0.1", 900)),
        ("127.0.0.1:9000", Endpoint("127.0.0.1", 9000)),
        ("localhost:5", Endpoint("localhost", 5)),
        ("::1", Endpoint("::1", 900)),
        ("[::1]", Endpoint("::1", 900)),
        ("[::1]:9001", Endpoint("::1", 9001)),
        ("192.168.0.120", Endpoint("192.168.0.120", 900)),
    ],
)
def test_parse_endpoint(text: str, expected: Endpoint) -> None:
    assert parse_endpoint(text, 900) == expected


@pytest.mark.parametrize("text", ["", ":900", "host:0", "host:70000", "host:abc", "[::1", "[::1]x"])
def test_parse_endpoint_rejects(text: str) -> None:
    with pytest.raises(EndpointError):
        parse_endpoint(text, 900)


def test_endpoint_str() -> None:
    assert str(Endpoint("::1", 9)) == "[::1]:9"
    assert str(Endpoint("127.0.0.1", 9)) == "127.0.0.1:9"


def test_loopback() -> None:
    assert is_loopback("127.0.0.1")
    assert is_loopback("127.3.2.1")
    assert is_loopback("::1")
    assert is_loopback("::ffff:127.0.0.1")
    assert not is_loopback("192.168.0.120")
    assert not is_loopback("10.0.0.1")


def test_sends_over_ipv4() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(2.0)
        with UdpLink(Endpoint("127.0.0.1", rx.getsockname()[1])) as link:
            link.send(STOP)
            assert link.sent == 1
        assert rx.recv(16) == b"\x7b\x50\x10"


def test_sends_over_ipv6() -> None:
    if not socket.has_ipv6:
        pytest.skip("no IPv6 on this machine")
    try:
        rx = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
        rx.bind(("::1", 0))
    except OSError as exc:
        pytest.skip(f"no IPv6 loopback: {exc}")
    with rx:
        rx.settimeout(2.0)
        with UdpLink(parse_endpoint(f"[::1]:{rx.getsockname()[1]}", 900)) as link:
            link.send(bytes.fromhex("7C 55 11"))
        assert rx.recv(16) == bytes.fromhex("7C 55 11")


def test_refuses_non_loopback_without_robot() -> None:
    # Nothing is sent: the check happens before the socket exists (no DNS for a literal address).
    with pytest.raises(UnsafeTargetError, match="no --robot given"):
        UdpLink(Endpoint("192.168.0.120", 900))


def test_unresolvable_host_is_a_clear_error() -> None:
    # "no..such-host" has an empty label: rejected locally, no DNS query leaves the machine.
    with pytest.raises(EndpointError, match=r"cannot resolve host 'no\.\.such-host'"):
        UdpLink(Endpoint("no..such-host", 900), explicit_robot=True)

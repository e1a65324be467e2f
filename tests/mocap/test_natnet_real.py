"""The NatNet decoder on real Motive 2.1 packets, checked against the official client's printout."""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass
from decimal import ROUND_HALF_UP, Decimal

import numpy as np
import pytest

from rollo.mocap.natnet import (
    NAT_CONNECT,
    NAT_DISCOVERY,
    NAT_ECHOREQUEST,
    NAT_ECHORESPONSE,
    NAT_REQUEST_MODELDEF,
    Frame,
    ModelDefinitions,
    NatNetError,
    RigidBodyDescription,
    ServerInfo,
    decode_packet,
)
from tests.conftest import DATASETS

FOLDER = DATASETS / "NatNet_real_packets_python_natnet"
pytestmark = pytest.mark.skipif(not FOLDER.is_dir(), reason=f"real NatNet packets not found at {FOLDER}")
V3 = (3, 0)
CLOCK_HZ = 3312787


def packet(name: str) -> bytes:
    return (FOLDER / name).read_bytes()


def test_server_info_decodes_to_the_connection_motive_announced() -> None:
    info = decode_packet(packet("serverinfo_packet_v3.bin")).body
    assert info == ServerInfo("Motive", (2, 1, 0, 0), (3, 0, 0, 0), CLOCK_HZ, 1511, True, "239.255.42.99")


def test_model_definitions_decode_to_the_printed_descriptions() -> None:
    # printout: "Received 3 Data Descriptions": RigidBody RaceQuad ID 2 parent -1; MarkerSets RaceQuad, all
    definitions = decode_packet(packet("modeldef_packet_v3.bin"), V3).body
    assert definitions == ModelDefinitions((RigidBodyDescription(2, "RaceQuad", -1),), ("RaceQuad", "all"))


def test_frame_decodes_to_the_expected_values() -> None:
    frame = decode_packet(packet("mocapframe_packet_v3.bin"), V3).body
    assert isinstance(frame, Frame)
    assert frame.frame_number == 162734
    (body,) = frame.rigid_bodies
    assert body.id == 2 and body.tracking_valid
    # docs/natnet.md's figures are the float32 values to their last printed digit
    assert body.position == pytest.approx((0.1744466, 1.4471314, -0.7343040), abs=5e-8)
    assert body.orientation == pytest.approx((-0.05459423, 0.5099482, 0.04370357, -0.8573577), abs=5e-8)
    assert body.mean_error_m == pytest.approx(0.0005152203, abs=5e-11)
    assert frame.timestamp_s == pytest.approx(1356.1167, abs=5e-5)
    assert (frame.mid_exposure_ticks, frame.data_received_ticks, frame.transmit_ticks) == (
        1416497730518,
        1416497745808,
        1416497748722,
    )
    # the printout of this frame: software latency 0.88 ms, system latency 5.50 ms
    assert f"{(frame.transmit_ticks - frame.data_received_ticks) / CLOCK_HZ * 1e3:.2f}" == "0.88"
    assert f"{(frame.transmit_ticks - frame.mid_exposure_ticks) / CLOCK_HZ * 1e3:.2f}" == "5.50"


def test_frame_with_occluded_markers_keeps_its_rigid_body() -> None:
    frame = decode_packet(packet("mocapframe_packet_occluded_v3.bin"), V3).body
    assert isinstance(frame, Frame)
    assert frame.frame_number == 269007
    (body,) = frame.rigid_bodies
    assert body.id == 7 and body.tracking_valid
    assert body.position == pytest.approx((-0.15413156, 0.28294480, 0.47066432), abs=1e-7)


@pytest.mark.parametrize(
    ("name", "message_id", "payload_bytes"),
    [
        ("connect_packet_v3.bin", NAT_CONNECT, 264),
        ("discovery_packet_v3.bin", NAT_DISCOVERY, 264),
        ("echorequest_packet_v3.bin", NAT_ECHOREQUEST, 8),
        ("echoresponse_packet_v3.bin", NAT_ECHORESPONSE, 16),
        ("requestmodeldef_packet_v3.bin", NAT_REQUEST_MODELDEF, 0),
    ],
)
def test_requests_decode_to_their_message(name: str, message_id: int, payload_bytes: int) -> None:
    decoded = decode_packet(packet(name))
    assert decoded.message_id == message_id
    assert isinstance(decoded.body, bytes) and len(decoded.body) == payload_bytes


def test_every_truncation_of_a_real_frame_is_a_clear_error() -> None:
    whole = packet("mocapframe_packet_v3.bin")
    for length in range(len(whole) - 6):  # the last 6 bytes are params and the end tag
        with pytest.raises(NatNetError, match="truncated"):
            decode_packet(whole[:length], V3)


def test_garbled_counts_and_unknown_ids_are_clear_errors() -> None:
    whole = bytearray(packet("mocapframe_packet_v3.bin"))
    # the marker set count is the int32 after the frame number
    whole[8:12] = struct.pack("<i", 10_000)
    with pytest.raises(NatNetError, match="garbled frame of data: marker set count 10000"):
        decode_packet(bytes(whole), V3)
    with pytest.raises(NatNetError, match="unknown NatNet message id 77"):
        decode_packet(struct.pack("<HH", 77, 2) + b"\0\0")
    with pytest.raises(NatNetError, match=r"NatNet 2\.9 is not supported"):
        decode_packet(packet("mocapframe_packet_v3.bin"), (2, 9))


# --- the capture, against the official SampleClient's printout ----------------------------------


def c2(value: float) -> str:
    """``%.2f`` as the SampleClient (Windows, MSVC) prints it: from 17 significant digits, ties
    away from zero (1356.125 → 1356.13, and 1356.17499999999995 → 1356.18)."""
    return str(Decimal(f"{value:.17g}").quantize(Decimal("0.01"), rounding=ROUND_HALF_UP))


@dataclass
class Printed:
    frame: int
    lines: list[str]


def printed_frames() -> dict[int, Printed]:
    frames: dict[int, Printed] = {}
    current: Printed | None = None
    for line in (FOLDER / "SampleClient_output.txt").read_text().splitlines():
        match = re.match(r"FrameID : (\d+)$", line)
        if match:
            current = Printed(int(match.group(1)), [])
            frames[current.frame] = current
        elif current is not None:
            current.lines.append(line)
    return frames


def capture_frames() -> list[tuple[float, Frame]]:
    dpkt = pytest.importorskip("dpkt")
    out = []
    with (FOLDER / "traffic.pcapng").open("rb") as handle:
        for t_s, raw in dpkt.pcapng.Reader(handle):
            ip = dpkt.ethernet.Ethernet(raw).data
            if not isinstance(ip, dpkt.ip.IP) or not isinstance(ip.data, dpkt.udp.UDP):
                continue
            data = bytes(ip.data.data)
            if struct.unpack_from("<H", data)[0] == 7:
                decoded = decode_packet(data, V3).body
                assert isinstance(decoded, Frame)
                out.append((float(t_s), decoded))
    return out


def test_all_518_frames_of_the_capture_decode_in_order_at_120_hz() -> None:
    frames = capture_frames()
    assert len(frames) == 518
    numbers = [frame.frame_number for _, frame in frames]
    assert numbers == list(range(162734, 163252))
    motive_t = np.array([frame.timestamp_s for _, frame in frames])
    assert np.allclose(np.diff(motive_t), 1 / 120, atol=1e-9)
    exposure = np.array([frame.mid_exposure_ticks for _, frame in frames]) / CLOCK_HZ
    assert np.diff(exposure).mean() == pytest.approx(1 / 120, rel=1e-4)
    captured = np.array([t for t, _ in frames])
    assert (len(frames) - 1) / (captured[-1] - captured[0]) == pytest.approx(120.0, rel=0.01)
    assert all(frame.rigid_bodies[0].id == 2 for _, frame in frames)


def test_capture_matches_every_frame_the_official_client_printed() -> None:
    printed = printed_frames()
    assert len(printed) == 251
    by_number = {frame.frame_number: frame for _, frame in capture_frames()}
    for number, shown in printed.items():
        frame = by_number[number]
        (body,) = frame.rigid_bodies
        software = (frame.transmit_ticks - frame.data_received_ticks) / CLOCK_HZ * 1e3
        system = (frame.transmit_ticks - frame.mid_exposure_ticks) / CLOCK_HZ * 1e3
        expected = {
            f"Timestamp : {c2(frame.timestamp_s)}",
            f"Software latency : {c2(software)} milliseconds",
            f"System latency : {c2(system)} milliseconds",
            f"Rigid Body [ID={body.id}  Error={c2(body.mean_error_m)}  Valid={int(body.tracking_valid)}]",
            "\t" + "\t".join(c2(v) for v in (*body.position, *body.orientation)),
        }
        missing = expected - set(shown.lines)
        assert not missing, f"frame {number}: {missing}"

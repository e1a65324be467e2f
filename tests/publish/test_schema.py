"""The estimate datagram (issue 29, item 1): every field at the offset docs/publish.md gives, the
rows of a filter numbered and carrying the last measurement's stamp, and bad bytes refused."""

from __future__ import annotations

import itertools
import math
import re
import struct

import numpy as np
import pytest

from rollo.filter.types import FilterResult, Status
from rollo.numerics.trajectory import Trajectory
from rollo.publish.schema import (
    LAYOUT,
    MAGIC,
    SIZE,
    Estimate,
    EstimateDatagramError,
    EstimateStatus,
    decode,
    encode,
    encode_rows,
)
from tests.conftest import ROOT

DOC = ROOT / "docs" / "publish.md"
COVARIANCE = (1e-4, 2e-6, -3e-5, 2e-6, 4e-4, 5e-6, -3e-5, 5e-6, 7e-3)


def _documented_fields() -> list[tuple[int, int, str]]:
    """(offset, bytes, field) of every row of the schema's table in docs/publish.md."""
    rows = re.findall(r"^\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*`(\w+)`", DOC.read_text(), re.MULTILINE)
    return [(int(offset), int(size), name) for offset, size, name in rows]


def test_every_field_is_read_at_the_offset_the_docs_give() -> None:
    fields = _documented_fields()
    assert [name for _, _, name in fields] == [
        "magic", "version", "status", "seq", "stamp_s", "x_m", "y_m", "theta_rad", "covariance", "mocap_stamp_s",
    ]  # fmt: skip
    assert sum(size for _, size, _ in fields) == SIZE == 128
    assert all(a + size == b for (a, size, _), (b, _, _) in itertools.pairwise(fields))
    data = bytearray(SIZE)
    at = {name: offset for offset, _, name in fields}
    struct.pack_into("<4s", data, at["magic"], b"RLLO")
    struct.pack_into("<H", data, at["version"], 1)
    struct.pack_into("<H", data, at["status"], 2)
    struct.pack_into("<Q", data, at["seq"], 2**40 + 7)
    struct.pack_into("<d", data, at["stamp_s"], 1798099904.114201)
    struct.pack_into("<d", data, at["x_m"], 1.25)
    struct.pack_into("<d", data, at["y_m"], -0.5)
    struct.pack_into("<d", data, at["theta_rad"], math.pi)
    struct.pack_into("<9d", data, at["covariance"], *COVARIANCE)
    struct.pack_into("<d", data, at["mocap_stamp_s"], 1798099903.9)
    estimate = decode(bytes(data))
    assert estimate == Estimate(
        2**40 + 7, 1798099904.114201, 1.25, -0.5, math.pi, COVARIANCE, EstimateStatus.PREDICTING, 1798099903.9
    )
    assert estimate.covariance_matrix[0, 2] == -3e-5 and estimate.covariance_matrix[2, 0] == -3e-5
    assert encode(estimate) == bytes(data)
    assert f'"{LAYOUT.format}"' in DOC.read_text()  # the format the docs' reader unpacks with


def test_the_statuses_are_the_filter_s() -> None:
    assert [int(s) for s in EstimateStatus] == [0, 1, 2, 3]
    pairs = [(EstimateStatus.TRACKING, Status.UPDATE), (EstimateStatus.REJECTED, Status.REJECTED),
             (EstimateStatus.PREDICTING, Status.PREDICTION), (EstimateStatus.RESET, Status.RESET)]  # fmt: skip
    assert all(int(ours) == int(filters) for ours, filters in pairs)
    for status in EstimateStatus:
        assert f"| {int(status)} | `{status.name.lower()}`" in DOC.read_text()


def _rows(t_s: list[float], status: list[int]) -> FilterResult:
    n = len(t_s)
    pose = np.column_stack([np.arange(n) * 0.1, -np.arange(n) * 0.2, np.linspace(-3.0, 3.0, n)])
    covariance = np.array([np.array(COVARIANCE).reshape(3, 3) * (k + 1) for k in range(n)])
    accepted = np.isin(status, [Status.UPDATE, Status.RESET])
    return FilterResult(
        Trajectory(np.array(t_s), pose, covariance),
        np.zeros((n, 3)),
        np.zeros((n, 3)),
        np.zeros(n),
        accepted,
        np.array(status, dtype=np.int8),
    )


def test_rows_are_numbered_and_carry_the_last_measurement_used() -> None:
    rows = _rows([10.0, 10.04, 10.08, 11.0, 11.1, 11.2], [0, 1, 0, 2, 2, 3])
    first = encode_rows(rows.select(slice(0, 3)), 5, None)
    second = encode_rows(rows.select(slice(3, 6)), first.next_seq, first.mocap_stamp_s)
    decoded = [decode(d) for d in first.datagrams + second.datagrams]
    assert [e.seq for e in decoded] == [5, 6, 7, 8, 9, 10] and second.next_seq == 11
    assert [e.stamp_s for e in decoded] == [10.0, 10.04, 10.08, 11.0, 11.1, 11.2]
    assert [e.status.name for e in decoded] == ["TRACKING", "REJECTED", "TRACKING", "PREDICTING", "PREDICTING", "RESET"]
    # a rejected measurement is not used: the last one used is the row before it
    assert [e.mocap_stamp_s for e in decoded] == [10.0, 10.0, 10.08, 10.08, 10.08, 11.2]
    for k, e in enumerate(decoded):
        assert (e.x_m, e.y_m, e.theta_rad) == tuple(rows.x[k])
        assert e.covariance == tuple(rows.P[k].ravel())  # symmetric already


def test_no_measurement_yet_is_nan_on_the_wire_and_none_decoded() -> None:
    only = encode_rows(_rows([3.0], [2]), 0, None)
    assert only.mocap_stamp_s is None
    assert math.isnan(struct.unpack_from("<d", only.datagrams[0], 120)[0])
    assert decode(only.datagrams[0]).mocap_stamp_s is None


def test_a_later_version_is_read_as_version_one() -> None:
    datagram = encode_rows(_rows([1.0], [0]), 0, None).datagrams[0]
    later = datagram[:4] + struct.pack("<H", 2) + datagram[6:] + b"appended fields"
    estimate = decode(later)
    assert estimate.version == 2 and estimate.stamp_s == 1.0 and estimate.status is EstimateStatus.TRACKING


@pytest.mark.parametrize(
    ("data", "message"),
    [
        (b"RLLO" + bytes(60), "at least 128 bytes, got 64"),
        (b"ROS1" + bytes(124), "magic b'ROS1'"),
        (MAGIC + struct.pack("<HH", 0, 0) + bytes(120), "version 0"),
        (MAGIC + struct.pack("<HH", 1, 9) + bytes(120), "status 9"),
    ],
)
def test_what_is_not_an_estimate_is_refused(data: bytes, message: str) -> None:
    with pytest.raises(EstimateDatagramError, match=re.escape(message)):
        decode(data)

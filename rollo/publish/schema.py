"""The estimate datagram: one per row of the live filter, for other programs (pure).

Version 1 is 128 bytes, little-endian (``struct`` format ``<4sHHQ14d``): the magic ``RLLO``, the
version, the :class:`EstimateStatus`, a sequence number, the stamp (s since the epoch), x (m),
y (m), θ (rad), the 3×3 covariance row by row, and the stamp of the last mocap measurement used.
docs/publish.md is the reference (its table is checked against :data:`LAYOUT` by the tests).

A later version only appends fields and raises the version: a version-1 reader reads the first
128 bytes of any version. A stamp can come twice: a late measurement revises the estimates after
it, and the revised ones are sent again (a higher ``seq``; the latest wins).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from rollo.errors import RolloError
from rollo.filter.types import FilterResult, Status

MAGIC = b"RLLO"
VERSION = 1
#: Version 1's fields, in order (what ``struct.unpack`` returns, the covariance's nine spread).
LAYOUT = struct.Struct("<4sHHQ14d")
SIZE = LAYOUT.size


class EstimateStatus(IntEnum):
    """What the filter did at an estimate (the values of :class:`rollo.filter.types.Status`)."""

    TRACKING = Status.UPDATE  #: a mocap measurement went into it
    REJECTED = Status.REJECTED  #: the χ² gate rejected the measurement at this stamp: odometry only
    PREDICTING = Status.PREDICTION  #: no mocap for longer than the filter's timeout: odometry only
    RESET = Status.RESET  #: the filter re-started at the measurement (after rejections in a row)


class EstimateDatagramError(RolloError, ValueError):
    """Bytes that are not an estimate datagram this reader knows."""


@dataclass(frozen=True, slots=True)
class Estimate:
    """One estimate datagram, decoded."""

    seq: int
    stamp_s: float
    x_m: float
    y_m: float
    theta_rad: float
    covariance: tuple[float, ...]  # 9 values, row by row
    status: EstimateStatus
    mocap_stamp_s: float | None  # None before the first measurement
    version: int = VERSION

    @property
    def covariance_matrix(self) -> np.ndarray:
        """The covariance as a 3×3 array."""
        return np.array(self.covariance).reshape(3, 3)


def encode(estimate: Estimate) -> bytes:
    """The version-1 datagram of ``estimate``."""
    mocap = math.nan if estimate.mocap_stamp_s is None else estimate.mocap_stamp_s
    return LAYOUT.pack(
        MAGIC,
        VERSION,
        int(estimate.status),
        estimate.seq,
        estimate.stamp_s,
        estimate.x_m,
        estimate.y_m,
        estimate.theta_rad,
        *estimate.covariance,
        mocap,
    )


def decode(data: bytes) -> Estimate:
    """The estimate in ``data``; :class:`EstimateDatagramError` when it is not one."""
    if len(data) < SIZE:
        raise EstimateDatagramError(f"an estimate datagram has at least {SIZE} bytes, got {len(data)}")
    magic, version, status, seq, stamp, x, y, theta, *rest = LAYOUT.unpack_from(data)
    if magic != MAGIC:
        raise EstimateDatagramError(f"not an estimate datagram: magic {magic!r}, expected {MAGIC!r}")
    if version < VERSION:
        raise EstimateDatagramError(f"estimate datagram version {version}: the first is {VERSION}")
    try:
        kind = EstimateStatus(status)
    except ValueError:
        known = [int(s) for s in EstimateStatus]
        raise EstimateDatagramError(f"estimate datagram status {status}: not one of {known}") from None
    mocap = rest[9]
    return Estimate(seq, stamp, x, y, theta, tuple(rest[:9]), kind, None if math.isnan(mocap) else mocap, version)


@dataclass(frozen=True, slots=True)
class Encoded:
    """The datagrams of some filter rows, and where the next ones go on from."""

    datagrams: list[bytes]
    next_seq: int
    mocap_stamp_s: float | None  # the last measurement used, after these rows


def encode_rows(rows: FilterResult, first_seq: int, mocap_stamp_s: float | None) -> Encoded:
    """The datagrams of ``rows`` (in their order), numbered from ``first_seq``; ``mocap_stamp_s``
    is the last measurement used before them. A row that took its measurement (an update, a
    reset) carries its own stamp: a measurement's row is at the measurement's stamp."""
    out: list[bytes] = []
    mocap = math.nan if mocap_stamp_s is None else mocap_stamp_s
    pack = LAYOUT.pack
    # the upper triangle mirrored (as the recording keeps it): symmetric to the bit, which the
    # filter's own P is only to rounding
    upper = np.triu(rows.P)
    covariances = (upper + np.transpose(np.triu(rows.P, 1), (0, 2, 1))).reshape(len(rows), 9).tolist()
    for k, (t, (x, y, theta), status, accepted, covariance) in enumerate(
        zip(rows.t_s.tolist(), rows.x.tolist(), rows.status.tolist(), rows.accepted.tolist(), covariances, strict=True)
    ):
        if accepted:
            mocap = t
        out.append(pack(MAGIC, VERSION, status, first_seq + k, t, x, y, theta, *covariance, mocap))
    return Encoded(out, first_seq + len(out), None if math.isnan(mocap) else mocap)


__all__ = [
    "LAYOUT",
    "MAGIC",
    "SIZE",
    "VERSION",
    "Encoded",
    "Estimate",
    "EstimateDatagramError",
    "EstimateStatus",
    "decode",
    "encode",
    "encode_rows",
]

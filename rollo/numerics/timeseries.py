"""Time-stamped samples: wheel speeds with their stamps (:class:`Odometry`, the filter's
control input), and one ordering rule for every stream (the poses' type is
:class:`rollo.numerics.trajectory.Trajectory`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class OdometryLike(Protocol):
    """What the filter reads of odometry: stamps and wheel speeds as arrays."""

    @property
    def t_s(self) -> np.ndarray: ...
    @property
    def left_rad_s(self) -> np.ndarray: ...
    @property
    def right_rad_s(self) -> np.ndarray: ...


@dataclass(frozen=True, slots=True)
class Odometry:
    """Wheel speeds (rad/s) with their stamps (s), sorted."""

    t_s: np.ndarray
    left_rad_s: np.ndarray
    right_rad_s: np.ndarray


def one_per_stamp_in_order(t_s: np.ndarray) -> bool:
    """Whether the stamps strictly increase (in time order, none twice): inputs usually do, and
    then there is nothing to sort or drop."""
    t = np.asarray(t_s)
    return len(t) < 2 or bool(np.all(t[1:] > t[:-1]))


def last_per_stamp(t_s: np.ndarray) -> np.ndarray:
    """Indices that put ``t_s`` in time order (stably) and keep, of samples with the same stamp,
    the last one."""
    t = np.asarray(t_s)
    if one_per_stamp_in_order(t):
        return np.arange(len(t))
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.append(t[1:] != t[:-1], True) if len(t) else np.zeros(0, dtype=bool)
    index: np.ndarray = order[keep]
    return index


def seconds_of_ns(stamps_ns: np.ndarray) -> np.ndarray:
    """Whole-nanosecond stamps as seconds, as a recording's reader gives them back."""
    seconds: np.ndarray = np.asarray(stamps_ns).astype(np.float64) * 1e-9
    return seconds


__all__ = ["Odometry", "OdometryLike", "last_per_stamp", "one_per_stamp_in_order", "seconds_of_ns"]

"""Time-stamped samples: the two streams every part of rollo passes around, and one ordering
rule for all of them.

:class:`Odometry` is wheel speeds with their stamps (the filter's control input);
:class:`Poses` is planar poses (x, y, θ) with their stamps: mocap measurements, a logged
estimate, dead reckoning, ground truth.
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


@dataclass(frozen=True, slots=True)
class Poses:
    """Planar poses with their stamps (s): ``pose`` is (n, 3), columns x (m), y (m), θ (rad);
    ``covariance`` (n, 3, 3), when each pose says how good it is (a ROS pose with covariance)."""

    t_s: np.ndarray
    pose: np.ndarray
    covariance: np.ndarray | None = None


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


__all__ = ["Odometry", "OdometryLike", "Poses", "last_per_stamp", "one_per_stamp_in_order"]

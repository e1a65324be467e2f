"""Time-stamped samples: one ordering rule for every stream rollo reads."""

from __future__ import annotations

import numpy as np


def last_per_stamp(t_s: np.ndarray) -> np.ndarray:
    """Indices that put ``t_s`` in time order (stably) and keep, of samples with the same stamp,
    the last one."""
    order = np.argsort(t_s, kind="stable")
    t = np.asarray(t_s)[order]
    keep = np.append(t[1:] != t[:-1], True) if len(t) else np.zeros(0, dtype=bool)
    index: np.ndarray = order[keep]
    return index


__all__ = ["last_per_stamp"]

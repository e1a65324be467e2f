"""The preprocessor: mocap samples (~120 Hz) → filter measurements at ``rate_hz`` (pure).

At each publish tick (every 1/rate, from the first valid sample) it emits either the latest
valid sample (``latest``, the original's default "subsampling") or the mean of the last
``samplesize`` valid samples (``mean``), and nothing when no new valid sample came since the
previous tick. Fixed against the original: stamps are the mocap samples' own time (for a mean,
the mean of its samples' stamps), not the publish time; the first window is not scaled by 5/4;
nothing is published before the first valid sample; headings are averaged on the circle;
untracked samples are skipped. ``yaw_offset_rad`` is added to every heading, for rigid bodies
not aligned with the robot.
"""

from __future__ import annotations

from enum import StrEnum

import numpy as np

from rollo.angles import wrap_angle
from rollo.timeseries import Poses

DEFAULT_RATE_HZ = 25.0
DEFAULT_SAMPLESIZE = 4


class PreprocessMode(StrEnum):
    LATEST = "latest"  #: the latest valid sample at each tick (the original's "subsampling")
    MEAN = "mean"  #: the mean of the last ``samplesize`` valid samples


MODES = tuple(PreprocessMode)


def preprocess(
    t_s: np.ndarray,
    xyz: np.ndarray,
    valid: np.ndarray | None = None,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    mode: PreprocessMode | str = PreprocessMode.LATEST,
    samplesize: int = DEFAULT_SAMPLESIZE,
    yaw_offset_rad: float = 0.0,
) -> Poses:
    if mode not in MODES:
        raise ValueError(f"preprocessor mode must be one of {tuple(map(str, MODES))}, got {mode!r}")
    if rate_hz <= 0 or samplesize < 1:
        raise ValueError("mocap rate must be positive and samplesize at least 1")
    keep = np.ones(len(t_s), dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    keep &= np.all(np.isfinite(xyz), axis=1)
    t, pose = np.asarray(t_s)[keep], np.asarray(xyz)[keep]
    if not len(t):
        return Poses(np.zeros(0), np.zeros((0, 3)))
    order = np.argsort(t, kind="stable")
    t, pose = t[order], pose[order]
    ticks = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    newest = np.searchsorted(t, ticks + 1e-6, side="right") - 1  # latest sample at each tick (1 µs slack)
    fresh = np.append(True, newest[1:] != newest[:-1])
    newest = newest[fresh]
    if mode == "latest":
        out_t, out = t[newest], pose[newest].copy()
    else:
        first = np.maximum(newest - samplesize + 1, 0)
        # running sums give every window mean at once
        c_t = np.concatenate([[0.0], np.cumsum(t)])
        c_xy = np.vstack([[0.0, 0.0], np.cumsum(pose[:, :2], axis=0)])
        c_cos = np.concatenate([[0.0], np.cumsum(np.cos(pose[:, 2]))])
        c_sin = np.concatenate([[0.0], np.cumsum(np.sin(pose[:, 2]))])
        count = (newest - first + 1).astype(np.float64)
        out_t = (c_t[newest + 1] - c_t[first]) / count
        xy = (c_xy[newest + 1] - c_xy[first]) / count[:, None]
        heading = np.arctan2(c_sin[newest + 1] - c_sin[first], c_cos[newest + 1] - c_cos[first])
        out = np.column_stack([xy, heading])
    out[:, 2] = wrap_angle(out[:, 2] + yaw_offset_rad)
    return Poses(out_t, out)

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

from rollo.numerics.angles import wrap_angle
from rollo.numerics.trajectory import Trajectory

DEFAULT_RATE_HZ = 25.0
DEFAULT_SAMPLESIZE = 4


class PreprocessMode(StrEnum):
    LATEST = "latest"  #: the latest valid sample at each tick (the original's "subsampling")
    MEAN = "mean"  #: the mean of the last ``samplesize`` valid samples


MODES = tuple(PreprocessMode)


#: A sample counts as there at a tick this much after it (s): float sums of periods.
_TICK_SLACK_S = 1e-6


def _published(t: np.ndarray, rate_hz: float) -> np.ndarray:
    """Indices of the sorted stamps ``t`` that are the latest sample at some tick (ticks at
    ``t[0] + k / rate_hz``, up to the last sample), each once: the same as laying the tick grid
    over the span and taking the latest sample at each, but in work and memory of the samples,
    not of the span (one stamp a year late would make a grid of 800 million ticks)."""
    t0 = t[0]
    last_tick = int(np.floor((t[-1] - t0) * rate_hz + 1e-9))
    # the first tick at which each sample is there: the smallest k with t0 + k/rate + slack >= t
    k = np.ceil((t - _TICK_SLACK_S - t0) * rate_hz)
    for _ in range(3):  # float rounding: a step at most, either way
        k = np.where(t0 + k / rate_hz + _TICK_SLACK_S < t, k + 1, k)
        k = np.where((k > 0) & (t0 + (k - 1) / rate_hz + _TICK_SLACK_S >= t), k - 1, k)
    # the latest at that tick unless the next sample is there by then too
    later = np.append(t[1:], np.inf)
    latest = (k <= last_tick) & (t0 + k / rate_hz + _TICK_SLACK_S < later)
    published: np.ndarray = np.flatnonzero(latest)
    return published


def preprocess(
    t_s: np.ndarray,
    xyz: np.ndarray,
    valid: np.ndarray | None = None,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    mode: PreprocessMode | str = PreprocessMode.LATEST,
    samplesize: int = DEFAULT_SAMPLESIZE,
    yaw_offset_rad: float = 0.0,
) -> Trajectory:
    if mode not in MODES:
        raise ValueError(f"preprocessor mode must be one of {tuple(map(str, MODES))}, got {mode!r}")
    if rate_hz <= 0 or samplesize < 1:
        raise ValueError("mocap rate must be positive and samplesize at least 1")
    keep = np.ones(len(t_s), dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    keep &= np.all(np.isfinite(xyz), axis=1)
    t, pose = np.asarray(t_s)[keep], np.asarray(xyz)[keep]
    if not len(t):
        return Trajectory(np.zeros(0), np.zeros((0, 3)))
    order = np.argsort(t, kind="stable")
    t, pose = t[order], pose[order]
    newest = _published(t, rate_hz)
    if mode == "latest":
        out_t, out = t[newest], pose[newest].copy()
    else:
        first = np.maximum(newest - samplesize + 1, 0)
        # running sums give every window mean at once; the stamps' from the first (a sum of
        # epoch stamps loses tens of µs to rounding)
        c_t = np.concatenate([[0.0], np.cumsum(t - t[0])])
        c_xy = np.vstack([[0.0, 0.0], np.cumsum(pose[:, :2], axis=0)])
        c_cos = np.concatenate([[0.0], np.cumsum(np.cos(pose[:, 2]))])
        c_sin = np.concatenate([[0.0], np.cumsum(np.sin(pose[:, 2]))])
        count = (newest - first + 1).astype(np.float64)
        out_t = t[0] + (c_t[newest + 1] - c_t[first]) / count
        xy = (c_xy[newest + 1] - c_xy[first]) / count[:, None]
        heading = np.arctan2(c_sin[newest + 1] - c_sin[first], c_cos[newest + 1] - c_cos[first])
        out = np.column_stack([xy, heading])
    out[:, 2] = wrap_angle(out[:, 2] + yaw_offset_rad)
    return Trajectory(out_t, out)


def decimated(samples: Trajectory, rate_hz: float) -> Trajectory:
    """The samples the preprocessor's ``latest`` mode publishes at ``rate_hz``, with their own
    stamps, poses and covariances (a bag's pose topic, each message its own R): fewer, never
    moved or averaged."""
    if rate_hz <= 0:
        raise ValueError("mocap rate must be positive")
    if len(samples) < 2:
        return samples
    ordered = Trajectory.of(samples.t_s, samples.pose, samples.covariance)
    return ordered.select(_published(ordered.t_s, rate_hz))

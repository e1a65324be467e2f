"""The mocap preprocessor, with the original's bugs fixed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollo.mocap.preprocess import preprocess


def samples(n: int = 120, rate: float = 120.0, start: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    t = start + np.arange(n) / rate
    xyz = np.column_stack([np.arange(n) * 0.001, np.zeros(n), np.full(n, 0.5)])
    return t, xyz


def test_latest_keeps_the_mocap_stamps_at_25_hz() -> None:
    t, xyz = samples()
    out = preprocess(t, xyz, rate_hz=25.0)
    assert len(out.t_s) == 25  # one second of 120 Hz → 25 ticks
    assert out.t_s[0] == t[0]  # the first valid sample, at once, unscaled
    assert np.all(np.isin(out.t_s, t))  # mocap time, not publish time
    assert out.pose[0].tolist() == [0.0, 0.0, 0.5]
    assert np.diff(out.t_s) == pytest.approx(np.full(24, 0.04), abs=1 / 120)


def test_nothing_before_the_first_valid_sample_and_untracked_skipped() -> None:
    t, xyz = samples()
    valid = np.ones(len(t), dtype=bool)
    valid[:30] = False  # tracking starts at the 31st sample
    valid[60:90] = False
    out = preprocess(t, xyz, valid)
    assert out.t_s[0] == t[30]
    assert not np.any((out.t_s >= t[60]) & (out.t_s < t[90]))
    assert np.all(out.pose[:, 0] >= 0.030)  # no zeros published


def test_mean_of_samplesize_on_the_circle() -> None:
    t = 5.0 + np.arange(8) / 120.0
    heading = np.array([math.pi - 0.01, -math.pi + 0.01] * 4)  # straddles ±π
    xyz = np.column_stack([np.ones(8), np.arange(8.0), heading])
    out = preprocess(t, xyz, rate_hz=25.0, mode="mean", samplesize=4)
    # ticks at t0 and t0 + 40 ms: windows [0] and [1..4]
    assert len(out.t_s) == 2
    assert abs(abs(out.pose[1, 2]) - math.pi) < 1e-9  # π, not 0 (the arithmetic mean)
    assert out.t_s[1] == pytest.approx(5.0 + 2.5 / 120.0)  # the mean of the window's stamps
    assert out.pose[1, 1] == pytest.approx(2.5)
    assert out.pose[0].tolist() == pytest.approx([1.0, 0.0, math.pi - 0.01])  # first window: 1 sample, unscaled


def test_yaw_offset() -> None:
    t, xyz = samples(12)
    out = preprocess(t, xyz, yaw_offset_rad=math.radians(159.0))
    assert out.pose[0, 2] == pytest.approx(float(np.angle(np.exp(1j * (0.5 + math.radians(159.0))))))


def test_a_mean_s_stamp_on_epoch_stamps_is_exact_to_a_rounding() -> None:
    """The running sum of epoch stamps (1.8e9 s) lost up to 70 µs of a window's mean stamp."""
    t, xyz = samples(n=1200, start=1798099904.0137)
    out = preprocess(t, xyz, mode="mean", samplesize=4)
    mean_index = out.pose[:, 0] / 0.001  # x is 1 mm a sample: the window's mean index
    exact = 1798099904.0137 + mean_index / 120.0
    assert np.abs(out.t_s - exact).max() < 5e-7

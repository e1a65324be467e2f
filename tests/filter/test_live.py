"""The live filter equals the offline one on the same streams."""

from __future__ import annotations

import numpy as np
import pytest

from rollo.filter.live import REGULAR_INTERVALS, LiveLocalizer, LivePreprocessor
from rollo.filter.model import Noise
from rollo.filter.ordered import run_ordered
from rollo.filter.types import FilterConfig
from rollo.mocap.preprocess import preprocess
from rollo.numerics.trajectory import Trajectory
from rollo.robot.protocol import Mode, encode
from tests.filter.test_ordered import simulate


def test_live_preprocessor_matches_the_batch_one() -> None:
    rng = np.random.default_rng(3)
    t = np.sort(10.0 + rng.uniform(0, 3, 400))
    xyz = rng.normal(size=(400, 3))
    valid = rng.random(400) > 0.1
    for mode in ("latest", "mean"):
        batch = preprocess(t, xyz, valid, mode=mode)
        live = LivePreprocessor(mode=mode)
        out = [m for k in range(400) for m in live.add(float(t[k]), xyz[k], bool(valid[k]))]
        n = len(out)
        assert n >= len(batch.t_s) - 1  # the last tick waits for a later sample
        assert np.allclose([m[0] for m in out], batch.t_s[:n])
        assert np.allclose(np.array([m[1] for m in out]), batch.pose[:n])


def _regular_stream(seed: int, n: int = 1200) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motive's frames: 120 Hz on a camera clock from an odd start, 5 % lost in bursts, 3 % untracked."""
    rng = np.random.default_rng(seed)
    t = 1798099904.0137 + np.arange(n) / 120.0
    kept = np.ones(n, dtype=bool)
    for start in rng.integers(0, n - 10, 6):
        kept[start : start + rng.integers(1, 10)] = False
    return t[kept], rng.normal(size=(int(kept.sum()), 3)), rng.random(int(kept.sum())) > 0.03


@pytest.mark.parametrize("mode", ["latest", "mean"])
def test_on_a_regular_stream_a_measurement_goes_out_at_its_own_sample(mode: str) -> None:
    """Issue 29, item 1: the tick's sample was held until the next frame showed the tick had passed
    (8.3 ms at 120 Hz, 4 ticks in 5). On a regular stream it goes out with its own sample, and
    the measurements are the batch preprocessor's, every one."""
    for seed in range(5):
        t, xyz, valid = _regular_stream(seed)
        batch = preprocess(t, xyz, valid, mode=mode)
        live = LivePreprocessor(mode=mode)
        out: list[tuple[float, np.ndarray]] = []
        late = 0
        for k in range(len(t)):
            got = live.add(float(t[k]), xyz[k], bool(valid[k]))
            # the latest sample's (mean mode: a window's ending at it) measurement, or a later one's
            late += sum(1 for m in got if mode == "latest" and m[0] != t[k])
            out.extend(got)
        assert len(out) == len(batch.t_s)
        # a mean's stamp is summed apart: a rounding of an epoch stamp apart (0.24 µs)
        np.testing.assert_allclose([m[0] for m in out], batch.t_s, rtol=0, atol=5e-7)
        np.testing.assert_allclose(np.array([m[1] for m in out]), batch.pose, rtol=0, atol=1e-12)
        # what still waits for the next sample: the first ticks (no interval known yet) and those
        # after a loss (the intervals not all whole multiples)
        assert late <= 3 * REGULAR_INTERVALS


def test_a_stream_whose_rate_rises_adds_a_measurement_at_the_tick() -> None:
    """The one difference from the batch preprocessor: a sample at or before a tick published
    early (the stream's interval shrank) is a second measurement at that tick."""
    # 30 Hz, then 120 Hz from 10.667 s: that sample went out for the tick at 10.68 s, where the
    # next (10.675 s) is the latest
    t = np.concatenate([10.0 + np.arange(21) / 30.0, 10.0 + 20 / 30.0 + np.arange(1, 20) / 120.0])
    xyz = np.zeros((len(t), 3))
    live = LivePreprocessor(rate_hz=25.0)
    out = [m[0] for k in range(len(t)) for m in live.add(float(t[k]), xyz[k])]
    batch = preprocess(t, xyz, rate_hz=25.0)
    extra = sorted(set(out) - set(batch.t_s))
    assert len(out) == len(batch.t_s) + len(extra) and len(extra) == 1


def test_live_localizer_equals_offline() -> None:
    odometry, truth = simulate([(encode(Mode.FORWARD, 19, 19), 3.0), (encode(Mode.ROTATE_LEFT, 6, 6), 2.0)], seed=4)
    config = FilterConfig(noise=Noise.uniform(0.05, 0.01))
    live = LiveLocalizer(config)
    for t, left, right in zip(odometry.t_s, odometry.left_rad_s, odometry.right_rad_s, strict=True):
        live.odometry_sample(float(t), float(left), float(right))
    xyz = truth.mocap.pose
    rows = []
    for start in range(0, len(truth.mocap.t_s), 37):  # in chunks, as the simulator hands them over
        chunk = slice(start, start + 37)
        result = live.mocap_samples(truth.mocap.t_s[chunk], xyz[chunk], truth.mocap_valid[chunk])
        if result is not None:
            rows.append(result)
    t_live = np.concatenate([r.t_s for r in rows])
    x_live = np.concatenate([r.x for r in rows])
    measured = preprocess(truth.mocap.t_s, xyz, truth.mocap_valid)
    offline, _ = run_ordered(odometry, Trajectory(measured.t_s[: len(t_live)], measured.pose[: len(t_live)]), config)
    assert np.array_equal(t_live, offline.t_s)
    assert np.abs(x_live - offline.x).max() < 1e-12


@pytest.mark.slow
def test_a_live_filter_keeps_its_recent_past_only_and_still_equals_offline() -> None:
    # issue 23, item 13: a live run of hours held every row and every wheel speed it had seen
    forward, left_turn = encode(Mode.FORWARD, 12, 12), encode(Mode.ROTATE_LEFT, 6, 6)
    odometry, truth = simulate([(forward, 60.0), (left_turn, 30.0), (forward, 60.0)], seed=5)
    config = FilterConfig(noise=Noise.uniform(0.05, 0.01))
    live = LiveLocalizer(config)
    xyz = truth.mocap.pose
    rows, kept_rows, kept_odometry = [], [], []
    k_odometry = 0
    for start in range(0, len(truth.mocap.t_s), 12):  # 0.1 s of 120 Hz mocap at a time
        chunk = slice(start, start + 12)
        now = float(truth.mocap.t_s[chunk][-1])
        while k_odometry < len(odometry.t_s) and odometry.t_s[k_odometry] <= now:  # the driver's ticks
            live.odometry_sample(
                float(odometry.t_s[k_odometry]),
                float(odometry.left_rad_s[k_odometry]),
                float(odometry.right_rad_s[k_odometry]),
            )
            k_odometry += 1
        result = live.mocap_samples(truth.mocap.t_s[chunk], xyz[chunk], truth.mocap_valid[chunk])
        if result is not None:
            rows.append(result)
        live.dead_reckoning(now)
        kept_rows.append(len(live.filter._rows))
        kept_odometry.append(len(live.odometry.t_s))
    # 150 s at 25 Hz is 3750 rows, and 15,000 wheel speeds at 100 Hz: what is kept stays the recent past's
    print(f"kept at most {max(kept_rows)} rows and {max(kept_odometry)} wheel speeds of 150 s")
    assert max(kept_rows) <= 25 * 10 and max(kept_rows[-100:]) <= 25 * 10
    assert max(kept_odometry[-100:]) <= 100 * 30 and kept_odometry[-1] < len(odometry.t_s) / 5
    t_live = np.concatenate([r.t_s for r in rows])
    x_live = np.concatenate([r.x for r in rows])
    measured = preprocess(truth.mocap.t_s, xyz, truth.mocap_valid)
    offline, _ = run_ordered(odometry, Trajectory(measured.t_s[: len(t_live)], measured.pose[: len(t_live)]), config)
    assert np.array_equal(t_live, offline.t_s)
    assert np.abs(x_live - offline.x).max() < 1e-9


def test_the_estimate_brought_to_now_takes_no_lock_and_goes_on_from_the_newest_row() -> None:
    """Issue 29, item 2: ``rollo follow`` steers at every tick on the estimate at that moment: the
    filter's newest state carried on the wheel speeds commanded since, read on the driver's
    thread while the mocap's thread may hold the filter's lock."""
    import threading

    from rollo.filter.seed import dead_reckoning_held
    from rollo.numerics.timeseries import Odometry

    odometry, truth = simulate([(encode(Mode.FORWARD, 19, 19), 2.0), (encode(Mode.ROTATE_LEFT, 6, 6), 1.0)], seed=4)
    lock = threading.Lock()
    live = LiveLocalizer(FilterConfig(noise=Noise.uniform(0.05, 0.01)), lock=lock)
    assert live.estimate_at(0.0) is None
    for t, left, right in zip(odometry.t_s, odometry.left_rad_s, odometry.right_rad_s, strict=True):
        live.odometry_sample(float(t), float(left), float(right))
    upto = truth.mocap.t_s < 1.5
    rows = live.mocap_samples(truth.mocap.t_s[upto], truth.mocap.pose[upto], truth.mocap_valid[upto])
    assert rows is not None and live.latest is not None
    assert live.latest.t_s == rows.t_s[-1] and np.array_equal(live.latest.x, rows.x[-1])
    now = 2.5
    with lock:  # the mocap's thread filtering: the estimate does not wait for it
        estimate = live.estimate_at(now)
    assert estimate is not None and estimate.t_s == now and estimate.state_s == rows.t_s[-1]
    left, right = np.append(odometry.left_rad_s, 0.0), np.append(odometry.right_rad_s, 0.0)
    held = Odometry(np.append(odometry.t_s, now), left, right)
    expected = dead_reckoning_held(held, rows.x[-1], float(rows.t_s[-1])).pose[-1]
    np.testing.assert_allclose(estimate.pose[:2], expected[:2], rtol=0, atol=1e-12)
    assert estimate.pose[2] == pytest.approx(float(np.angle(np.exp(1j * expected[2]))), abs=1e-12)
    assert estimate.last_measurement_s <= estimate.state_s


def test_the_last_measurement_before_an_outage_goes_out_once_the_clock_is_past_its_tick() -> None:
    """A tick within the margin of the next frame waits for it; when the mocap then goes out, the
    clock decides it (else the measurement waited for the mocap's return, seconds late, and the
    filter dropped it as too late for its history)."""
    from rollo.filter.live import MEASUREMENT_DELAY_S

    t0 = 1798099904.0
    # 121 Hz: tick 19 (0.76 s) comes 96 % of a frame after sample 91, then 1.2 s of outage
    t = np.concatenate([t0 + np.arange(92) / 121.0, t0 + 2.0 + np.arange(60) / 121.0])
    xyz = np.column_stack([np.arange(len(t)) * 1e-3, np.zeros(len(t)), np.zeros(len(t))])
    batch = preprocess(t, xyz, rate_hz=25.0)
    live = LivePreprocessor(rate_hz=25.0)
    out = [m for k in range(92) for m in live.add(float(t[k]), xyz[k])]
    assert out[-1][0] != t[91]  # not decided at its arrival: within the margin of the next frame
    tick_s = t0 + 19 / 25.0
    assert live.due(tick_s - 1e-6) == []
    (due,) = live.due(tick_s + 1e-6)
    assert due[0] == t[91] and live.due(tick_s + 1.0) == []  # once
    out.append(due)
    out += [m for k in range(92, len(t)) for m in live.add(float(t[k]), xyz[k])]
    np.testing.assert_array_equal([m[0] for m in out], batch.t_s[: len(out)])
    assert len(out) >= len(batch.t_s) - 1
    # the localizer asks at the clock less the delivery's delay
    localizer = LiveLocalizer(FilterConfig(noise=Noise.uniform(0.05, 0.01)))
    localizer.odometry_sample(t0 - 1.0, 0.0, 0.0)
    localizer.mocap_samples(t[:92], xyz[:92], np.ones(92, dtype=bool))
    rows = localizer.advance(tick_s + MEASUREMENT_DELAY_S + 1e-6)
    assert rows is not None and float(t[91]) in rows.t_s.tolist()

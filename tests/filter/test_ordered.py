"""The ordered policy and the fixes: ±π, outages, outliers, late measurements, closed-form segments."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollo.filter.gate import chi2_quantile
from rollo.filter.model import Noise
from rollo.filter.ordered import OrderedFilter, run_ordered
from rollo.filter.segment import propagate, propagate_steps
from rollo.filter.types import FilterConfig, QMode, Status
from rollo.numerics.angles import wrap_angle
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.robot.model import datagram_wheel_speeds
from rollo.robot.protocol import Mode, encode
from rollo.sim.robot import SimConfig, SimSamples, SimulatedRollo

CONFIG = FilterConfig(noise=Noise.uniform(0.05, 0.01))


def simulate(commands: list[tuple[bytes, float]], seed: int = 0, theta0: float = 0.0) -> tuple[Odometry, SimSamples]:
    """Drive the simulator; odometry = the modelled wheel speeds at 100 Hz, mocap at 120 Hz."""
    robot = SimulatedRollo(
        SimConfig(mocap_position_noise_m=0.001, mocap_heading_noise_rad=0.002, seed=seed, theta0_rad=theta0), 0.0
    )
    parts, t_odo, left, right = [], [], [], []
    for datagram, duration in commands:
        speeds = datagram_wheel_speeds(datagram)
        robot.command(datagram)
        start = robot.t_s
        for t in np.arange(start, start + duration, 0.01):
            t_odo.append(t)
            left.append(speeds.left_rad_s)
            right.append(speeds.right_rad_s)
        parts.append(robot.advance_to(start + duration))
    return Odometry(np.array(t_odo), np.array(left), np.array(right)), SimSamples.concatenate(parts)


def mocap(samples: SimSamples, keep: np.ndarray | None = None) -> Trajectory:
    return samples.mocap if keep is None else samples.mocap.select(keep)


def test_closed_form_segment_equals_the_step_recursion() -> None:
    rng = np.random.default_rng(4)
    n = 500
    dt, left, right = rng.uniform(0.005, 0.02, n), rng.uniform(-5, 20, n), rng.uniform(-5, 20, n)
    a = rng.normal(size=(3, 3))
    x0, P0 = np.array([1.0, -2.0, 3.0]), a @ a.T
    Q = np.array([[1e-4, 2e-5, 1e-5], [2e-5, 2e-4, 3e-5], [1e-5, 3e-5, 5e-5]])
    for mode, q_drive, q_turn in ((QMode.STEP, 0.0, 0.0), (QMode.TIME, 0.0, 0.0), (QMode.TIME, 0.03, 0.07)):
        x_fast, P_fast = propagate(x0, P0, dt, left, right, Q, q_mode=mode, q_drive=q_drive, q_turn=q_turn)
        x_ref, P_ref = propagate_steps(x0, P0, dt, left, right, Q, q_mode=mode, q_drive=q_drive, q_turn=q_turn)
        assert np.abs(x_fast - x_ref).max() < 1e-12
        assert np.abs(P_fast - P_ref).max() < 1e-10


def test_gate_threshold_is_the_chi2_quantile() -> None:
    assert chi2_quantile(0.999, 3) == pytest.approx(16.266236, abs=1e-6)
    assert chi2_quantile(0.95, 1) == pytest.approx(3.841459, abs=1e-6)
    assert FilterConfig(gate_probability=0.999).gate == pytest.approx(16.266236, abs=1e-6)


def test_crossing_pi_gives_no_jump() -> None:
    # rotating left on the spot from θ = 3.0 rad: the heading crosses +π after about 0.5 s
    odometry, truth = simulate([(encode(Mode.ROTATE_LEFT, 6, 6), 3.0)], theta0=3.0)
    result, _ = run_ordered(odometry, mocap(truth), CONFIG)
    steps = np.abs(wrap_angle(np.diff(result.x[:, 2])))
    assert steps.max() < 0.02  # never a 2π (or 0.888 rad) jump
    truth_at = np.interp(result.t_s, truth.truth.t_s, np.unwrap(truth.truth.theta))
    assert np.abs(wrap_angle(result.x[:, 2] - truth_at)).max() < 0.01
    assert (result.x[:, 2] < 0).any() and (result.x[:, 2] > 3.0).any()  # it did cross


def test_outage_grows_the_covariance_and_the_estimate_recovers() -> None:
    forward = encode(Mode.FORWARD, 25, 25)
    odometry, truth = simulate([(forward, 20.0)], seed=2)
    keep = (truth.mocap.t_s < 8.0) | (truth.mocap.t_s >= 13.0)  # 5 s without mocap
    result, events = run_ordered(odometry, mocap(truth, keep), CONFIG)
    outage = result.status == Status.PREDICTION
    assert outage.any()
    t_out = result.t_s[outage]
    assert t_out[0] == pytest.approx(8.0 + CONFIG.timeout_s, abs=0.01) and t_out[-1] < 13.0
    trace = np.trace(result.P[outage][:, :2, :2], axis1=1, axis2=2)
    assert np.all(np.diff(trace) > 0)  # the position uncertainty grows through the outage
    steady = (~outage) & (result.t_s > 1.0) & (result.t_s < 8.0)
    assert trace[-1] > 10 * np.trace(result.P[steady][:, :2, :2], axis1=1, axis2=2).max()
    assert any("predicting on odometry alone" in e.text for e in events)
    assert any(e.text.startswith("measurements back after 5.0") for e in events)
    back = result.t_s >= 14.0
    error = np.hypot(
        result.x[back, 0] - np.interp(result.t_s[back], truth.truth.t_s, truth.truth.xy[:, 0]), result.x[back, 1]
    )
    assert error.max() < 0.005
    assert (result.status[result.t_s >= 13.0] == Status.UPDATE).all()  # mocap back: accepted


def test_outlier_is_rejected_and_recorded() -> None:
    odometry, truth = simulate([(encode(Mode.FORWARD, 19, 19), 6.0)], seed=3)
    clean = mocap(truth)
    bad = Trajectory(clean.t_s.copy(), clean.pose.copy())
    i = int(np.searchsorted(bad.t_s, 3.0))
    bad.pose[i, 1] += 1.0  # one sample 1 m off
    result, events = run_ordered(odometry, bad, CONFIG)
    reference, _ = run_ordered(odometry, clean, CONFIG)
    rejected = np.flatnonzero(result.status == Status.REJECTED)
    assert rejected.tolist() == [i]
    assert result.nis[i] > CONFIG.gate
    assert any(e.text.startswith("measurement rejected: NIS") for e in events)
    assert np.abs(result.x[i + 1 :] - reference.x[i + 1 :]).max() < 2e-3  # the estimate kept its course
    ungated, _ = run_ordered(odometry, bad, FilterConfig(noise=CONFIG.noise, gate_probability=None))
    assert np.abs(ungated.x[i, 1] - reference.x[i, 1]) > 0.1  # without the gate it would have jumped


def test_late_measurements_give_the_sorted_stream_estimate() -> None:
    odometry, truth = simulate([(encode(Mode.FORWARD, 12, 19), 4.0), (encode(Mode.ROTATE_RIGHT, 6, 6), 2.0)], seed=5)
    stream = mocap(truth)
    rng = np.random.default_rng(9)
    arrival = stream.t_s + rng.uniform(0.0, 0.2, len(stream.t_s))  # up to 200 ms late, shuffled
    live = OrderedFilter(odometry, CONFIG)
    for k in np.argsort(arrival, kind="stable"):
        live.add(float(stream.t_s[k]), stream.pose[k])
    batch, _ = run_ordered(odometry, stream, CONFIG)
    t, x, status = live.estimates()
    assert live.dropped_late == 0
    assert np.array_equal(t, batch.t_s)
    assert np.abs(x - batch.x).max() < 1e-12
    assert np.array_equal(status, batch.status)


def test_duplicates_and_unsorted_input() -> None:
    odometry, truth = simulate([(encode(Mode.FORWARD, 12, 12), 1.0)])
    stream = mocap(truth)
    doubled = Trajectory(np.concatenate([stream.t_s, stream.t_s[:10]]), np.concatenate([stream.pose, stream.pose[:10]]))
    result, events = run_ordered(odometry, doubled, CONFIG)
    reference, _ = run_ordered(odometry, stream, CONFIG)
    assert np.array_equal(result.t_s, reference.t_s)
    assert any("10 duplicate measurements dropped" in e.text for e in events)
    assert math.isfinite(result.x.sum())


def test_the_sensor_timeout_is_one_rule_of_the_mocap_rate() -> None:
    from rollo.filter.ordered import sensor_timeout_s, stream_rate_hz

    assert sensor_timeout_s(1.0) == 1.5  # one 1 Hz fix missed
    assert sensor_timeout_s(2.0) == 0.75
    assert sensor_timeout_s(3.0) == 0.5 and sensor_timeout_s(120.0) == 0.5  # never below the default
    stamps = np.array([0.0, 1.0, 2.0, 2.0, 3.0, 13.0, 14.0])  # a duplicate and a 10 s gap
    assert stream_rate_hz(stamps, 25.0) == 1.0
    assert stream_rate_hz(np.arange(0.0, 1.0, 0.01), 25.0) == 25.0  # capped at the preprocessor's rate
    assert stream_rate_hz(np.array([4.0]), 25.0) == 25.0


def test_the_outage_drift_of_1_hz_mocap_has_its_1_s_point() -> None:
    """With the timeout of the measured 1 Hz rate, a 1 s window shows as prediction rows: the
    curve starts at 1 s, and a straight run at the commanded speed drifts by nothing."""
    from rollo.robot.kinematics import unicycle_of_wheel_speeds
    from rollo.run.eval import EvalSettings, outage_drift

    t = np.arange(0.0, 120.0, 0.01)
    odometry = Odometry(t, np.full(len(t), 2.0), np.full(len(t), 2.0))
    speed = float(unicycle_of_wheel_speeds(np.array([2.0]), np.array([2.0]))[0][0])
    t_fix = np.arange(0.0, 120.0, 1.0)
    fixes = Trajectory(t_fix, np.column_stack([speed * t_fix, np.zeros(len(t_fix)), np.zeros(len(t_fix))]))
    truth = Trajectory.of(t, np.column_stack([speed * t, np.zeros(len(t)), np.zeros(len(t))]))
    points = outage_drift(odometry, fixes, truth, EvalSettings(truth=None, mocap_rate_hz=25.0))
    assert [p.outage_s for p in points] == [1.0, 2.0, 5.0, 10.0, 20.0]
    assert [p.windows for p in points] == [9, 9, 7, 5, 3]  # (119 s - 10 s) // (length + 10 s recovery)
    assert max(p.max_m for p in points) < 1e-9

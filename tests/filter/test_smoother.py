"""The RTS smoother (issue 15, item 1): equal to FilterPy's rts_smoother on a linear-Gaussian
chain, and better than the filter inside outages on a simulated run."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rollo.filter.batch import Prediction, run_batch_predicted
from rollo.filter.model import Noise
from rollo.filter.smoother import restart_runs, rts_smooth, smooth_run
from rollo.filter.types import FilterConfig, FilterResult, Status
from rollo.formats.tum import read_tum
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.robot.kinematics import control
from tests.conftest import DATASETS, invoke_rollo


def _spd(rng: np.random.Generator, scale: float) -> np.ndarray:
    a = rng.normal(0.0, scale, (3, 3))
    return a @ a.T + scale**2 * np.eye(3)


def test_it_equals_filterpys_rts_smoother_on_a_linear_gaussian_chain() -> None:
    from filterpy.kalman import rts_smoother

    rng = np.random.default_rng(7)
    n = 60
    transition = rng.normal(0.0, 0.3, (n, 2))
    transition[0] = 0.0
    fs = np.array([np.array([[1.0, 0.0, tx], [0.0, 1.0, ty], [0.0, 0.0, 1.0]]) for tx, ty in transition])
    qs = np.array([_spd(rng, 0.05) for _ in range(n)])
    r = _spd(rng, 0.1)
    x, p = np.zeros(3), np.eye(3)
    xf, pf, xp, pp = (np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3, 3)))
    truth = np.zeros(3)
    for k in range(n):
        if k:
            truth = fs[k] @ truth + rng.multivariate_normal(np.zeros(3), qs[k])
            x, p = fs[k] @ x, fs[k] @ p @ fs[k].T + qs[k]
        xp[k], pp[k] = x, p
        z = truth + rng.multivariate_normal(np.zeros(3), r)
        gain = p @ np.linalg.inv(p + r)
        x, p = x + gain @ (z - x), (np.eye(3) - gain) @ p
        xf[k], pf[k] = x, p
    status = np.full(n, Status.UPDATE, dtype=np.int8)
    zeros = np.zeros((n, 3))
    estimate = Trajectory(np.arange(n, dtype=float), xf, pf)
    result = FilterResult(estimate, zeros, zeros, np.zeros(n), np.ones(n, bool), status)
    ours = rts_smooth(result, Prediction(xp, pp, transition), wrap=False)
    # FilterPy's rts_smoother takes Fs[k], Qs[k] as the step from k to k + 1
    step_f, step_q = np.concatenate([fs[1:], fs[:1]]), np.concatenate([qs[1:], qs[:1]])
    x_ref, p_ref, _, _ = rts_smoother(xf.copy(), pf.copy(), step_f, step_q)
    assert np.abs(ours.pose - x_ref).max() < 1e-9
    assert np.abs(ours.covariances - p_ref).max() < 1e-9
    assert np.all(np.trace(ours.covariances, axis1=1, axis2=2) <= np.trace(pf, axis1=1, axis2=2) + 1e-12)


def test_inside_an_outage_it_is_better_than_the_filter_and_consistent() -> None:
    # a drive with wheel speeds that wander, truth by the same model with process noise, mocap
    # at 10 Hz with a 4 s gap: the smoother carries the measurements after the gap back into it
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 30.0, 0.01)
    left = 10.0 + np.cumsum(rng.normal(0.0, 0.05, len(t)))
    right = 10.0 + np.cumsum(rng.normal(0.0, 0.05, len(t)))
    ds, dtheta = control(np.diff(t), left[:-1], right[:-1])
    slip = rng.normal(0.0, 1e-4, len(ds))  # the truth drifts from the model: what Q covers
    theta = np.concatenate([[0.0], -np.cumsum(dtheta + slip)])
    heading = theta[:-1] - dtheta / 2
    x = np.concatenate([[0.0], np.cumsum(ds * np.cos(heading))])
    y = np.concatenate([[0.0], np.cumsum(ds * np.sin(heading))])
    every = np.arange(0, len(t), 10)
    kept = every[(t[every] < 12.0) | (t[every] > 16.0)]
    z = np.column_stack([x[kept], y[kept], theta[kept]]) + rng.normal(0.0, [0.003, 0.003, 0.005], (len(kept), 3))
    config = FilterConfig(
        noise=Noise((0.004, 0.004, 0.004), (0.003, 0.003, 0.005)), timeout_s=0.15, gate_probability=None
    )
    result, _, prediction = run_batch_predicted(Odometry(t, left, right), Trajectory(t[kept], z), config)
    smoothed = rts_smooth(result, prediction)
    true = np.column_stack([np.interp(result.t_s, t, x), np.interp(result.t_s, t, y)])
    inside = (result.t_s > 12.2) & (result.t_s < 15.8)
    filtered_m = np.hypot(*(result.x[inside, :2] - true[inside]).T)
    smoothed_m = np.hypot(*(smoothed.pose[inside, :2] - true[inside]).T)
    print(f"in the outage: filter {filtered_m.mean() * 1e3:.1f} mm, smoother {smoothed_m.mean() * 1e3:.1f} mm")
    assert smoothed_m.mean() < 0.7 * filtered_m.mean()  # 3.8 mm against 6.4 mm here
    err = smoothed.pose[:, :2] - true
    nees = np.einsum("ni,nij,nj->n", err, np.linalg.inv(smoothed.covariances[:, :2, :2]), err)
    assert np.mean(nees) == pytest.approx(2.0, rel=0.5)  # two position dimensions


def test_a_restart_after_an_outage_is_smoothed_across_by_a_second_pass() -> None:
    """The robot curves during a 4 s outage more than Q allows: the mocap's return is rejected
    twice and the filter re-starts at the third. Offline those three agree with each other, so
    the smoother's own pass takes them, and the outage is smoothed from both ends."""
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 30.0, 0.01)
    left = np.full(len(t), 10.0)
    right = np.full(len(t), 10.0)
    ds, dtheta = control(np.diff(t), left[:-1], right[:-1])
    gap = (t[:-1] >= 12.0) & (t[:-1] < 16.0)
    theta = np.concatenate([[0.0], -np.cumsum(dtheta + np.where(gap, -0.002, 0.0))])  # 0.2 rad/s unseen
    heading = theta[:-1] - dtheta / 2
    x = np.concatenate([[0.0], np.cumsum(ds * np.cos(heading))])
    y = np.concatenate([[0.0], np.cumsum(ds * np.sin(heading))])
    every = np.arange(0, len(t), 10)
    kept = every[(t[every] < 12.0) | (t[every] > 16.0)]
    z = np.column_stack([x[kept], y[kept], theta[kept]]) + rng.normal(0.0, [0.002, 0.002, 0.003], (len(kept), 3))
    config = FilterConfig(noise=Noise((0.002, 0.002, 0.002), (0.002, 0.002, 0.003)), timeout_s=0.15)
    odometry, measurements = Odometry(t, left, right), Trajectory(t[kept], z)
    result, _, prediction = run_batch_predicted(odometry, measurements, config)
    events = np.isin(result.status, [Status.REJECTED, Status.RESET])
    assert [Status(s).name for s in result.status[events]] == [
        "REJECTED",
        "REJECTED",
        "RESET",
    ]
    runs = restart_runs(result)
    assert runs is not None and np.array_equal(np.flatnonzero(runs), np.flatnonzero(events))
    smoothed, relinked = smooth_run(odometry, measurements, config, (result, prediction))
    assert np.array_equal(relinked.t_s, result.t_s)  # the same rows: the smoothed ones line up
    assert not np.any(relinked.status == Status.RESET) and np.all(relinked.status[runs] == Status.UPDATE)
    broken = rts_smooth(result, prediction)  # the chain broken at the re-start
    true = np.column_stack([np.interp(result.t_s, t, x), np.interp(result.t_s, t, y)])
    inside = (result.t_s > 12.0) & (result.t_s < 16.0)
    across_m = np.hypot(*(smoothed.pose[inside, :2] - true[inside]).T).mean()
    broken_m = np.hypot(*(broken.pose[inside, :2] - true[inside]).T).mean()
    print(f"in the outage: smoothed across {across_m * 1e3:.1f} mm, broken at the re-start {broken_m * 1e3:.1f} mm")
    assert across_m < 0.5 * broken_m
    # a run without re-starts is smoothed as it is
    calm = FilterConfig(noise=Noise((0.05, 0.05, 0.05), (0.002, 0.002, 0.003)), timeout_s=0.15)
    forward = run_batch_predicted(odometry, measurements, calm)
    assert restart_runs(forward[0]) is None
    assert smooth_run(odometry, measurements, calm, (forward[0], forward[2]))[1] is forward[0]


@pytest.mark.slow
def test_replay_smooth_records_scores_and_writes_the_smoothed_trajectory(tmp_path: Path) -> None:
    folder = DATASETS / "MRCLAM" / "MRCLAM_Dataset6"
    if not folder.is_dir():
        pytest.skip(f"the MRCLAM dataset is not at {folder}")
    run, tum = tmp_path / "mr.rrd", tmp_path / "smoothed.tum"
    done = invoke_rollo(["replay", str(folder), "--format", "mrclam", "--mocap-rate", "1", "--vicon-outage", "30,10",
                      "--smooth", "-o", str(run), "--tum", str(tum)])  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "against the Vicon truth, smoothed: APE RMSE" in done.stdout
    recording = read_recording(run)
    rows = recording.rows(paths.state_entity("x_m"))
    assert recording.rows(paths.smoothed_entity("x_m")) == rows == recording.rows(paths.SMOOTHED_COVARIANCE)
    smoothed_x = recording.scalar_rows(paths.smoothed_entity("x_m"), 3)[:, 0]
    written = read_tum(tum)
    t_tum, x_tum = written.t_s, written.pose[:, 0]  # --tum writes the smoothed trajectory
    assert x_tum == pytest.approx(smoothed_x, abs=1e-6) and len(t_tum) == rows
    scored = invoke_rollo(["eval", str(run), "--json"])
    assert scored.returncode == 0, scored.stderr
    report = json.loads(scored.stdout)
    ape = {
        row["subject"]: row["rmse"]
        for row in report["errors"]
        if row["metric"] == "ape" and row["part"] == "translation_m"
    }
    print(f"APE rmse: estimate {ape['estimate'] * 1e3:.1f} mm, smoothed {ape['smoothed'] * 1e3:.1f} mm")
    assert ape["smoothed"] < 0.6 * ape["estimate"]  # 18.8 mm against 36.6 mm
    assert report["smoothed_nees"] is not None
    # one number, the same everywhere: replay printed eval's APE, over all rows and in the outages
    for subject in ("estimate", "smoothed"):
        stats = {
            (row["metric"], key): row[key] * 1e3
            for row in report["errors"]
            if row["subject"] == subject and row["part"] == "translation_m"
            for key in ("rmse", "mean", "max")
        }
        expected = (
            f"against the Vicon truth, {subject}: APE RMSE {stats['ape', 'rmse']:.1f} mm,"
            f" mean {stats['ape', 'mean']:.1f} mm, max {stats['ape', 'max']:.1f} mm,"
        )
        in_outage = (
            f"; inside outages RMSE {stats['ape_in_outage', 'rmse']:.1f} mm,"
            f" mean {stats['ape_in_outage', 'mean']:.1f} mm, max {stats['ape_in_outage', 'max']:.1f} mm"
        )
        line = next(line for line in done.stdout.splitlines() if line.startswith(expected))
        assert in_outage in line, (line, in_outage)
    assert "the truth is the fused mocap" not in done.stdout  # withheld in outages: not the stream fused

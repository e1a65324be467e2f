"""APE, RPE, alignment, association and consistency: hand-computed cases, and evo on the same
trajectories in TUM format (to 1e-6)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from rollo.formats.tum import write_tum
from rollo.metrics.association import MetricsError, align, associate
from rollo.metrics.consistency import Consistency, band, chi2_quantile, nees, tuning_advice
from rollo.metrics.pose_errors import Stats, ape, best_time_offset, pairs_by_path, pairs_by_time, rpe
from rollo.numerics.trajectory import Trajectory


def planar(t_s: np.ndarray, xy: np.ndarray, theta: np.ndarray) -> Trajectory:
    return Trajectory(t_s, np.column_stack([xy, theta]))


def wavy(n: int = 400, seed: int = 3) -> Trajectory:
    """A smooth planar path, 10 Hz, with turns both ways."""
    t = np.arange(n) * 0.1
    heading = 0.8 * np.sin(t / 5.0) + 0.02 * t
    speed = 0.3 + 0.1 * np.sin(t / 3.0)
    x = np.concatenate([[0.0], np.cumsum(speed[:-1] * np.cos(heading[:-1]) * 0.1)])
    y = np.concatenate([[0.0], np.cumsum(speed[:-1] * np.sin(heading[:-1]) * 0.1)])
    return planar(t, np.column_stack([x, y]), heading)


def moved(trajectory: Trajectory, angle: float, shift: tuple[float, float]) -> Trajectory:
    c, s = math.cos(angle), math.sin(angle)
    xy = trajectory.xy @ np.array([[c, -s], [s, c]]).T + np.array(shift)
    theta = np.remainder(trajectory.theta + angle + np.pi, 2 * np.pi) - np.pi
    return planar(trajectory.t_s, xy, theta)


# --- hand-computed ---------------------------------------------------------------------------


def test_a_known_offset() -> None:
    ref = wavy()
    est = planar(ref.t_s, ref.xy + np.array([0.03, -0.04]), ref.theta)
    errors = ape(est, ref)
    assert errors.translation_m == pytest.approx(np.full(len(ref), 0.05), abs=1e-12)
    assert errors.translation.rmse == pytest.approx(0.05, abs=1e-12)
    assert errors.rotation.max == 0.0
    # a constant offset moves every relative motion by nothing
    assert rpe(est, ref, 1.0, "m").translation.max == pytest.approx(0.0, abs=1e-12)
    aligned, angle, shift = align(est, ref, "origin")
    assert angle == 0.0 and shift == pytest.approx([-0.03, 0.04], abs=1e-12)
    assert ape(aligned, ref).translation.max == pytest.approx(0.0, abs=1e-12)


def test_a_known_rotation_is_removed_by_either_alignment() -> None:
    ref = wavy()
    est = moved(ref, 0.3, (1.0, -2.0))
    assert ape(est, ref).rotation_rad == pytest.approx(np.full(len(ref), 0.3), abs=1e-12)
    for mode in ("origin", "se2"):
        aligned, angle, _ = align(est, ref, mode)
        assert angle == pytest.approx(-0.3, abs=1e-12)
        errors = ape(aligned, ref)
        assert errors.translation.max == pytest.approx(0.0, abs=1e-9)
        assert errors.rotation.max == pytest.approx(0.0, abs=1e-12)
    # the relative motions do not change under a rigid motion of the whole estimate
    assert rpe(est, ref, 1.0, "m").translation.max == pytest.approx(0.0, abs=1e-12)
    assert rpe(est, ref, 2.0, "s").rotation.max == pytest.approx(0.0, abs=1e-12)


def test_a_known_drift() -> None:
    # straight along x at 1 m/s; the estimate's speed is 2 % high: 2 cm per metre, 2 cm per second
    t = np.arange(0, 20.01, 0.1)
    ref = planar(t, np.column_stack([t, np.zeros_like(t)]), np.zeros_like(t))
    est = planar(t, np.column_stack([1.02 * t, np.zeros_like(t)]), np.zeros_like(t))
    assert ape(est, ref).translation.max == pytest.approx(0.02 * 20, abs=1e-9)
    per_m = rpe(est, ref, 1.0, "m")
    # pairs are cut on the estimate's path (evo): every 1.02 m ≥ 1 m, i.e. each 0.1 s step of 0.102 m × 10
    assert per_m.translation_m == pytest.approx(np.full(len(per_m.t_s), 0.02), abs=1e-9)
    per_s = rpe(est, ref, 1.0, "s")
    assert len(per_s.t_s) == 20 and per_s.translation_m == pytest.approx(np.full(20, 0.02), abs=1e-9)
    # a heading drift of 0.01 rad/s: the rotation part of the RPE per second is 0.01 rad
    est_turning = planar(t, ref.xy, 0.01 * t)
    assert rpe(est_turning, ref, 1.0, "s").rotation_rad == pytest.approx(np.full(20, 0.01), abs=1e-9)


def test_pairs_by_path_and_time() -> None:
    t = np.arange(11.0)
    traj = planar(t, np.column_stack([0.4 * t, np.zeros(11)]), np.zeros(11))
    assert pairs_by_path(traj, 1.0).tolist() == [[0, 3], [3, 6], [6, 9]]  # 1.2 m ≥ 1 m each
    assert pairs_by_time(traj, 2.5).tolist() == [[0, 3], [3, 6], [6, 9]]
    # a delta below any stamp's spacing (eval --rpe-delta-s 1e-300 spun for ever): every next stamp
    assert pairs_by_time(traj, 1e-300).tolist() == [[k, k + 1] for k in range(len(traj) - 1)]


def test_association_interpolates_and_respects_gaps() -> None:
    ref = planar(
        np.array([0.0, 1.0, 2.0, 5.0, 6.0]),
        np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [5.0, 0.0], [6.0, 0.0]]),
        np.array([3.0, -3.0, -3.0, 0.0, 0.0]),  # crossing ±π between 0 and 1
    )
    est = Trajectory.of(np.array([0.5, 1.5, 3.0, 5.5, 7.0]), np.zeros((5, 3)))
    index, _, at = associate(est, ref, max_gap_s=1.5)
    assert index.tolist() == [0, 1, 3]  # 3.0 s falls in a 3 s gap, 7.0 s after the end
    assert at.xy[:, 0].tolist() == [0.5, 1.5, 5.5]
    # the heading is interpolated the short way round through ±π
    assert abs(at.theta[0]) == pytest.approx(math.pi, abs=1e-12)
    with pytest.raises(MetricsError, match="do not overlap"):
        associate(est.shifted(100.0), ref)


def test_the_time_offset_search_finds_a_known_offset() -> None:
    ref = wavy()
    est = ref.shifted(-0.137)  # the estimate's clock is 137 ms behind
    offset = best_time_offset(est, ref, 0.5)
    assert offset == pytest.approx(0.137, abs=1e-3)


def test_chi2_bands_and_nees() -> None:
    assert band(3) == pytest.approx((0.2157952826, 9.3484036045), abs=1e-9)  # scipy.stats.chi2.ppf
    assert band(3, 1000) == pytest.approx((2.8500849365, 3.1537034936), abs=1e-9)
    assert chi2_quantile(0.999, 3) == pytest.approx(16.2662361962, abs=1e-8)
    covariance = np.array([np.diag([0.01, 0.04, 0.0025])] * 2)
    truth = np.zeros((2, 3))
    estimate = np.array([[0.1, 0.0, 0.0], [0.0, 0.2, math.pi - 0.05 + 2 * math.pi]])
    assert nees(estimate, covariance, truth) == pytest.approx([1.0, 1.0 + (math.pi - 0.05) ** 2 / 0.0025], abs=1e-9)
    rng = np.random.default_rng(0)
    samples = rng.chisquare(3, 20000)
    c = Consistency.of(samples)
    assert c.mean == pytest.approx(3.0, abs=0.05) and c.inside_fraction == pytest.approx(0.95, abs=0.005)


# --- against evo -----------------------------------------------------------------------------


def evo_trajectories(tmp_path: Path, est: Trajectory, ref: Trajectory):  # type: ignore[no-untyped-def]
    from evo.tools import file_interface

    for name, traj in (("est", est), ("ref", ref)):
        write_tum(tmp_path / f"{name}.txt", traj)
    return (
        file_interface.read_tum_trajectory_file(str(tmp_path / "est.txt")),
        file_interface.read_tum_trajectory_file(str(tmp_path / "ref.txt")),
    )


def noisy_estimate() -> tuple[Trajectory, Trajectory]:
    ref = wavy()
    rng = np.random.default_rng(7)
    drift = np.cumsum(rng.normal(0, 0.003, (len(ref), 2)), axis=0)
    est = moved(
        planar(ref.t_s, ref.xy + drift, ref.theta + np.cumsum(rng.normal(0, 0.002, len(ref)))), 0.05, (0.2, -0.1)
    )
    return est, ref


def tum_rounded(traj: Trajectory, tmp_path: Path, name: str) -> Trajectory:
    """What the TUM file holds (9 decimals), so both sides compare the same numbers."""
    from rollo.formats.tum import read_tum

    write_tum(tmp_path / f"{name}-round.txt", traj)
    return read_tum(tmp_path / f"{name}-round.txt")


def test_against_the_fused_stream_only_the_nis_is_judged() -> None:
    # a truth that is the measurements themselves (MRCLAM's Vicon without noise): the NEES says
    # how far the filter lags them, not whether its covariance is right
    small = Consistency.of(np.full(100, 1e-4))  # far below the χ²(3) band: mistuned
    right = Consistency.of(np.random.default_rng(3).chisquare(3, 1000))
    assert small.mistuned and not right.mistuned
    told = tuning_advice("r.rrd", {"NEES": small, "NIS": right})
    assert told is not None and told.startswith("the filter is mistuned (NEES mean 0.00")
    assert tuning_advice("r.rrd", {"NEES": small, "NIS": right}, truth_is_fused=True) is None
    both = tuning_advice("r.rrd", {"NEES": small, "NIS": small}, truth_is_fused=True)
    assert both is not None and "NEES" not in both and "(NIS mean 0.00" in both


@pytest.mark.parametrize("mode", ["none", "origin", "se2"])
def test_ape_agrees_with_evo(tmp_path: Path, mode: str) -> None:
    pytest.importorskip("evo")
    from evo.core import metrics, sync

    est, ref = noisy_estimate()
    traj_est, traj_ref = evo_trajectories(tmp_path, est, ref)
    traj_ref, traj_est = sync.associate_trajectories(traj_ref, traj_est)
    if mode == "se2":
        traj_est.align(traj_ref, correct_scale=False)
    elif mode == "origin":
        traj_est.align_origin(traj_ref)
    ours_est, ours_ref = tum_rounded(est, tmp_path, "e"), tum_rounded(ref, tmp_path, "r")
    aligned, _, _ = align(ours_est, ours_ref, mode)
    for relation, ours in (
        (metrics.PoseRelation.translation_part, ape(aligned, ours_ref).translation_m),
        (metrics.PoseRelation.rotation_angle_rad, ape(aligned, ours_ref).rotation_rad),
    ):
        metric = metrics.APE(relation)
        metric.process_data((traj_ref, traj_est))
        assert ours == pytest.approx(metric.error, abs=1e-6)
        stats = metric.get_all_statistics()
        for name in ("rmse", "mean", "median", "std", "min", "max", "sse"):
            assert getattr(Stats.of(ours), name) == pytest.approx(stats[name], abs=1e-6)


@pytest.mark.parametrize(
    ("delta", "unit", "from_reference"),
    [
        (0.5, "m", False),
        (1.0, "m", False),
        (2.0, "m", False),
        (1.0, "m", True),
        (10, "f", False),
        (7, "f", True),
        (10.0, "deg", False),
        (0.3, "rad", True),
    ],
)
def test_rpe_agrees_with_evo(tmp_path: Path, delta: float, unit: str, from_reference: bool) -> None:
    """Each of evo's delta units (m, frames, degrees, radians) cuts the same pairs and gives the
    same errors as evo's RPE."""
    pytest.importorskip("evo")
    from evo.core import metrics
    from evo.core.units import Unit

    est, ref = noisy_estimate()
    traj_est, traj_ref = evo_trajectories(tmp_path, est, ref)
    ours_est, ours_ref = tum_rounded(est, tmp_path, "e"), tum_rounded(ref, tmp_path, "r")
    ours = rpe(ours_est, ours_ref, delta, unit, pairs_from_reference=from_reference)
    evo_unit = {"m": Unit.meters, "f": Unit.frames, "deg": Unit.degrees, "rad": Unit.radians}[unit]
    for relation, values in (
        (metrics.PoseRelation.translation_part, ours.translation_m),
        (metrics.PoseRelation.rotation_angle_rad, ours.rotation_rad),
    ):
        metric = metrics.RPE(relation, delta, evo_unit, all_pairs=False, pairs_from_reference=from_reference)
        metric.process_data((traj_ref, traj_est))
        assert len(values) == len(metric.error) > 3
        assert values == pytest.approx(metric.error, abs=1e-6)
        stats = metric.get_all_statistics()
        ours_stats = ours.translation if relation == metrics.PoseRelation.translation_part else ours.rotation
        assert ours_stats.rmse == pytest.approx(stats["rmse"], abs=1e-6)
        assert ours_stats.median == pytest.approx(stats["median"], abs=1e-6)
        assert ours_stats.max == pytest.approx(stats["max"], abs=1e-6)

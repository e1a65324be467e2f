"""The one pose series: ordering, selection with covariances, concatenation, and the filter's
result built on it."""

from __future__ import annotations

import numpy as np
import pytest

from rollo.filter.types import FilterResult, empty_result
from rollo.numerics.trajectory import Trajectory


def poses(n: int, start: float = 0.0) -> np.ndarray:
    return np.column_stack([np.arange(n) + start, -np.arange(n) - start, np.full(n, 0.5)])


def test_of_sorts_by_stamp_and_keeps_the_last_of_a_repeated_stamp_with_its_covariance() -> None:
    covariance = np.arange(4)[:, None, None] * np.eye(3)
    trajectory = Trajectory.of(np.array([2.0, 1.0, 2.0, 3.0]), poses(4), covariance)
    assert trajectory.t_s.tolist() == [1.0, 2.0, 3.0]
    assert trajectory.xy[:, 0].tolist() == [1.0, 2.0, 3.0]  # the second of the two at 2 s
    assert trajectory.covariances[:, 0, 0].tolist() == [1.0, 2.0, 3.0]
    assert trajectory.theta.tolist() == [0.5, 0.5, 0.5]


def test_select_shift_and_length() -> None:
    trajectory = Trajectory(np.arange(5.0), poses(5), np.tile(np.eye(3), (5, 1, 1)))
    picked = trajectory.select(np.array([True, False, True, False, True]))
    assert picked.t_s.tolist() == [0.0, 2.0, 4.0] and picked.covariances.shape == (3, 3, 3)
    assert trajectory.select(slice(1, None)).t_s.tolist() == [1.0, 2.0, 3.0, 4.0]
    assert trajectory.shifted(10.0).t_s.tolist() == [10.0, 11.0, 12.0, 13.0, 14.0]
    assert trajectory.path_length_m() == pytest.approx(4 * np.sqrt(2))
    assert len(trajectory) == 5 and len(Trajectory.empty()) == 0


def test_concatenate_keeps_covariances_only_when_every_part_has_them() -> None:
    a = Trajectory(np.arange(2.0), poses(2), np.tile(np.eye(3), (2, 1, 1)))
    b = Trajectory(np.arange(2.0, 5.0), poses(3, 2.0))
    both = Trajectory.concatenate([a, a.shifted(2.0)])
    assert both.t_s.tolist() == [0.0, 1.0, 2.0, 3.0] and both.covariances.shape == (4, 3, 3)
    mixed = Trajectory.concatenate([a, b])
    assert mixed.pose.shape == (5, 3) and mixed.covariance is None
    assert len(Trajectory.concatenate([])) == 0
    with pytest.raises(ValueError, match="no covariance"):
        _ = mixed.covariances


def test_a_filter_result_is_its_estimate_and_its_rows() -> None:
    n = 4
    estimate = Trajectory(np.arange(float(n)), poses(n), np.tile(np.eye(3), (n, 1, 1)))
    status = np.array([0, 1, 0, 0], dtype=np.int8)
    result = FilterResult(estimate, poses(n), np.zeros((n, 3)), np.arange(float(n)), status == 0, status)
    assert result.t_s is estimate.t_s and result.x is estimate.pose and result.P is estimate.covariance
    later = result.shifted(100.0).select(slice(1, None))
    assert later.t_s.tolist() == [101.0, 102.0, 103.0] and later.nis.tolist() == [1.0, 2.0, 3.0]
    joined = FilterResult.concatenate([result, empty_result(), result.shifted(4.0)])
    assert len(joined) == 8 and joined.status.tolist() == status.tolist() * 2
    with pytest.raises(ValueError, match="covariances"):
        FilterResult(
            Trajectory(estimate.t_s, estimate.pose), poses(n), np.zeros((n, 3)), np.zeros(n), status == 0, status
        )

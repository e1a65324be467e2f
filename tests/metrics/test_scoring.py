"""The one score: APE over all rows and inside the filter's outages, as replay and eval print it."""

from __future__ import annotations

import numpy as np
import pytest

from rollo.metrics.scoring import inside_outages, score
from rollo.numerics.angles import wrap_angle
from rollo.numerics.availability import Availability
from rollo.numerics.trajectory import Trajectory


def test_inside_outages_follows_the_steps_in_effect() -> None:
    steps_t = np.array([1.0, 2.5, 4.0])
    steps_value = np.array([1.0, 0.0, 1.0])
    t = np.array([0.5, 1.0, 2.0, 2.5, 3.9, 4.0, 9.0])
    assert inside_outages(t, steps_t, steps_value).tolist() == [False, False, False, True, True, False, False]
    assert not inside_outages(t, np.zeros(0), np.zeros(0)).any()


def test_the_score_counts_the_rows_the_availability_marks() -> None:
    # measurements every 0.1 s, none from 2 to 5 s: with a 0.5 s timeout the outage begins at
    # 2.4 s (the last at 1.9 s + 0.5 s) and ends at 5.0 s; the estimate is 1 cm off in it, 1 mm
    # off elsewhere
    t = np.round(np.arange(0.0, 8.0, 0.1), 10)
    measured = t[(t < 2.0) | (t >= 5.0)]
    steps = Availability(0.5).steps(measured, float(t[-1]))
    truth = Trajectory(t, np.column_stack([t, np.zeros(len(t)), np.zeros(len(t))]))
    outage = (t >= 2.4 - 1e-9) & (t < 5.0 - 1e-9)
    off = np.where(outage, 0.01, 0.001)
    estimate = Trajectory(t, np.column_stack([t, off, np.zeros(len(t))]))
    scored = score("estimate", estimate, truth, availability=(steps[0], steps[1]))
    assert scored.scored == scored.rows == len(t)
    assert scored.outage.tolist() == outage.tolist()
    inside = scored.in_outage
    assert inside is not None and inside.n == int(outage.sum())
    assert inside.rmse == pytest.approx(0.01) and inside.max == pytest.approx(0.01)
    assert scored.translation.max == pytest.approx(0.01)
    assert scored.translation.min == pytest.approx(0.001)
    line = scored.describe()
    assert line.startswith("estimate: APE RMSE ") and f"over {inside.n} rows" in line
    assert "inside outages RMSE 10.0 mm, mean 10.0 mm, max 10.0 mm" in line


def test_a_run_without_outages_says_nothing_of_them_and_repeated_stamps_count_once() -> None:
    t = np.arange(0.0, 5.0, 0.1)
    truth = Trajectory(t, np.zeros((len(t), 3)))
    doubled = Trajectory(np.append(t, t[10]), np.vstack([np.full((len(t), 3), 0.002), [[0.5, 0.0, 0.0]]]))
    scored = score("estimate", doubled, truth)
    assert scored.rows == len(t) and scored.in_outage is None  # the later row at 1.0 s kept
    assert scored.translation.max == pytest.approx(0.5)
    assert "inside outages" not in scored.describe()


def test_a_truth_that_is_the_fused_stream_is_said_to_be() -> None:
    """MRCLAM's Vicon as the truth of measurements that are the same Vicon poses (no noise, no
    outages) measures the filter's lag: replay says so; with noise it is a truth."""
    from rollo.formats.inputs import SyntheticMocap, mrclam_input
    from rollo.metrics.scoring import TRUTH_IS_FUSED
    from rollo.run.replay import truth_lines
    from tests.conftest import DATASETS

    folder = DATASETS / "MRCLAM" / "MRCLAM_Dataset6"
    if not folder.is_dir():
        pytest.skip(f"the MRCLAM dataset is not at {folder}")
    fused = mrclam_input(folder, 1, SyntheticMocap())
    noised = mrclam_input(folder, 1, SyntheticMocap(noise=(0.01, 0.02)))
    withheld = mrclam_input(folder, 1, SyntheticMocap(outage=(30.0, 10.0)))
    assert fused.reference is not None and fused.reference.fused
    assert noised.reference is not None and not noised.reference.fused
    assert withheld.reference is not None and not withheld.reference.fused
    assert truth_lines(fused, ()) == [TRUTH_IS_FUSED]
    assert truth_lines(noised, ()) == []


def test_a_slow_truth_is_scored_between_its_samples_and_a_dropout_is_not_bridged() -> None:
    """Issue 25, item 5: the truth is interpolated across twice its usual period (at least
    0.5 s): a 1.4 Hz AMCL pose is scored between its samples, a gap of 5 periods is not."""
    from rollo.metrics.scoring import truth_max_gap_s

    t = np.concatenate([np.arange(0.0, 10.0, 0.7), np.arange(13.5, 20.0, 0.7)])  # 3.5 s without a pose
    truth = Trajectory(t, np.column_stack([t, np.zeros(len(t)), np.zeros(len(t))]))
    assert truth_max_gap_s(truth) == pytest.approx(1.4)
    fast = np.arange(0.0, 5.0, 1 / 120)
    assert truth_max_gap_s(Trajectory(fast, np.zeros((len(fast), 3)))) == 0.5
    rows = np.arange(0.0, 19.6, 0.1)
    scored = score("estimate", Trajectory(rows, np.column_stack([rows, np.zeros((len(rows), 2))])), truth)
    in_gap = (rows > t[t < 10.0][-1]) & (rows < 13.5)
    assert scored.scored == int((~in_gap & (rows <= t[-1])).sum())
    assert not np.any((scored.ape.t_s > 9.8) & (scored.ape.t_s < 13.5))


def test_rows_a_recording_merges_are_scored_once() -> None:
    """Replay scores the stamps as the recording holds them (whole nanoseconds): two rows less
    than a nanosecond apart are one row there, and one here, as eval reads it back."""
    from rollo.record.timeline import Timelines

    t = np.array([924.1, 924.102, 924.1020000000001, 924.2])
    recorded = Timelines(924.1).recorded_s(t)
    assert len(np.unique(recorded)) == 3 and recorded[[0, 1, 3]].tolist() == t[[0, 1, 3]].tolist()  # the rest as logged
    truth = Trajectory(np.array([924.0, 925.0]), np.zeros((2, 3)))
    estimate = Trajectory(recorded, np.column_stack([[0.0, 0.1, 0.2, 0.0], np.zeros((4, 2))]))
    scored = score("estimate", estimate, truth)
    assert scored.rows == scored.scored == 3
    assert scored.translation.max == pytest.approx(0.2)  # the later row of the merged stamp


def test_a_score_s_nees_is_nees_against_the_same_truth() -> None:
    """Replay takes its NEES from its score's rows (associated once); eval computes it with
    nees_against: the same rows, the same values, to the bit."""
    from rollo.metrics.scoring import nees_against, nees_of

    rng = np.random.default_rng(7)
    t = np.arange(0.0, 30.0, 0.1)
    truth_t = np.concatenate([np.arange(0.0, 12.0, 0.01), np.arange(14.0, 31.0, 0.01)])  # a 2 s dropout
    truth = Trajectory(truth_t, np.column_stack([np.sin(truth_t), np.cos(truth_t), wrap_angle(0.3 * truth_t)]))
    pose = np.column_stack([np.sin(t), np.cos(t), wrap_angle(0.3 * t)]) + rng.normal(0.0, 0.01, (len(t), 3))
    covariance = np.tile(np.diag([1e-4, 1e-4, 1e-3]), (len(t), 1, 1))
    scored = score("estimate", Trajectory(t, pose, covariance), truth)
    expected = nees_against(Trajectory(t, pose, covariance), truth)[2]
    assert scored.scored < len(t) and nees_of(scored).tolist() == expected.tolist()

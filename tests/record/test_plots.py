"""How the plots draw (issue 27, item 1): extremes kept, errors in mm, headings unwrapped, no
fake values on a log scale, the value over its ±2σ."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from rollo.numerics.angles import wrap_angle
from rollo.record import paths
from rollo.record.filter_log import log10_of, log10_rows
from rollo.record.reader import read_recording
from rollo.record.style import KEEP_EXTREMES, KEEP_LARGEST, Styles, entity_styles
from tests.conftest import invoke_rollo

OFF = rr.components.AggregationPolicy.Off


def _policies(style: object) -> list[rr.components.AggregationPolicy]:
    batch = getattr(style, "aggregation_policy", None)
    assert batch is not None, "a line without an aggregation policy draws Rerun's mean of min and max"
    return [rr.components.AggregationPolicy(int(v)) for v in batch.as_arrow_array().to_numpy(zero_copy_only=False)]


def test_every_line_keeps_its_extremes_and_errors_their_largest_value() -> None:
    lines = {e: s for e, styles in entity_styles().items() for s in styles if isinstance(s, rr.SeriesLines)}
    assert len(lines) > 30
    for entity, style in lines.items():
        (policy,) = _policies(style)
        if entity.startswith(f"{paths.EVAL}/") and entity.split("/")[1] in paths.EVAL_METRICS:
            assert policy == KEEP_LARGEST, entity  # an error's peak is what a reader looks for
        else:
            # steps (commands, wheel speeds, emergency stops) draw every point: nothing aggregated
            assert policy in (KEEP_EXTREMES, OFF), entity
    banded = entity_styles()[paths.state_entity("x_m")][0]
    assert isinstance(banded, rr.SeriesLines) and banded.widths is not None
    value, plus, minus = banded.widths.as_arrow_array().to_numpy(zero_copy_only=False).tolist()
    assert value > plus == minus  # the estimate drawn heavier than its ±2σ


def test_a_heading_plot_goes_on_through_pi_across_pieces() -> None:
    styles = Styles()
    turn = np.linspace(0.0, 3 * math.tau, 300)  # three turns ccw, logged in three pieces
    pieces = [styles.continued("h", wrap_angle(part)) for part in np.array_split(turn, 3)]
    drawn = np.concatenate(pieces)
    assert drawn == pytest.approx(turn, abs=1e-9)
    assert styles.continued("other", np.array([3.1, -3.1]))[1] == pytest.approx(2 * math.pi - 3.1)
    with_gap = styles.continued("gap", np.array([3.0, np.nan, -3.0]))
    assert np.isnan(with_gap[1]) and with_gap[2] == pytest.approx(2 * math.pi - 3.0)


def test_a_log_plot_draws_only_what_has_a_logarithm() -> None:
    nis = np.array([2.0, 0.0, 1e-9, np.nan, -1.0])
    assert log10_rows(nis).tolist() == [True, False, True, False, False]
    assert log10_of(nis[log10_rows(nis)]) == pytest.approx([math.log10(2.0), -9.0])  # no floor at −6


@pytest.mark.slow
def test_a_square_s_plots_are_unwrapped_in_mm_and_read_back_as_recorded(tmp_path: Path) -> None:
    run = tmp_path / "sq.rrd"
    assert invoke_rollo(["square", "--order", "2", "-o", str(run)]).returncode == 0
    recording = read_recording(run)
    for entity in (paths.TRUTH_POSE, paths.state_entity("theta_rad")):
        drawn = recording.scalars(entity)
        assert np.max(np.abs(np.diff(drawn))) < 0.5, entity  # no jump across the plot at ±π
        assert np.max(drawn) - np.min(drawn) > 2 * math.pi  # order 2 turns through ±π more than once
        assert np.all(np.abs(recording.headings(entity)) <= math.pi)
    estimate = recording.estimate_rows()
    assert np.all(np.abs(estimate.pose[:, 2]) <= math.pi)  # the reader's rows are wrapped
    innovation = recording.scalar_rows(paths.INNOVATION_XY, 2)
    # mm: the simulator's 1 mm mocap noise shows as about 1, not as 0.001
    assert 0.3 < float(np.std(innovation)) < 5.0
    nis = recording.nis()
    logged = recording.scalars(paths.NIS_VALUE)  # the plot's line: log₁₀, NaN (not drawn) where 0
    assert np.isnan(logged).tolist() == (nis <= 0).tolist()
    assert logged[nis > 0] == pytest.approx(np.log10(nis[nis > 0]))

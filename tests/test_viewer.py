"""What a user sees in the viewer (issue 13, the parts done so far): one colour per source,
the map framed on the data, plots over the whole run, side panels out of the way."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb

from rollo.blueprints import BLUEPRINTS, blueprint_for
from rollo.blueprints.views import WHOLE_AXIS, WHOLE_RUN
from rollo.filter.types import FilterResult, Status
from rollo.record import paths
from rollo.record.filter_log import log_filter
from rollo.record.reader import read_recording
from rollo.record.style import BAND, ENTITY_STYLES, ESTIMATE, LEFT, RIGHT, SOURCES, Styles
from rollo.record.timeline import Timelines
from rollo.run.recording import FRAMING_LEAST_M, FRAMING_MARGIN, framing_of
from rollo.run.square import plan_footprint
from rollo.sim.robot import SimConfig
from rollo.square import square_plan
from tests.conftest import run_rollo


def _field(archetype: object, name: str) -> list[object]:
    """A component of an archetype, as plain values."""
    values: list[object] = getattr(archetype, name).as_arrow_array().to_pylist()
    return values


def _views(part: object) -> list[rrb.View]:
    """Every view of a container tree."""
    if isinstance(part, rrb.View):
        return [part]
    return [view for child in getattr(part, "contents", []) for view in _views(child)]


def test_one_colour_per_source_and_one_per_side() -> None:
    colours = [source.color for source in SOURCES]
    assert len(set(colours)) == len(colours)
    assert len({source.label for source in SOURCES}) == len(SOURCES)
    # left is left everywhere: the commanded level and the wheel speed of a wheel share its colour
    for left, right in (
        (paths.COMMAND_LEFT_PCT, paths.COMMAND_RIGHT_PCT),
        (paths.WHEEL_SPEED_LEFT, paths.WHEEL_SPEED_RIGHT),
    ):
        assert _field(ENTITY_STYLES[left][0], "colors") == [_packed(LEFT.color)]
        assert _field(ENTITY_STYLES[right][0], "colors") == [_packed(RIGHT.color)]
    # the ±2σ lines take one hue per axis, the estimate's, and plain labels
    state = ENTITY_STYLES[paths.state_entity("y_m")][0]  # estimate, +2σ, −2σ: one entity's three values
    estimate, plus, minus = _field(state, "colors")
    assert plus == minus == _packed(BAND.color) and estimate == _packed(ESTIMATE.color)
    assert _field(state, "names") == ["estimate", "+2σ", "−2σ"]


def _packed(rgb: tuple[int, int, int]) -> int:
    """Rerun's colour encoding: 0xRRGGBBAA."""
    return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | 0xFF


def test_framing_holds_every_point_with_a_margin() -> None:
    square = np.array([[-0.14, -1.66], [3.2, 2.72]])
    cx, cy, extent = framing_of(square) or (math.nan,) * 3
    assert (cx, cy) == pytest.approx((1.53, 0.53))
    assert extent == pytest.approx(4.38 * (1 + 2 * FRAMING_MARGIN))
    assert framing_of(np.zeros((3, 2)))[2] == FRAMING_LEAST_M  # type: ignore[index]
    assert framing_of(np.zeros((0, 2))) is None


def test_the_square_is_framed_on_where_the_plan_takes_the_robot(tmp_path: Path) -> None:
    # the order-2 square of the default simulator drifts (its turns are 92° and 115°): the old
    # fixed framing (0.9, 0, 4 m) cut it off at the top and right
    plan = square_plan(2, 25.0, 6.0, (12, 12))
    footprint = plan_footprint(plan, SimConfig())
    framing = framing_of(footprint)
    assert framing is not None
    cx, cy, extent = framing
    low, high = footprint.min(axis=0), footprint.max(axis=0)
    assert np.all(low >= (cx - extent / 2, cy - extent / 2)) and np.all(high <= (cx + extent / 2, cy + extent / 2))
    assert high[1] - low[1] > 3.0  # it does leave the old frame
    # and the recording's true path stays inside it (the simulator follows the same model)
    output = tmp_path / "sq2.rrd"
    assert run_rollo(["square", "--order", "2", "-o", str(output)]).returncode == 0
    truth = read_recording(output).vectors(paths.TRUTH_POSE, "origins")[:, :2]
    assert np.all(truth.min(axis=0) >= (cx - extent / 2, cy - extent / 2))
    assert np.all(truth.max(axis=0) <= (cx + extent / 2, cy + extent / 2))


@pytest.mark.parametrize("application_id", sorted(BLUEPRINTS))
def test_plots_show_the_whole_run_and_the_side_panels_are_out_of_the_way(application_id: str) -> None:
    blueprint = blueprint_for(application_id, (1.0, 2.0, 3.0))
    series = [view for view in _views(blueprint.root_container) if isinstance(view, rrb.TimeSeriesView)]
    assert series
    for view in series:
        assert view.properties["VisibleTimeRanges"] == rrb.VisibleTimeRanges(WHOLE_RUN)
        assert view.properties["TimeAxis"] == WHOLE_AXIS
    maps = [view for view in _views(blueprint.root_container) if isinstance(view, rrb.Spatial3DView)]
    assert [_field(m.properties["EyeControls3D"], "look_target") for m in maps] == [[[1.0, 2.0, 0.0]]]
    assert blueprint.blueprint_panel is not None and blueprint.time_panel is not None


def test_the_square_test_draws_its_umbmark_picture(tmp_path: Path) -> None:
    output = tmp_path / "sq2.rrd"
    assert run_rollo(["square", "--order", "2", "-o", str(output)]).returncode == 0
    recording = read_recording(output)
    summary = recording.static[paths.SUMMARY]
    assert summary.column("TextDocument:media_type").to_pylist() == [["text/markdown"]]
    text = summary.column("TextDocument:text").to_pylist()[0][0]
    assert text.startswith("### UMBmark summary (ground truth: simulator)") and "| 1 | cw |" in text
    squares = recording.static[paths.SUMMARY_SQUARES]
    errors = recording.static[paths.UMBMARK_ERRORS].column("Points2D:positions").to_pylist()[0]
    error_x = squares.column("error_x_m").to_pylist()[0]
    assert [point[0] for point in errors] == pytest.approx([x * 1e3 for x in error_x])
    centroids = recording.static[paths.UMBMARK_CENTROIDS].column("Points2D:labels").to_pylist()[0]
    assert [label.split(":")[0] for label in centroids] == ["cw", "ccw"]
    circle = np.array(recording.static[paths.UMBMARK_E_MAX].column("LineStrips2D:strips").to_pylist()[0][0])
    e_max_mm = recording.static[paths.SUMMARY_CENTROIDS].column("e_max_syst_m").to_pylist()[0][0] * 1e3
    assert np.hypot(circle[:, 0], circle[:, 1]) == pytest.approx(e_max_mm)


def test_bands_stop_past_the_data_and_theta_band_at_pi(tmp_path: Path) -> None:
    n = 20
    t = 1.0e9 + np.arange(n) * 0.5
    x = np.zeros((n, 3))
    covariance = np.tile(np.diag([0.1, 0.1, 0.1]), (n, 1, 1)) * (1 + np.arange(n) ** 2)[:, None, None]
    status = np.where(np.arange(n) < 10, Status.UPDATE, Status.PREDICTION).astype(np.int8)
    result = FilterResult(t, x, covariance, x, np.zeros((n, 3)), np.zeros(n), status == Status.UPDATE, status)
    output = tmp_path / "bands.rrd"
    rec = rr.RecordingStream("rollo_replay")
    rec.save(str(output))
    log_filter(rec, result, styles=Styles(), times=Timelines(float(t[0])), bands_until_s=float(t[9]))
    rec.flush()
    rec.disconnect()
    recording = read_recording(output)
    x_rows = recording.scalar_rows(paths.state_entity("x_m"), 3)
    assert np.all(np.isfinite(x_rows[:, 0]))  # the estimate goes on
    assert np.all(np.isfinite(x_rows[:10, 1:])) and np.all(np.isnan(x_rows[10:, 1:]))  # the band ends with the data
    theta_plus = recording.scalar_rows(paths.state_entity("theta_rad"), 3)[:10, 1]
    assert theta_plus.max() == pytest.approx(np.pi)  # 2σ of 5.7 rad at the 10th row is capped at π
    assert theta_plus[0] == pytest.approx(2 * np.sqrt(0.1))


def test_the_innovation_has_one_unit_an_axis() -> None:
    views = {view.name: view for view in _views(blueprint_for(paths.APP_REPLAY, None).root_container)}
    assert "Innovation x, y (m)" in views and "Innovation θ (rad)" in views
    assert "Innovation" not in views


def _has(archetype: object, name: str) -> bool:
    return getattr(archetype, name) is not None


def test_the_map_has_a_legend_of_what_it_draws(tmp_path: Path) -> None:
    # a dot in each source's colour with its name, at the framing's top left (not on the glyphs,
    # where the truth's and the estimate's names overlapped)
    output = tmp_path / "sq1.rrd"
    assert run_rollo(["square", "--order", "1", "-o", str(output)]).returncode == 0
    legend = read_recording(output).static[paths.MAP_LEGEND]
    labels = legend.column("Points3D:labels").to_pylist()[0]
    assert labels == ["truth", "estimate", "mocap", "measurement", "dead reckoning"]
    colors = legend.column("Points3D:colors").to_pylist()[0]
    by_label = {source.label: source.color for source in SOURCES}
    assert colors == [int.from_bytes(bytes([*by_label[label], 255]), "big") for label in labels]
    assert not any(_has(ENTITY_STYLES[entity][0], "labels") for entity in (paths.TRUTH_POSE, paths.ESTIMATE_POSE))

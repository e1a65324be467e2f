"""What a user sees in the viewer (issue 13): one colour per source, the map framed on the data
with a legend, trails up to the cursor, the run-time timeline, plots over the whole run, events
marked, eval's errors on their own axes, side panels out of the way."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb

from rollo.blueprints import BLUEPRINTS, blueprint_for, eval_blueprint_for
from rollo.blueprints.views import RECENT, UP_TO_CURSOR, WHOLE_AXIS, WHOLE_RUN
from rollo.filter.types import FilterResult, Status
from rollo.numerics.availability import Availability
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.filter_log import log_filter
from rollo.record.pose_log import GLYPH_STEP_S, Trail, thinned
from rollo.record.reader import read_recording
from rollo.record.style import BAND, ESTIMATE, LEFT, RIGHT, SOURCES, Styles, entity_styles
from rollo.record.timeline import Timelines
from rollo.robot.square import square_plan
from rollo.run.recording import FRAMING_LEAST_M, FRAMING_MARGIN, Framing, ViewerOptions, framing_of, open_recorder
from rollo.run.square import plan_footprint
from rollo.sim.robot import SimConfig, SimSamples
from tests.conftest import DATASETS, invoke_rollo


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
    assert _field(entity_styles()[paths.COMMAND_LEFT_PCT][0], "colors") == [_packed(LEFT.color)]
    assert _field(entity_styles()[paths.COMMAND_RIGHT_PCT][0], "colors") == [_packed(RIGHT.color)]
    both = entity_styles()[paths.WHEEL_SPEEDS][0]  # one entity, (left, right) a row
    assert _field(both, "colors") == [_packed(LEFT.color), _packed(RIGHT.color)]
    assert _field(both, "names") == [LEFT.label, RIGHT.label]
    # the ±2σ lines take one hue per axis, the estimate's, and plain labels
    state = entity_styles()[paths.state_entity("y_m")][0]  # estimate, +2σ, −2σ: one entity's three values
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
    # several arrays (x, y first of each), points that are not finite left out
    estimate = np.array([[-0.14, 0.0, 9.0], [np.nan, 50.0, 0.0], [0.0, -1.66, np.inf]])
    measured = np.array([[3.2, np.inf], [3.2, 2.72], [1.0, 1.0]])
    assert framing_of(estimate, measured, np.zeros((0, 3))) == pytest.approx((cx, cy, extent))
    assert framing_of(np.array([[np.nan, 0.0], [0.0, np.inf]])) is None


@pytest.mark.slow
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
    assert invoke_rollo(["square", "--order", "2", "-o", str(output)]).returncode == 0
    truth = read_recording(output).vectors(paths.TRUTH_POSE, "positions")[:, :2]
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


@pytest.mark.slow
def test_the_square_test_draws_its_umbmark_picture(tmp_path: Path) -> None:
    output = tmp_path / "sq2.rrd"
    assert invoke_rollo(["square", "--order", "2", "-o", str(output)]).returncode == 0
    recording = read_recording(output)
    summary = recording.static[paths.SUMMARY]
    assert summary.column("TextDocument:media_type").to_pylist() == [["text/markdown"]]
    text = summary.column("TextDocument:text").to_pylist()[0][0]
    assert text.startswith("### UMBmark summary (ground truth: simulator)") and "| 1 | cw |" in text
    squares = recording.static[paths.SUMMARY_SQUARES]
    errors = recording.static[paths.UMBMARK_ERRORS].column("Points2D:positions").to_pylist()[0]
    error_x, error_y = squares.column("error_x_m").to_pylist()[0], squares.column("error_y_m").to_pylist()[0]
    assert [point[0] for point in errors] == pytest.approx([x * 1e3 for x in error_x])
    # y up as in the paper: Rerun's 2D view is y down, so the plot holds −y
    assert [point[1] for point in errors] == pytest.approx([-y * 1e3 for y in error_y])
    radii = recording.static[paths.UMBMARK_ERRORS].column("Points2D:radii").to_pylist()[0]
    assert all(r < 0 for r in radii)  # UI points: a 6 mm error is a mark at a metre's scale too
    labels = recording.static[paths.UMBMARK_TICK_LABELS].column("Points2D:labels").to_pylist()[0]
    assert labels[-2:] == ["x (mm)", "y (mm)"] and len(labels) >= 8
    values = [float(v) for v in labels[:-2]]
    step = min(abs(v) for v in values)
    assert step in (1, 2, 5) or step / 10 ** math.floor(math.log10(step)) in (1, 2, 5)
    assert max(values) >= max(abs(e) for point in errors for e in point)  # the ticks reach past every mark
    assert recording.static[paths.UMBMARK_RADII].column("LineStrips2D:strips").to_pylist()[0]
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
    result = FilterResult(
        Trajectory(t, x, covariance), x, np.zeros((n, 3)), np.zeros(n), status == Status.UPDATE, status
    )
    output = tmp_path / "bands.rrd"
    rec = rr.RecordingStream("rollo_replay")
    rec.save(str(output))
    times = Timelines(float(t[0]))
    times.state_origin(rec)
    log_filter(rec, result, styles=Styles(), times=times, bands_until_s=float(t[9]))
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
    assert "Innovation x, y (mm)" in views and "Innovation θ (°)" in views
    assert "Innovation" not in views


def _has(archetype: object, name: str) -> bool:
    return getattr(archetype, name) is not None


@pytest.mark.slow
def test_the_map_has_a_legend_of_what_it_draws(tmp_path: Path) -> None:
    # a dot in each source's colour with its name, at the framing's top left (not on the glyphs,
    # where the truth's and the estimate's names overlapped)
    output = tmp_path / "sq1.rrd"
    assert invoke_rollo(["square", "--order", "1", "-o", str(output)]).returncode == 0
    legend = read_recording(output).static[paths.MAP_LEGEND]
    labels = legend.column("Points3D:labels").to_pylist()[0]
    assert labels == ["plan", "truth", "estimate", "mocap", "measurement", "dead reckoning"]
    colors = legend.column("Points3D:colors").to_pylist()[0]
    by_label = {source.label: source.color for source in SOURCES}
    assert colors == [int.from_bytes(bytes([*by_label[label], 255]), "big") for label in labels]
    assert not any(_has(entity_styles()[entity][0], "labels") for entity in (paths.TRUTH_POSE, paths.ESTIMATE_POSE))


def test_a_trail_is_the_same_fed_whole_or_in_pieces() -> None:
    t = 100.0 + np.arange(0.0, 3.0, 0.01)
    x, y = np.cos(t), np.sin(t)
    whole_t, whole = Trail().segments(t, x, y)
    trail = Trail()
    pieces = [trail.segments(t[i : i + 37], x[i : i + 37], y[i : i + 37]) for i in range(0, len(t), 37)]
    assert np.array_equal(np.concatenate([p[0] for p in pieces]), whole_t)
    assert np.array_equal(np.concatenate([p[1] for p in pieces]), whole)
    # one segment per 0.2 s slot after the first point, each from the point before it
    assert len(whole_t) == 14 and whole_t[0] == pytest.approx(100.2)
    assert np.array_equal(whole[1:, 0], whole[:-1, 1])
    assert whole[0, 0, :2] == pytest.approx([x[0], y[0]])


def test_mocap_availability_steps_at_the_timeout_and_back() -> None:
    measured = np.concatenate([np.arange(0.0, 10.0, 0.2), np.arange(20.0, 30.0, 0.2)])
    steps = Availability(0.5).steps(measured, 40.0)
    assert steps[0].tolist() == pytest.approx([0.0, 10.3, 20.0, 30.3, 40.0])  # 9.8 + 0.5, 29.8 + 0.5, the end
    assert steps[1].tolist() == [1.0, 0.0, 1.0, 0.0, 0.0]
    assert steps[2][2] == pytest.approx(10.2)  # the gap the return ended
    pieces = Availability(0.5)
    split = [pieces.steps(measured[:30], 6.0), pieces.steps(measured[30:70], 24.0), pieces.steps(measured[70:], 40.0)]
    t_pieces, v_pieces = np.concatenate([p[0] for p in split]), np.concatenate([p[1] for p in split])
    changed = np.append(True, np.diff(v_pieces) != 0)  # a piece adds the hold at its end, nothing else
    assert t_pieces[changed].tolist() == pytest.approx([0.0, 10.3, 20.0, 30.3])
    assert t_pieces[~changed].tolist() == pytest.approx([6.0, 24.0, 40.0])
    # and says so: a hold is not a change (a live outage is one fall, not one per piece)
    assert np.concatenate([p[3] for p in split]).tolist() == changed.tolist()
    held = Availability(0.5)
    during = [held.steps(measured[:50], 12.0), *(held.steps(np.zeros(0), end) for end in (13.0, 14.0, 15.0))]
    falls = [t for p in during for t, v, c in zip(p[0], p[1], p[3], strict=True) if v == 0.0 and c]
    assert falls == pytest.approx([10.3])


@pytest.mark.parametrize("application_id", sorted(BLUEPRINTS))
def test_the_map_draws_history_up_to_the_cursor_on_the_run_timeline(application_id: str) -> None:
    blueprint = blueprint_for(application_id, None)
    (world,) = [v for v in _views(blueprint.root_container) if isinstance(v, rrb.Spatial3DView)]
    overrides = world.visualizer_overrides
    for entity in paths.MAP_HISTORY:
        assert overrides[entity] == UP_TO_CURSOR
    # the updates of the last second: a replay's measurements are its mocap, drawn once
    recent = paths.MOCAP_POSE if application_id == paths.APP_REPLAY else paths.MEASUREMENT
    assert overrides[recent] == RECENT
    assert UP_TO_CURSOR.ranges is not None
    ranges = UP_TO_CURSOR.ranges.as_arrow_array().to_pylist()
    assert [r["timeline"] for r in ranges] == [paths.RUN_TIMELINE]
    assert all(r["range"]["start"] is None and r["range"]["end"] == 0 for r in ranges)  # infinite → cursor
    assert blueprint.time_panel is not None
    assert blueprint.time_panel.timeline == paths.RUN_TIMELINE


@pytest.mark.slow
def test_every_row_is_on_the_run_timeline_from_the_runs_start(tmp_path: Path) -> None:
    output = tmp_path / "sq1.rrd"
    assert (
        invoke_rollo(
            ["square", "--order", "1", "--forward-time", "2", "--turn-time", "1", "-o", str(output)]
        ).returncode
        == 0
    )
    recording = read_recording(output)
    origin = recording.run_origin_s()
    assert origin is not None
    for entity, table in recording.tables.items():
        assert paths.TIMELINE not in table.column_names, entity  # one timeline: the stamp is origin + run time
        stamps = recording.times_s(entity)
        run_s = table.column(paths.RUN_TIMELINE).cast("int64").to_numpy() * 1e-9
        assert stamps - origin == pytest.approx(run_s, abs=1e-6), entity
    events = recording.tables[paths.EVENTS].column(paths.RUN_TIMELINE).cast("int64").to_numpy()
    assert 0 <= events[0] < 1e6  # the start event at 0 s (within a millisecond)
    # the trails are segments as the robot moved, not whole snapshots: linear in the run's length
    segments = recording.rows(paths.TRUTH_TRAJECTORY)
    truth_s = recording.times_s(paths.TRUTH_POSE)  # every row of the truth: a point
    duration_s = float(np.ptp(truth_s))
    # its arrow a glyph, at a row of the truth in each 0.1 s slot (a live run logs in pieces, each
    # thinned from its first row: a few more)
    arrow_s = recording.times_s(paths.TRUTH_ARROW)
    slots = len(thinned(truth_s, GLYPH_STEP_S))
    assert set(arrow_s.tolist()) <= set(truth_s.tolist()) and slots <= len(arrow_s) <= 1.25 * slots
    assert segments == pytest.approx(duration_s / 0.2, abs=2)
    assert all(len(strip) == 1 and len(strip[0]) == 2 for strip in recording.column(paths.TRUTH_TRAJECTORY, "strips"))


@pytest.mark.slow
def test_a_2016_run_clips_its_ellipse_and_says_how_big_it_is(tmp_path: Path) -> None:
    runs = Path(__file__).resolve().parents[2] / "shared" / "datasets" / "rollo_2016" / "ekf_runs_280216"
    if not runs.is_dir():
        pytest.skip(f"the 2016 dataset is not at {runs}")
    run = runs / "07fL12R19-EKF-q100-r10wrttime.csv"  # q 100: its 2σ ellipse is 40 m across
    output = tmp_path / "r.rrd"
    assert invoke_rollo(["replay", str(run), "--timing", "seed", "-o", str(output)]).returncode == 0
    recording = read_recording(output)
    # framed as the replay framed it: the estimate, the measurements, the logged estimate
    shown = [
        recording.estimate_rows().pose,
        *(recording.vectors(e, "positions") for e in (paths.MOCAP_POSE, paths.LOGGED_POSE)),
    ]
    extent = framing_of(*shown)
    assert extent is not None
    strips = [np.array(row[0]) for row in recording.column(paths.ESTIMATE_ELLIPSE, "strips")]
    centres = recording.estimate_rows().pose
    reach = max(float(np.max(np.hypot(s[:, 0] - s[:, 0].mean(), s[:, 1] - s[:, 1].mean()))) for s in strips)
    assert reach <= 0.45 * extent[2] * 1.05 and len(centres)
    labels = [row for row in recording.column(paths.ESTIMATE_ELLIPSE, "labels") if row]
    assert labels and all(re.fullmatch(r"2σ ellipse [\d.]+ m across \(drawn clipped\)", row[0]) for row in labels)


@pytest.mark.slow
def test_eval_draws_each_error_on_its_own_axis(tmp_path: Path) -> None:
    run = tmp_path / "sq.rrd"
    assert (
        invoke_rollo(["square", "--order", "1", "--forward-time", "3", "--turn-time", "2", "-o", str(run)]).returncode
        == 0
    )
    assert invoke_rollo(["eval", str(run)]).returncode == 0
    series = read_recording(tmp_path / "sq.eval.rrd")
    for subject in paths.EVAL_SUBJECTS:
        for metric in paths.EVAL_METRICS[:2]:
            assert series.rows(paths.eval_series(metric, subject)) > 10
    assert series.rows(f"{paths.EVAL_NEES_LOG10}/nees") == series.rows(f"{paths.EVAL}/nees/nees")
    # the error against the truth inside the ±2σ the filter claimed: the picture NEES sums up
    error = series.scalar_rows(paths.eval_error("x_mm"), 3)
    assert len(error) == series.rows(f"{paths.EVAL}/nees/nees")
    # the band from the filter's first update (the prior's 2 m would flatten it), in mm
    drawn = np.isfinite(error[:, 1])
    first_update_s = read_recording(run).times_s(paths.MEASUREMENT)[0]
    t_error = series.times_s(paths.eval_error("x_mm"))
    assert np.array_equal(drawn, t_error > first_update_s + 1e-6) and drawn.mean() > 0.95  # ns stamps
    assert np.all(error[drawn, 1] == -error[drawn, 2]) and np.nanmax(error[:, 1]) < 100.0
    assert np.mean(np.abs(error[drawn, 0]) <= error[drawn, 1]) > 0.8
    for subject in ("truth", "estimate", "dead_reckoning"):
        (line,) = [row[0] for row in series.column(f"{paths.EVAL_MAP}/{subject}", "strips") if row]  # not the style's
        assert len(line) > 10
    assert series.run_origin_s() == pytest.approx(read_recording(run).run_origin_s(), abs=1e-6)  # one run time
    blueprint = eval_blueprint_for(paths.APP_SQUARE, (0.0, 0.0, 2.0))
    assert blueprint is not None
    views = {v.name: v for v in _views(blueprint.root_container)}
    assert views["Estimate: APE position (mm)"].origin == paths.eval_series("ape_mm", "estimate")
    assert views["Dead reckoning: APE position (mm)"].origin == paths.eval_series("ape_mm", "dead_reckoning")
    assert views["Aligned against the truth (as scored)"].origin == paths.EVAL_MAP
    assert isinstance(views["Error at the end of an outage (mm) by its length (s)"], rrb.BarChartView)


def test_a_live_run_frames_its_map_on_what_it_drew(tmp_path: Path) -> None:
    # teleop, drive, localize and sim do not know their path beforehand: the blueprint is made
    # again at the end, framed on the truth, mocap and estimate drawn (not on dead reckoning)
    asked: list[Framing | None] = []

    def blueprint(application_id: str, framing: Framing | None, drawn: frozenset[str] | None) -> rrb.Blueprint:
        asked.append(framing)
        return blueprint_for(application_id, framing, drawn)

    recorder = open_recorder(tmp_path / "live.rrd", paths.APP_DRIVE, ViewerOptions(blueprint=blueprint), 1e9)
    t = 1e9 + np.arange(0.0, 2.0, 0.01)
    x_m, y_m = 0.2 + 0.1 * (t - 1e9), np.full(len(t), -0.3)
    recorder.sim_samples(SimSamples(truth=Trajectory(t, np.column_stack([x_m, y_m, np.zeros(len(t))]))))
    recorder.dead_reckoning(Trajectory(t, np.column_stack([np.full(len(t), 50.0), np.zeros(len(t)), np.zeros(len(t))])))
    recorder.close()
    assert asked[0] is None and asked[1] == pytest.approx(framing_of(np.column_stack([x_m, y_m])))
    assert (tmp_path / "live.rbl").stat().st_size > 0


@pytest.mark.slow
def test_an_ellipse_drawn_whole_after_a_clipped_one_has_no_label(tmp_path: Path) -> None:
    """The first ellipse (P₀ = I, 4 m across) is clipped and labelled; every one after it that is
    drawn whole says it has no label, since a row without labels would show the last label logged
    (the viewer's latest-at) on every later ellipse."""
    run, output = tmp_path / "sq.rrd", tmp_path / "r.rrd"
    assert invoke_rollo(["square", "--leg-length", "0.4", "-o", str(run)]).returncode == 0
    assert invoke_rollo(["replay", str(run), "-o", str(output)]).returncode == 0
    labels = read_recording(output).column(paths.ESTIMATE_ELLIPSE, "labels")
    assert re.fullmatch(r"2σ ellipse 4\.0 m across \(drawn clipped\)", labels[0][0])
    assert all(row is not None for row in labels)  # every row says, labelled or not
    assert labels[-1] == [] and sum(1 for row in labels if row == []) > 10


def test_an_outage_is_one_event_and_repeats_are_told_once() -> None:
    """Issue 27, item 5: a replay's outage is one line at its start ("outage of 11.00 s …"), not a
    timeout line and a return line; an event that repeats the one before it is counted."""
    from rollo.filter.types import back_event, outage_spans, rejected_event, timeout_event
    from rollo.record.live_log import Repeats

    events = [
        timeout_event(10.5, 0.5),
        back_event(21.0, 11.0),
        rejected_event(25.0, 40.0, 11.3),
        timeout_event(40.5, 0.5),
    ]
    merged = outage_spans(events)
    assert [(e.t_s, e.text) for e in merged] == [
        (10.5, "outage of 11.00 s without measurements: predicted on odometry alone"),
        (25.0, "measurement rejected: NIS 40.0 > 11.30"),
        (40.5, "no measurement for 0.5 s: predicting on odometry alone"),  # the run ended in it
    ]
    repeats = Repeats()
    said = [line for t in range(5) for line in repeats.take(float(t), "mocap: stream lost", "WARN")]
    said += repeats.take(9.0, "mocap back", "INFO") + repeats.flush()
    assert said == [
        (0.0, "mocap: stream lost", "WARN"),
        (4.0, "(the event above 4 more times: mocap: stream lost)", "WARN"),
        (9.0, "mocap back", "INFO"),
    ]


@pytest.mark.skipif(not (DATASETS / "MRCLAM").is_dir(), reason=f"the MRCLAM dataset is not at {DATASETS}")
def test_a_replay_s_outages_are_a_line_and_a_span_each(tmp_path: Path) -> None:
    out = tmp_path / "m.rrd"
    args = ["replay", str(DATASETS / "MRCLAM" / "MRCLAM_Dataset6"), "--format", "mrclam", "--mocap-rate", "1"]
    assert invoke_rollo([*args, "--vicon-outage", "30,10", "-o", str(out)]).returncode == 0
    recording = read_recording(out)
    texts = [str(t[0]) for t in recording.column(paths.EVENTS, "text")]
    # a line per outage, the ones that say what the line before said folded into a count
    folded = [re.match(r"\(the event above (\d+) more times?: outage of ", t) for t in texts]
    outages = sum(t.startswith("outage of ") for t in texts) + sum(int(m.group(1)) for m in folded if m)
    assert outages >= 20 and not any("measurements back after" in t for t in texts)
    assert len(texts) < outages  # folded
    # one mark where each began and one where each ended
    assert recording.rows(paths.OUTAGE_BEGAN) == recording.rows(paths.OUTAGE_ENDED) + 1 == outages + 1


def _growing(n: int, t0: float = 1.0e9) -> FilterResult:
    """n rows 0.5 s apart at the origin, a measurement in the first half, the covariance growing
    to metres after it (an outage)."""
    t = t0 + np.arange(n) * 0.5
    x = np.zeros((n, 3))
    x[:, 0] = np.linspace(0.0, 0.3, n)
    covariance = np.tile(np.diag([1e-4, 1e-4, 1e-3]), (n, 1, 1)) * (1 + np.arange(n) ** 3)[:, None, None]
    status = np.where(np.arange(n) < n // 2, Status.UPDATE, Status.PREDICTION).astype(np.int8)
    return FilterResult(Trajectory(t, x, covariance), x, np.zeros((n, 3)), np.zeros(n), status == Status.UPDATE, status)


def test_a_live_run_s_ellipse_is_clipped_and_labelled_as_a_replay_s(tmp_path: Path) -> None:
    """Issue 27, item 6: a live outage's ellipse of metres was drawn off the map, unlabelled; it
    is clipped at what the map frames so far and says its true size."""
    recorder = open_recorder(tmp_path / "live.rrd", paths.APP_DRIVE, ViewerOptions(), 1e9, wall_clock=True)
    result = _growing(40)
    for k in range(0, 40, 4):  # in pieces, as the live filter hands them over
        part = result.select(np.arange(len(result)) // 4 == k // 4)
        recorder.filter_rows(part)
    recorder.close()
    recording = read_recording(tmp_path / "live.rrd")
    labels = [row[0] for row in recording.column(paths.ESTIMATE_ELLIPSE, "labels") if row]
    assert labels and all("drawn clipped" in label for label in labels)
    assert float(labels[-1].split(" m across")[0].split()[-1]) > 1.0  # its true size, metres
    strips = recording.column(paths.ESTIMATE_ELLIPSE, "strips")
    reach = max(float(np.max(np.abs(np.asarray(row[0])[:, :2]))) for row in strips if row)
    assert reach < 1.0  # drawn inside what the map frames (a 0.3 m path: 0.5 m at the least)


def test_an_offline_run_draws_no_ellipse_past_its_last_measurement(tmp_path: Path) -> None:
    result = _growing(40)
    output = tmp_path / "off.rrd"
    rec = rr.RecordingStream("rollo_replay")
    rec.save(str(output))
    last_s = float(result.t_s[19])
    times = Timelines(float(result.t_s[0]))
    times.state_origin(rec)
    log_filter(rec, result, styles=Styles(), times=times, bands_until_s=last_s)
    rec.flush()
    rec.disconnect()
    drawn = read_recording(output).times_s(paths.ESTIMATE_ELLIPSE)
    assert len(drawn) and drawn.max() <= last_s + 1e-6  # the smoothed run's last frame drew a 49 m one


def test_every_map_has_a_labelled_scale_bar(tmp_path: Path) -> None:
    """Issue 27, item 3: the grid's cell changes with the zoom; a bar of 1, 2 or 5 × 10ⁿ m,
    labelled, at the bottom left of the framed map says the scale."""
    from rollo.record.markers import nice_step, scale_text

    assert [nice_step(e) for e in (4.0, 0.3, 90.0)] == [1.0, 0.05, 20.0]
    assert [scale_text(v) for v in (1.0, 0.2, 0.005, 20.0)] == ["1 m", "20 cm", "5 mm", "20 m"]
    output = tmp_path / "sq.rrd"
    assert invoke_rollo(["square", "--order", "1", "-o", str(output)]).returncode == 0
    recording = read_recording(output)
    scale = recording.static[paths.MAP_SCALE]
    bar, *ticks = (np.asarray(s) for s in scale.column("LineStrips3D:strips").to_pylist()[0])
    label = scale.column("LineStrips3D:labels").to_pylist()[0][0]
    length = round(float(bar[1, 0] - bar[0, 0]), 5)  # positions are float32
    assert label == scale_text(length) and length in (0.5, 1.0, 2.0) and len(ticks) == 2
    legend = recording.static[paths.MAP_LEGEND].column("Points3D:positions").to_pylist()[0]
    assert bar[0, 1] < min(p[1] for p in legend)  # below the legend, at the bottom of the frame


def test_the_dead_reckoning_is_labelled_where_it_leaves_the_map(tmp_path: Path) -> None:
    """Issue 27, item 3: the map is framed on the estimate, the truth and the mocap; the dead
    reckoning that drifts off it is marked at the frame's edge, with where it ends."""
    from rollo.record.markers import leaving

    t = np.arange(5.0)
    xy = np.array([[0.0, 0.0], [0.5, 0.0], [1.2, 0.1], [3.0, 0.5], [7.0, 2.0]])
    assert leaving(t, xy[:2], (0.0, 0.0, 2.0)) is None
    exit_ = leaving(t, xy, (0.0, 0.0, 2.0))
    assert exit_ is not None
    t_s, edge, label = exit_
    assert t_s == 2.0 and edge.tolist() == pytest.approx([1.0, 0.1])
    assert label == "dead reckoning leaves the map here (it ends at 7.0, 2.0 m)"
    if not (DATASETS / "MRCLAM").is_dir():
        pytest.skip(f"the MRCLAM dataset is not at {DATASETS}")
    out = tmp_path / "m.rrd"
    assert (
        invoke_rollo(
            ["replay", str(DATASETS / "MRCLAM" / "MRCLAM_Dataset6"), "--format", "mrclam", "-o", str(out)]
        ).returncode
        == 0
    )
    labels = [row[0] for row in read_recording(out).column(paths.MAP_MARKERS, "labels") if row]
    assert any(label.startswith("dead reckoning leaves the map here") for label in labels)


def test_every_logging_call_of_a_live_recorder_is_queued_once() -> None:
    """A public Recorder method that writes the stream goes through ``_queued`` exactly once: the
    writer's thread writes it, the viewer's process gets it once. (``text_summary`` lost its
    decorator to ``cross_track``, which had two: follow's summary never reached a viewer and each
    distance reached it twice.)"""
    import ast
    import inspect

    from rollo.run import recording

    (recorder,) = [
        node
        for node in ast.parse(inspect.getsource(recording)).body
        if isinstance(node, ast.ClassDef) and node.name == "Recorder"
    ]
    writers = {
        node.name: [ast.unparse(d) for d in node.decorator_list]
        for node in recorder.body
        if isinstance(node, ast.FunctionDef)
        and not node.name.startswith("_")
        and "self.sink.writing" in ast.unparse(node)
    }
    assert {"text_summary", "cross_track", "path_distance", "filter_rows"} <= set(writers)
    assert {name: decorators for name, decorators in writers.items() if decorators != ["_queued"]} == {}


def test_a_live_recorder_relays_each_call_once(tmp_path: Path) -> None:
    calls: list[str] = []

    class Relay:
        def call(self, name: str, args: tuple[object, ...], kwargs: dict[str, object]) -> None:
            calls.append(name)

    recorder = open_recorder(tmp_path / "live.rrd", paths.APP_FOLLOW, ViewerOptions(), 1e9, wall_clock=True)
    recorder._relay = Relay()  # type: ignore[assignment]  # what the viewer's process would get
    recorder.text_summary("followed")
    recorder.cross_track(1e9 + 1.0, 0.002)
    recorder._relay = None
    recorder.close()
    assert calls == ["text_summary", "cross_track"]
    recording = read_recording(tmp_path / "live.rrd")
    assert recording.rows(paths.FOLLOW_CROSS_TRACK) >= 1 and recording.rows(paths.SUMMARY) == 1

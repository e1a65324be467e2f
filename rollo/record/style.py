"""One colour and one label per source, everywhere: the map, the plots, the eval series.

Styles are static components logged beside an entity's data the first time it is written
(:class:`Styles`), so a column of poses or scalars takes its colour and name without carrying
them row by row.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr

from rollo.record import paths

RGB = tuple[int, int, int]


@dataclass(frozen=True, slots=True)
class Source:
    """Where a pose or a series comes from, as the user reads it."""

    label: str
    color: RGB


# One colour per meaning, across every recording and view; the hues sit at least 15° apart on
# the colour wheel (tests/record/test_palette.py), the greys at least 40 levels apart. A part of
# a meaning (the estimate's ±2σ band, the outage's end) takes its meaning's hue.
EMERGENCY_STOP = Source("emergency stop", (255, 40, 40))  # 0°
CW = Source("cw", (255, 100, 40))  # 17°: the clockwise square's marks
MOCAP = Source("mocap", (255, 160, 40))  # 34°
MEASUREMENT = Source("measurement", (255, 235, 60))  # 54°: a measurement the filter used
RIGHT = Source("right", (200, 255, 60))  # 77°: the right wheel (its command and speed)
LINEAR = Source("linear", (120, 255, 60))  # 101°: a commanded linear velocity
SMOOTHED = Source("smoothed", (60, 230, 90))  # 131°
CCW = Source("ccw", (40, 220, 150))  # 157°: the counter-clockwise square's marks
OUTAGE = Source("outage began", (40, 220, 210))  # 177°: the mocap out (its start and its end)
ESTIMATE = Source("estimate", (60, 150, 255))  # 212°
LEFT = Source("left", (80, 110, 255))  # 230°: the left wheel
LOGGED = Source("2016 estimate", (130, 90, 255))  # 254°
ANGULAR = Source("angular", (180, 80, 255))  # 274°: a commanded angular velocity
PLAN = Source("plan", (235, 60, 255))  # 294°: where a square's commands take the robot in the model
DEAD_RECKONING = Source("dead reckoning", (235, 90, 200))  # 314°
REJECTED = Source("rejected", (255, 60, 130))  # 338°: a measurement the gate refused
TRUTH = Source("truth", (210, 210, 210))  # light grey
BOUND = Source("χ² bound", (130, 130, 130))  # mid grey
RESTART = Source("re-start", (255, 255, 255))  # white
#: Every meaning once: the palette the tests hold to.
MEANINGS = (
    EMERGENCY_STOP,
    CW,
    MOCAP,
    MEASUREMENT,
    RIGHT,
    LINEAR,
    SMOOTHED,
    CCW,
    OUTAGE,
    ESTIMATE,
    LEFT,
    LOGGED,
    ANGULAR,
    PLAN,
    DEAD_RECKONING,
    REJECTED,
    TRUTH,
    BOUND,
    RESTART,
)
#: Every map source, for the legend and the tests.
SOURCES = (PLAN, TRUTH, ESTIMATE, MOCAP, DEAD_RECKONING, LOGGED, MEASUREMENT, REJECTED, SMOOTHED, OUTAGE)
#: Parts of a meaning, in its hue: the ±2σ band the estimate's, lighter; the mocap's return,
#: the end of an outage; the innovation, the measurement's residual.
BAND = Source("±2σ", (150, 195, 255))
MOCAP_BACK = Source("mocap back", OUTAGE.color)
INNOVATION = Source("x (mm)", MEASUREMENT.color)
INNOVATION_Y = Source("y (mm)", (255, 245, 165))  # the measurement's hue, lighter: y beside x
#: part → the meaning whose hue it takes
PARTS = {BAND: ESTIMATE, MOCAP_BACK: OUTAGE, INNOVATION: MEASUREMENT, INNOVATION_Y: MEASUREMENT}
INNOVATION_THETA = Source("θ (°)", MEASUREMENT.color)


#: Where a plot has more points than pixels, each pixel column draws its points' range: a peak
#: is drawn at its height (Rerun's default draws the mean of the min and the max: an 89 mm APE
#: peak at 58 mm). An error series draws its largest value.
KEEP_EXTREMES = rr.components.AggregationPolicy.MinMax
KEEP_LARGEST = rr.components.AggregationPolicy.Max
#: Line widths in plots (UI points): the value over its ±2σ.
VALUE_WIDTH, BAND_WIDTH = 2.0, 0.8


def _line(source: Source, name: str | None = None, *, steps: bool = False, largest: bool = False) -> rr.SeriesLines:
    if steps:  # a command holds until the next one: steps, and every point drawn
        return rr.SeriesLines(
            names=name or source.label, colors=[source.color], interpolation_mode="StepAfter", aggregation_policy="Off"
        )
    policy = KEEP_LARGEST if largest else KEEP_EXTREMES
    return rr.SeriesLines(names=name or source.label, colors=[source.color], aggregation_policy=policy)


def _banded(names: Sequence[str], value: Source, band: Source) -> rr.SeriesLines:
    """A value and its +2σ and −2σ, one entity three series: the value drawn heavier."""
    return rr.SeriesLines(
        names=list(names),
        colors=[value.color, band.color, band.color],
        widths=[VALUE_WIDTH, BAND_WIDTH, BAND_WIDTH],
        aggregation_policy=KEEP_EXTREMES,
    )


def _points(source: Source, name: str | None = None, size: float = 2.5) -> rr.SeriesPoints:
    """Sparse series (one value per measurement): points, not lines drawn across the gaps."""
    return rr.SeriesPoints(names=name or source.label, colors=[source.color], marker_sizes=[size])


#: Line widths on the map, in UI points (negative radii): seen at any zoom.
_TRAIL_UI = -1.2
_ARROW_UI = -2.0
_TRUTH_ARROW_UI = -4.0  # wider, under the estimate's: both seen where they overlap
_TRUTH_TRAIL_UI = -3.0
_TRUTH_POINT_UI = -3.0  # at the arrow's base, where the robot is at the cursor


def _trail(source: Source) -> rr.LineStrips3D:
    return rr.LineStrips3D.from_fields(colors=[source.color], radii=[_TRAIL_UI])


def _mocap_pose(source: Source) -> list[rr.AsComponents]:
    return [rr.Points3D.from_fields(colors=[source.color], radii=[-3.0]), _line(source)]


def _entity_styles() -> dict[str, Sequence[rr.AsComponents]]:
    styles: dict[str, Sequence[rr.AsComponents]] = {
        # the pose glyphs carry their source's name: the map's legend, at the robot
        # the names are in the map's legend (paths.MAP_LEGEND), not on the glyphs: they overlap
        # a pose's row: its point on the map, its heading the heading plot's line
        paths.TRUTH_POSE: [rr.Points3D.from_fields(colors=[TRUTH.color], radii=[_TRUTH_POINT_UI]), _line(TRUTH)],
        paths.TRUTH_ARROW: [rr.Arrows3D.from_fields(colors=[TRUTH.color], radii=[_TRUTH_ARROW_UI])],
        paths.TRUTH_TRAJECTORY: [rr.LineStrips3D.from_fields(colors=[TRUTH.color], radii=[_TRUTH_TRAIL_UI])],
        paths.MOCAP_POSE: _mocap_pose(MOCAP),
        paths.MOCAP_TRAIL: [rr.LineStrips3D.from_fields(colors=[MOCAP.color], radii=[-0.8])],
        paths.ESTIMATE_POSE: [rr.Arrows3D.from_fields(colors=[ESTIMATE.color], radii=[_ARROW_UI])],
        paths.ESTIMATE_ELLIPSE: [rr.LineStrips3D.from_fields(colors=[BAND.color], radii=[-1.0])],
        paths.ESTIMATE_TRAIL: [_trail(ESTIMATE)],
        paths.DEAD_RECKONING_POSE: [rr.Points3D.from_fields(colors=[DEAD_RECKONING.color], radii=[-4.0])],
        paths.DEAD_RECKONING_TRAIL: [_trail(DEAD_RECKONING)],
        paths.MEASUREMENT: [rr.Points3D.from_fields(colors=[MEASUREMENT.color], radii=[-2.5])],
        paths.MEASUREMENT_REJECTED: [rr.Points3D.from_fields(colors=[REJECTED.color], radii=[-3.5])],
        paths.LOGGED_POSE: [rr.Points3D.from_fields(colors=[LOGGED.color], radii=[-4.0])],
        paths.LOGGED_TRAIL: [_trail(LOGGED)],
        paths.SMOOTHED_POSE: [rr.Arrows3D.from_fields(colors=[SMOOTHED.color], radii=[_ARROW_UI])],
        paths.SMOOTHED_TRAIL: [_trail(SMOOTHED)],
        paths.SMOOTHED_ELLIPSE: [rr.LineStrips3D.from_fields(colors=[SMOOTHED.color], radii=[-0.8])],
        paths.MAP_MARKERS: [rr.Points3D.from_fields(show_labels=True)],
        paths.PLAN: [rr.LineStrips3D.from_fields(colors=[PLAN.color], radii=[-0.8])],
        paths.SQUARE_MARKS: [rr.Points3D.from_fields(show_labels=True)],
        paths.OUTAGE_BEGAN: [rr.Points3D.from_fields(colors=[OUTAGE.color], radii=[-5.0])],
        paths.OUTAGE_ENDED: [rr.Points3D.from_fields(colors=[MOCAP_BACK.color], radii=[-5.0])],
        paths.COMMAND_LEFT_PCT: [_line(LEFT, steps=True)],
        paths.COMMAND_RIGHT_PCT: [_line(RIGHT, steps=True)],
        paths.WHEEL_SPEEDS: [
            rr.SeriesLines(
                names=[LEFT.label, RIGHT.label],
                colors=[LEFT.color, RIGHT.color],
                interpolation_mode="StepAfter",
                aggregation_policy="Off",
            )
        ],
        paths.TWIST_LINEAR: [_line(LINEAR, steps=True)],
        paths.TWIST_ANGULAR: [_line(ANGULAR, steps=True)],
        paths.EMERGENCY: [_line(EMERGENCY_STOP, steps=True)],
        paths.FOLLOW_CROSS_TRACK: [_line(ESTIMATE, "estimate, left of its leg", largest=False)],
        paths.FOLLOW_TRUTH_DISTANCE: [_line(TRUTH, "truth, from the path")],
        # (log₁₀ NIS, NIS) a row: the log drawn, the value (what readers take) hidden
        paths.NIS_VALUE: [
            rr.SeriesLines(
                names=["log₁₀ NIS", "NIS"],
                colors=[ESTIMATE.color, ESTIMATE.color],
                visible_series=[True, False],
                aggregation_policy=KEEP_EXTREMES,
            )
        ],
        paths.NIS_LOWER_LOG10: [_line(BOUND, "log₁₀ χ² 2.5 %")],
        paths.NIS_UPPER_LOG10: [_line(BOUND, "log₁₀ χ² 97.5 %")],
        paths.REJECTED_NIS_LOG10: [_points(REJECTED, size=3.0)],
        paths.MOCAP_AVAILABLE: [_line(MEASUREMENT, "mocap available", steps=True)],
        paths.REJECTED_MARKER: [_points(REJECTED, "rejected", size=4.0)],
        paths.RESET_MARKER: [_points(RESTART, size=5.0)],
    }
    for axis in paths.STATE_AXES:
        styles[paths.state_entity(axis)] = [_banded([ESTIMATE.label, "+2σ", "−2σ"], ESTIMATE, BAND)]
        styles[paths.state_series(axis, "logged")] = [_line(LOGGED)]
        styles[paths.smoothed_entity(axis)] = [
            _banded([SMOOTHED.label, "smoothed +2σ", "smoothed −2σ"], SMOOTHED, SMOOTHED)
        ]
    # an update a row: lines that keep their extremes, not points (an hour's 90 000 points a
    # plot took the viewer 20 s a frame in a software renderer; a line is drawn per pixel column)
    styles[paths.INNOVATION_XY] = [
        rr.SeriesLines(
            names=[INNOVATION.label, INNOVATION_Y.label],
            colors=[INNOVATION.color, INNOVATION_Y.color],
            widths=[1.0, 1.0],
            aggregation_policy=KEEP_EXTREMES,
        )
    ]
    styles[paths.INNOVATION_THETA] = [_line(INNOVATION_THETA)]
    for metric in paths.EVAL_METRICS:
        styles[paths.eval_series(metric, "smoothed")] = [_line(SMOOTHED, largest=True)]
        styles[paths.eval_series(metric, "estimate")] = [_line(ESTIMATE, largest=True)]
        styles[paths.eval_series(metric, "dead_reckoning")] = [_line(DEAD_RECKONING, largest=True)]
    styles[f"{paths.EVAL}/nees/nees"] = [_line(ESTIMATE, "NEES")]
    styles[f"{paths.EVAL}/nees/lower_2.5pct"] = [_line(BOUND, "χ² 2.5 %")]
    styles[f"{paths.EVAL}/nees/upper_97.5pct"] = [_line(BOUND, "χ² 97.5 %")]
    for axis in paths.EVAL_ERROR_AXES:
        styles[paths.eval_error(axis)] = [_banded(["estimate − truth", "+2σ", "−2σ"], ESTIMATE, BAND)]
    styles[f"{paths.EVAL_NEES_LOG10}/nees"] = [_line(ESTIMATE, "log₁₀ NEES")]
    styles[f"{paths.EVAL_NEES_LOG10}/lower_2.5pct"] = [_line(BOUND, "log₁₀ χ² 2.5 %")]
    styles[f"{paths.EVAL_NEES_LOG10}/upper_97.5pct"] = [_line(BOUND, "log₁₀ χ² 97.5 %")]
    styles[f"{paths.EVAL_MAP}/truth"] = [rr.LineStrips3D.from_fields(colors=[TRUTH.color], radii=[_TRUTH_TRAIL_UI])]
    styles[f"{paths.EVAL_MAP}/estimate"] = [_trail(ESTIMATE)]
    styles[f"{paths.EVAL_MAP}/dead_reckoning"] = [_trail(DEAD_RECKONING)]
    return styles


@functools.cache
def entity_styles() -> dict[str, Sequence[rr.AsComponents]]:
    """Entity path → its static style, made on first use: a command that only reads recordings
    (export, check) does not build them (where pandas is importable, pyarrow's first conversion
    imports it: 0.25 s)."""
    return _entity_styles()


#: Height above the floor per map entity (m): seen from above, the higher is drawn over the
#: lower, so the estimate is never hidden under the truth it follows.
_LAYERS_M = {
    paths.MOCAP_POSE: 0.002,
    paths.MOCAP_TRAIL: 0.002,
    paths.DEAD_RECKONING_POSE: 0.004,
    paths.DEAD_RECKONING_TRAIL: 0.004,
    paths.LOGGED_POSE: 0.005,
    paths.LOGGED_TRAIL: 0.005,
    paths.ESTIMATE_POSE: 0.006,
    paths.ESTIMATE_TRAIL: 0.006,
    paths.ESTIMATE_ELLIPSE: 0.006,
    paths.SMOOTHED_POSE: 0.007,
    paths.SMOOTHED_TRAIL: 0.007,
    paths.SMOOTHED_ELLIPSE: 0.007,
    paths.MEASUREMENT: 0.008,
    paths.MEASUREMENT_REJECTED: 0.009,
    paths.MAP_MARKERS: 0.01,
    paths.SQUARE_MARKS: 0.01,
    paths.OUTAGE_BEGAN: 0.01,
    paths.OUTAGE_ENDED: 0.01,
    f"{paths.EVAL_MAP}/dead_reckoning": 0.004,
    f"{paths.EVAL_MAP}/estimate": 0.006,
}


def layer_z(entity: str) -> float:
    """The height a map entity is drawn at (m); 0 for the truth and anything not layered."""
    return _LAYERS_M.get(entity, 0.0)


#: The map's legend: what each drawn entity is, in the legend's order.
MAP_SOURCES = (
    (paths.PLAN, PLAN),
    (paths.TRUTH_POSE, TRUTH),
    (paths.ESTIMATE_POSE, ESTIMATE),
    (paths.MOCAP_POSE, MOCAP),
    (paths.MEASUREMENT, MEASUREMENT),
    (paths.MEASUREMENT_REJECTED, REJECTED),
    (paths.DEAD_RECKONING_POSE, DEAD_RECKONING),
    (paths.LOGGED_POSE, LOGGED),
    (paths.SMOOTHED_POSE, SMOOTHED),
    (paths.OUTAGE_BEGAN, OUTAGE),
    (paths.OUTAGE_ENDED, MOCAP_BACK),
)


def _pose_source_styles(source: str) -> dict[str, Sequence[rr.AsComponents]]:
    """The styles that name the measured poses, for a source other than mocap (a bag's AMCL)."""
    return {
        paths.MOCAP_POSE: _mocap_pose(Source(source, MOCAP.color)),
        paths.MOCAP_AVAILABLE: [_line(MEASUREMENT, f"{source} available", steps=True)],
    }


class Styles:
    """Logs an entity's style once per recording, the first time the entity is written.
    ``pose_source`` names the measured poses ("mocap", or a bag's "pose estimate /amcl_pose")
    in the plots and the map's legend."""

    def __init__(self, pose_source: str = MOCAP.label) -> None:
        self._done: set[str] = set()
        self.pose_source = pose_source
        self._last_heading: dict[str, float] = {}

    def continued(self, entity: str, theta_rad: np.ndarray) -> np.ndarray:
        """Headings for a plot, unwrapped and continuing the entity's last plotted one: a turn
        through ±π is drawn as the turn it is, not as a jump across the plot (readers wrap them
        back, :meth:`rollo.record.reader.Recording.headings`). NaN stays NaN."""
        theta = np.array(theta_rad, dtype=np.float64)
        finite = np.isfinite(theta)
        if not finite.any():
            return theta
        last = self._last_heading.get(entity)
        before = [] if last is None else [last]  # the last one plotted: the turn goes on from it
        values = np.unwrap(np.concatenate([before, theta[finite]]))[len(before) :]
        theta[finite] = values
        self._last_heading[entity] = float(values[-1])
        return theta

    def map_sources(self) -> tuple[tuple[str, Source], ...]:
        """:data:`MAP_SOURCES`, the measured poses named by their source."""
        if self.pose_source == MOCAP.label:
            return MAP_SOURCES
        named = {
            MOCAP.label: Source(self.pose_source, MOCAP.color),
            MOCAP_BACK.label: Source(f"{self.pose_source} back", MOCAP_BACK.color),
        }
        return tuple((entity, named.get(source.label, source)) for entity, source in MAP_SOURCES)

    def drawn(self) -> frozenset[str]:
        """The entities written so far: the styled ones and those :meth:`mark` names."""
        return frozenset(self._done)

    def mark(self, *entities: str) -> None:
        """Entities written that have no style (events, keys, the summary): drawn all the same."""
        self._done.update(entities)

    def apply(self, rec: rr.RecordingStream, *entities: str) -> None:
        for entity in entities:
            if entity in self._done:
                continue
            self._done.add(entity)
            own = _pose_source_styles(self.pose_source) if self.pose_source != MOCAP.label else {}
            for style in own.get(entity, entity_styles().get(entity, ())):
                rec.log(entity, style, static=True)


__all__ = [
    "ANGULAR",
    "BAND",
    "CCW",
    "CW",
    "DEAD_RECKONING",
    "EMERGENCY_STOP",
    "ESTIMATE",
    "INNOVATION",
    "LEFT",
    "LINEAR",
    "LOGGED",
    "MAP_SOURCES",
    "MEANINGS",
    "MEASUREMENT",
    "MOCAP",
    "MOCAP_BACK",
    "OUTAGE",
    "PARTS",
    "PLAN",
    "REJECTED",
    "RESTART",
    "RIGHT",
    "SMOOTHED",
    "SOURCES",
    "TRUTH",
    "Source",
    "Styles",
    "entity_styles",
    "layer_z",
]

"""One colour and one label per source, everywhere: the map, the plots, the eval series.

Styles are static components logged beside an entity's data the first time it is written
(:class:`Styles`), so a column of poses or scalars takes its colour and name without carrying
them row by row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import rerun as rr

from rollo.record import paths

RGB = tuple[int, int, int]


@dataclass(frozen=True, slots=True)
class Source:
    """Where a pose or a series comes from, as the user reads it."""

    label: str
    color: RGB


TRUTH = Source("truth", (210, 210, 210))
ESTIMATE = Source("estimate", (60, 170, 255))
MOCAP = Source("mocap", (255, 160, 40))
DEAD_RECKONING = Source("dead reckoning", (235, 90, 200))
LOGGED = Source("2016 estimate", (170, 120, 255))
MEASUREMENT = Source("measurement", (255, 220, 90))
REJECTED = Source("rejected", (255, 40, 40))
SMOOTHED = Source("smoothed", (90, 220, 120))
LEFT = Source("left", (80, 160, 255))
RIGHT = Source("right", (255, 140, 60))
BOUND = Source("χ² bound", (150, 150, 150))
CW = Source("cw", (255, 120, 80))
CCW = Source("ccw", (80, 200, 160))
OUTAGE = Source("outage began", (255, 90, 90))
MOCAP_BACK = Source("mocap back", (120, 230, 120))
RESTART = Source("re-start", (255, 255, 255))
#: Every source, for the legend and the tests (one colour each).
SOURCES = (TRUTH, ESTIMATE, MOCAP, DEAD_RECKONING, LOGGED, MEASUREMENT, REJECTED, SMOOTHED, OUTAGE, MOCAP_BACK)
#: The ±2σ band: the estimate's hue, lighter.
BAND = Source("±2σ", (150, 210, 255))

#: The innovation's axes side by side: x, y, θ each its own colour.
AXIS_SOURCES = {
    "x_m": Source("x (m)", (60, 170, 255)),
    "y_m": Source("y (m)", (90, 220, 120)),
    "theta_rad": Source("θ (rad)", (255, 200, 60)),
}


def _line(source: Source, name: str | None = None, *, steps: bool = False) -> rr.SeriesLines:
    if steps:  # a command holds until the next one: steps, and every point drawn
        return rr.SeriesLines(
            names=name or source.label, colors=[source.color], interpolation_mode="StepAfter", aggregation_policy="Off"
        )
    return rr.SeriesLines(names=name or source.label, colors=[source.color])


def _points(source: Source, name: str | None = None, size: float = 2.5) -> rr.SeriesPoints:
    """Sparse series (one value per measurement): points, not lines drawn across the gaps."""
    return rr.SeriesPoints(names=name or source.label, colors=[source.color], marker_sizes=[size])


#: Line widths on the map, in UI points (negative radii): seen at any zoom.
_TRAIL_UI = -1.2
_ARROW_UI = -2.0
_TRUTH_ARROW_UI = -4.0  # wider, under the estimate's: both seen where they overlap
_TRUTH_TRAIL_UI = -3.0


def _trail(source: Source) -> rr.LineStrips3D:
    return rr.LineStrips3D.from_fields(colors=[source.color], radii=[_TRAIL_UI])


def _entity_styles() -> dict[str, Sequence[rr.AsComponents]]:
    styles: dict[str, Sequence[rr.AsComponents]] = {
        # the pose glyphs carry their source's name: the map's legend, at the robot
        # the names are in the map's legend (paths.MAP_LEGEND), not on the glyphs: they overlap
        paths.TRUTH_POSE: [rr.Arrows3D.from_fields(colors=[TRUTH.color], radii=[_TRUTH_ARROW_UI])],
        paths.TRUTH_TRAJECTORY: [rr.LineStrips3D.from_fields(colors=[TRUTH.color], radii=[_TRUTH_TRAIL_UI])],
        paths.MOCAP_POSE: [rr.Points3D.from_fields(colors=[MOCAP.color], radii=[-3.0])],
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
        paths.SQUARE_MARKS: [rr.Points3D.from_fields(show_labels=True)],
        paths.OUTAGE_BEGAN: [rr.Points3D.from_fields(colors=[OUTAGE.color], radii=[-5.0])],
        paths.OUTAGE_ENDED: [rr.Points3D.from_fields(colors=[MOCAP_BACK.color], radii=[-5.0])],
        paths.COMMAND_LEFT_PCT: [_line(LEFT, steps=True)],
        paths.COMMAND_RIGHT_PCT: [_line(RIGHT, steps=True)],
        paths.WHEEL_SPEED_LEFT: [_line(LEFT, steps=True)],
        paths.WHEEL_SPEED_RIGHT: [_line(RIGHT, steps=True)],
        paths.TWIST_LINEAR: [_line(LEFT, "linear", steps=True)],
        paths.TWIST_ANGULAR: [_line(RIGHT, "angular", steps=True)],
        paths.EMERGENCY: [_line(REJECTED, "emergency stop", steps=True)],
        paths.HEADING_TRUTH: [_line(TRUTH)],
        paths.HEADING_MOCAP: [_points(MOCAP, size=1.5)],
        paths.NIS_VALUE: [_points(ESTIMATE, "NIS")],
        paths.NIS_LOWER: [_line(BOUND, "χ² 2.5 %")],
        paths.NIS_UPPER: [_line(BOUND, "χ² 97.5 %")],
        paths.REJECTED_NIS: [_points(REJECTED, size=3.0)],
        paths.NIS_LOG10: [_points(ESTIMATE, "log₁₀ NIS")],
        paths.NIS_LOWER_LOG10: [_line(BOUND, "log₁₀ χ² 2.5 %")],
        paths.NIS_UPPER_LOG10: [_line(BOUND, "log₁₀ χ² 97.5 %")],
        paths.REJECTED_NIS_LOG10: [_points(REJECTED, size=3.0)],
        paths.MOCAP_AVAILABLE: [_line(MEASUREMENT, "mocap available", steps=True)],
        paths.REJECTED_MARKER: [_points(REJECTED, "rejected", size=4.0)],
        paths.RESET_MARKER: [_points(RESTART, size=5.0)],
    }
    for axis in paths.STATE_AXES:
        styles[paths.state_entity(axis)] = [
            rr.SeriesLines(names=[ESTIMATE.label, "+2σ", "−2σ"], colors=[ESTIMATE.color, BAND.color, BAND.color])
        ]
        styles[paths.state_series(axis, "logged")] = [_line(LOGGED)]
        styles[paths.smoothed_entity(axis)] = [
            rr.SeriesLines(names=[SMOOTHED.label, "smoothed +2σ", "smoothed −2σ"], colors=[SMOOTHED.color] * 3)
        ]
    xy = (AXIS_SOURCES["x_m"], AXIS_SOURCES["y_m"])
    styles[paths.INNOVATION_XY] = [
        rr.SeriesPoints(names=[a.label for a in xy], colors=[a.color for a in xy], marker_sizes=[2.5, 2.5])
    ]
    styles[paths.INNOVATION_THETA] = [_points(AXIS_SOURCES["theta_rad"])]
    for metric in ("ape_m", "ape_heading_deg", "rpe_m"):
        styles[paths.eval_series(metric, "smoothed")] = [_line(SMOOTHED)]
        styles[paths.eval_series(metric, "estimate")] = [_line(ESTIMATE)]
        styles[paths.eval_series(metric, "dead_reckoning")] = [_line(DEAD_RECKONING)]
    styles[f"{paths.EVAL}/nees/nees"] = [_line(ESTIMATE, "NEES")]
    styles[f"{paths.EVAL}/nees/lower_2.5pct"] = [_line(BOUND, "χ² 2.5 %")]
    styles[f"{paths.EVAL}/nees/upper_97.5pct"] = [_line(BOUND, "χ² 97.5 %")]
    for axis in paths.STATE_AXES:
        styles[paths.eval_error(axis)] = [
            rr.SeriesLines(names=["estimate − truth", "+2σ", "−2σ"], colors=[ESTIMATE.color, BAND.color, BAND.color])
        ]
    styles[f"{paths.EVAL_NEES_LOG10}/nees"] = [_points(ESTIMATE, "log₁₀ NEES", size=1.5)]
    styles[f"{paths.EVAL_NEES_LOG10}/lower_2.5pct"] = [_line(BOUND, "log₁₀ χ² 2.5 %")]
    styles[f"{paths.EVAL_NEES_LOG10}/upper_97.5pct"] = [_line(BOUND, "log₁₀ χ² 97.5 %")]
    styles[f"{paths.EVAL_MAP}/truth"] = [rr.LineStrips3D.from_fields(colors=[TRUTH.color], radii=[_TRUTH_TRAIL_UI])]
    styles[f"{paths.EVAL_MAP}/estimate"] = [_trail(ESTIMATE)]
    styles[f"{paths.EVAL_MAP}/dead_reckoning"] = [_trail(DEAD_RECKONING)]
    return styles


#: Entity path → its static style.
ENTITY_STYLES = _entity_styles()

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
        paths.HEADING_MOCAP: [_points(Source(source, MOCAP.color), size=1.5)],
        paths.MOCAP_AVAILABLE: [_line(MEASUREMENT, f"{source} available", steps=True)],
    }


class Styles:
    """Logs an entity's style once per recording, the first time the entity is written.
    ``pose_source`` names the measured poses ("mocap", or a bag's "pose estimate /amcl_pose")
    in the plots and the map's legend."""

    def __init__(self, pose_source: str = MOCAP.label) -> None:
        self._done: set[str] = set()
        self.pose_source = pose_source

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
        """The entities styled so far: the ones that were written."""
        return frozenset(self._done)

    def apply(self, rec: rr.RecordingStream, *entities: str) -> None:
        for entity in entities:
            if entity in self._done:
                continue
            self._done.add(entity)
            own = _pose_source_styles(self.pose_source) if self.pose_source != MOCAP.label else {}
            for style in own.get(entity, ENTITY_STYLES.get(entity, ())):
                rec.log(entity, style, static=True)


__all__ = [
    "BAND",
    "CCW",
    "CW",
    "DEAD_RECKONING",
    "ENTITY_STYLES",
    "ESTIMATE",
    "LEFT",
    "LOGGED",
    "MAP_SOURCES",
    "MEASUREMENT",
    "MOCAP",
    "MOCAP_BACK",
    "OUTAGE",
    "REJECTED",
    "RESTART",
    "RIGHT",
    "SMOOTHED",
    "SOURCES",
    "TRUTH",
    "Source",
    "Styles",
    "layer_z",
]

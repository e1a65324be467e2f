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
#: Every source, for the legend and the tests (one colour each).
SOURCES = (TRUTH, ESTIMATE, MOCAP, DEAD_RECKONING, LOGGED, MEASUREMENT, REJECTED, SMOOTHED)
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


def _entity_styles() -> dict[str, Sequence[rr.AsComponents]]:
    styles: dict[str, Sequence[rr.AsComponents]] = {
        # the pose glyphs carry their source's name: the map's legend, at the robot
        paths.TRUTH_POSE: [rr.Arrows3D.from_fields(colors=[TRUTH.color], labels=[TRUTH.label], show_labels=True)],
        paths.TRUTH_TRAJECTORY: [rr.LineStrips3D.from_fields(colors=[TRUTH.color])],
        paths.MOCAP_POSE: [rr.Points3D.from_fields(colors=[MOCAP.color], radii=[0.006])],
        paths.MOCAP_TRAIL: [rr.LineStrips3D.from_fields(colors=[MOCAP.color])],
        paths.ESTIMATE_POSE: [
            rr.Arrows3D.from_fields(colors=[ESTIMATE.color], labels=[ESTIMATE.label], show_labels=True)
        ],
        paths.ESTIMATE_ELLIPSE: [rr.LineStrips3D.from_fields(colors=[BAND.color])],
        paths.DEAD_RECKONING_POSE: [
            rr.Points3D.from_fields(
                colors=[DEAD_RECKONING.color], radii=[0.006], labels=[DEAD_RECKONING.label], show_labels=True
            )
        ],
        paths.MEASUREMENT: [rr.Points3D.from_fields(colors=[MEASUREMENT.color], radii=[0.005])],
        paths.MEASUREMENT_REJECTED: [rr.Points3D.from_fields(colors=[REJECTED.color], radii=[0.01])],
        paths.LOGGED_POSE: [
            rr.Points3D.from_fields(colors=[LOGGED.color], radii=[0.005], labels=[LOGGED.label], show_labels=True)
        ],
        paths.COMMAND_LEFT_PCT: [_line(LEFT, steps=True)],
        paths.COMMAND_RIGHT_PCT: [_line(RIGHT, steps=True)],
        paths.WHEEL_SPEED_LEFT: [_line(LEFT, steps=True)],
        paths.WHEEL_SPEED_RIGHT: [_line(RIGHT, steps=True)],
        paths.TWIST_LINEAR: [_line(LEFT, "linear", steps=True)],
        paths.TWIST_ANGULAR: [_line(RIGHT, "angular", steps=True)],
        paths.EMERGENCY: [_line(REJECTED, "emergency stop", steps=True)],
        paths.HEADING_TRUTH: [_line(TRUTH)],
        paths.HEADING_MOCAP: [_line(MOCAP)],
        paths.NIS_VALUE: [_line(ESTIMATE, "NIS")],
        paths.NIS_LOWER: [_line(BOUND, "χ² 2.5 %")],
        paths.NIS_UPPER: [_line(BOUND, "χ² 97.5 %")],
        paths.REJECTED_NIS: [rr.SeriesPoints(names="rejected", colors=[REJECTED.color], marker_sizes=[3.0])],
    }
    for axis in paths.STATE_AXES:
        styles[paths.state_series(axis, "estimate")] = [_line(ESTIMATE)]
        styles[paths.state_series(axis, "plus_2sigma")] = [_line(BAND, "+2σ")]
        styles[paths.state_series(axis, "minus_2sigma")] = [_line(BAND, "−2σ")]
        styles[paths.state_series(axis, "logged")] = [_line(LOGGED)]
        styles[paths.innovation_series(axis)] = [_line(AXIS_SOURCES[axis])]
    for metric in ("ape_m", "rpe_per_m_m"):
        styles[f"{paths.EVAL}/{metric}/estimate"] = [_line(ESTIMATE)]
        styles[f"{paths.EVAL}/{metric}/dead_reckoning"] = [_line(DEAD_RECKONING)]
    styles[f"{paths.EVAL}/nees/nees"] = [_line(ESTIMATE, "NEES")]
    styles[f"{paths.EVAL}/nees/lower_2.5pct"] = [_line(BOUND, "χ² 2.5 %")]
    styles[f"{paths.EVAL}/nees/upper_97.5pct"] = [_line(BOUND, "χ² 97.5 %")]
    return styles


#: Entity path → its static style.
ENTITY_STYLES = _entity_styles()


class Styles:
    """Logs an entity's style once per recording, the first time the entity is written."""

    def __init__(self) -> None:
        self._done: set[str] = set()

    def apply(self, rec: rr.RecordingStream, *entities: str) -> None:
        for entity in entities:
            if entity in self._done:
                continue
            self._done.add(entity)
            for style in ENTITY_STYLES.get(entity, ()):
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
    "MEASUREMENT",
    "MOCAP",
    "REJECTED",
    "RIGHT",
    "SMOOTHED",
    "SOURCES",
    "TRUTH",
    "Source",
    "Styles",
]

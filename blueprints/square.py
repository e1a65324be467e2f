"""Blueprint of square-test (and simulator) recordings: map, time series, events, summary."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.record import paths

#: (centre x m, centre y m, extent m) the top-down camera frames.
Focus = tuple[float, float, float]
#: Default framing: a square test's 1.8 m legs, either direction, from the origin.
DEFAULT_FOCUS: Focus = (0.9, 0.0, 4.0)
#: Eye height per metre of extent to frame (the viewer's default field of view is about 55°).
_HEIGHT_PER_EXTENT = 1.2


def map_view(name: str = "Map (top-down)", focus: Focus | None = None) -> rrb.Spatial3DView:
    """Top-down map of the floor: x right, y up, heading counter-clockwise."""
    cx, cy, extent = focus or DEFAULT_FOCUS
    grid = 0.5 if extent > 1.5 else 0.1
    return rrb.Spatial3DView(
        name=name,
        origin=paths.WORLD,
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=(cx, cy, _HEIGHT_PER_EXTENT * extent),
            look_target=(cx, cy, 0.0),
            eye_up=(0.0, 1.0, 0.0),
        ),
        line_grid=rrb.LineGrid3D(visible=True, spacing=grid),
    )


def square_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view(focus=focus),
            rrb.Vertical(
                rrb.TimeSeriesView(name="Commanded level (%)", origin=paths.COMMAND_PCT),
                rrb.TimeSeriesView(name="Wheel speeds (rad/s, modelled)", origin=paths.WHEEL_SPEED),
                rrb.TimeSeriesView(name="Heading (rad)", origin=paths.HEADING),
            ),
            rrb.Vertical(
                rrb.TextLogView(name="Events", origin=paths.EVENTS),
                rrb.TextDocumentView(name="Summary", origin=paths.SUMMARY),
                row_shares=[2, 1],
            ),
            column_shares=[3, 2, 2],
        ),
        rrb.TimePanel(timeline=paths.TIMELINE, state="expanded"),
        rrb.SelectionPanel(state="collapsed"),
    )

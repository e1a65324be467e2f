"""Blueprint of square-test (and simulator) recordings: map, time series, events, summary."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.record import paths

#: Where the top-down camera sits: above the middle of a 1.8 m square run either way.
_EYE_HEIGHT_M = 6.0


def map_view(name: str = "Map (top-down)") -> rrb.Spatial3DView:
    """Top-down map of the floor: x right, y up, heading counter-clockwise."""
    return rrb.Spatial3DView(
        name=name,
        origin=paths.WORLD,
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=(0.9, 0.0, _EYE_HEIGHT_M),
            look_target=(0.9, 0.0, 0.0),
            eye_up=(0.0, 1.0, 0.0),
        ),
        line_grid=rrb.LineGrid3D(visible=True, spacing=0.5),
    )


def square_blueprint() -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view(),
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

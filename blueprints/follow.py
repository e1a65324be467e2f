"""Blueprint of ``rollo follow`` recordings: the map with the path, the distance from the path
over time, the robot's commands, the filter, events and the result."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, events_view, filter_tabs, map_view, panels, series_view
from rollo.record import paths


def follow_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view(focus=focus),
            rrb.Tabs(
                rrb.Vertical(
                    series_view("Distance from the path (mm)", paths.FOLLOW_PLOT),
                    series_view("Commanded level (%)", paths.COMMAND_PCT),
                    series_view("Wheel speeds (rad/s, modelled)", paths.WHEEL_SPEED),
                    name="Follow",
                ),
                *filter_tabs(),
            ),
            rrb.Vertical(
                events_view(),
                rrb.TextDocumentView(name="Result", origin=paths.SUMMARY),
                row_shares=[3, 1],
            ),
            column_shares=[3, 2, 2],
        ),
        *panels(),
    )

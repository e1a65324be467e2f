"""Blueprint of square-test (and simulator) recordings: map, time series, events, summary."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, events_view, filter_tabs, map_view, panels, series_view
from rollo.record import paths


def square_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view(focus=focus),
            rrb.Tabs(
                rrb.Vertical(
                    series_view("Commanded level (%)", paths.COMMAND_PCT),
                    series_view("Wheel speeds (rad/s, modelled)", paths.WHEEL_SPEED),
                    series_view("Heading (rad, unwrapped)", paths.WORLD, list(paths.HEADING_SERIES)),
                    name="Robot",
                ),
                *filter_tabs(),
            ),
            rrb.Vertical(
                events_view(),
                rrb.TextDocumentView(name="Summary", origin=paths.SUMMARY),
                rrb.Spatial2DView(name="UMBmark return errors (mm)", origin=paths.UMBMARK),
                row_shares=[3, 2, 3],
            ),
            column_shares=[3, 2, 2],
        ),
        *panels(),
    )

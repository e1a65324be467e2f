"""Blueprint of square-test (and simulator) recordings: map, time series, events, summary."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, filter_views, map_view
from rollo.record import paths


def square_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view(focus=focus),
            rrb.Tabs(
                rrb.Vertical(
                    rrb.TimeSeriesView(name="Commanded level (%)", origin=paths.COMMAND_PCT),
                    rrb.TimeSeriesView(name="Wheel speeds (rad/s, modelled)", origin=paths.WHEEL_SPEED),
                    rrb.TimeSeriesView(name="Heading (rad)", origin=paths.HEADING),
                    name="Robot",
                ),
                rrb.Vertical(*filter_views(), name="Filter"),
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

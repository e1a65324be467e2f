"""Blueprint of live driving recordings (teleop, drive): map, commands, wheel speeds, events."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, filter_views, map_view
from rollo.record import paths


def teleop_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view(focus=focus),
            rrb.Tabs(
                rrb.Vertical(
                    rrb.TimeSeriesView(name="Command (unit range)", origin=paths.TWIST),
                    rrb.TimeSeriesView(name="Commanded level (%)", origin=paths.COMMAND_PCT),
                    rrb.TimeSeriesView(name="Wheel speeds (rad/s, modelled)", origin=paths.WHEEL_SPEED),
                    rrb.TimeSeriesView(name="Emergency stop", origin=paths.EMERGENCY),
                    row_shares=[2, 2, 2, 1],
                    name="Robot",
                ),
                rrb.Vertical(*filter_views(), name="Filter"),
            ),
            rrb.Vertical(
                rrb.TextLogView(name="Keys", origin=paths.KEY),
                rrb.TextLogView(name="Events", origin=paths.EVENTS),
            ),
            column_shares=[3, 2, 2],
        ),
        rrb.TimePanel(timeline=paths.TIMELINE, state="expanded"),
        rrb.SelectionPanel(state="collapsed"),
    )

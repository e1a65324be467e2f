"""Blueprint of filter recordings (replay): map with estimate and ellipse, state bands, NIS."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, filter_views, map_view
from rollo.record import paths


def filter_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view("Map: estimate, 2σ ellipse, measurements, dead reckoning", focus),
            rrb.Vertical(*filter_views()[:3]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="Innovation", origin=paths.INNOVATION),
                rrb.TimeSeriesView(name="NIS and χ²(3) bounds", origin=paths.NIS),
                rrb.TextLogView(name="Events", origin=paths.EVENTS),
            ),
            column_shares=[3, 2, 2],
        ),
        rrb.TimePanel(timeline=paths.TIMELINE, state="expanded"),
        rrb.SelectionPanel(state="collapsed"),
    )

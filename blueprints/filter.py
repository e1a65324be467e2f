"""Blueprint of filter recordings (replay): map with estimate and ellipse, state bands, NIS."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, events_view, filter_views, innovation_views, map_view, panels, series_view
from rollo.record import paths


def filter_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view("Map: estimate, 2σ ellipse, measurements, dead reckoning", focus),
            rrb.Vertical(*filter_views()[:3]),
            rrb.Vertical(
                *innovation_views(),
                series_view("NIS and χ²(3) bounds", paths.NIS),
                events_view(),
            ),
            column_shares=[3, 2, 2],
        ),
        *panels(),
    )

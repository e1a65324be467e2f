"""Blueprint of filter recordings (replay): map with estimate and ellipse, state bands, NIS."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import (
    Focus,
    events_view,
    filter_views,
    innovation_views,
    map_view,
    markers_view,
    nis_view,
    panels,
)
from rollo.record import paths


def filter_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    return rrb.Blueprint(
        rrb.Horizontal(
            # a replay's mocap is its measurements: drawn once, over the last second
            map_view("Map: estimate, 2σ ellipse, measurements, dead reckoning", focus, recent=paths.MOCAP_POSE),
            rrb.Vertical(*filter_views()[:3], markers_view(), row_shares=[3, 3, 3, 2]),
            rrb.Vertical(
                *innovation_views(),
                nis_view(),
                events_view(),
            ),
            column_shares=[3, 2, 2],
        ),
        *panels(),
    )

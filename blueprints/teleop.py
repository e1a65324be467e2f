"""Blueprint of live driving recordings (teleop, drive, localize): map, commands, wheel speeds,
emergency stops, the filter, keys and events (a recording's layout leaves out what it lacks:
drive has no keys, a run without mocap no filter)."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, events_view, filter_tabs, map_view, markers_view, panels, series_view
from rollo.record import paths


def teleop_blueprint(focus: Focus | None = None, *, keys: bool = True) -> rrb.Blueprint:
    """Teleop's layout; ``keys=False`` for drive and localize, which take no keys (their shipped
    .rbl, which a viewer gets for a recording without its own, then has no empty Keys view)."""
    return rrb.Blueprint(
        rrb.Horizontal(
            map_view(focus=focus),
            rrb.Tabs(
                rrb.Vertical(
                    series_view("Command (unit range)", paths.TWIST),
                    series_view("Commanded level (%)", paths.COMMAND_PCT),
                    series_view("Wheel speeds (rad/s, modelled)", paths.WHEEL_SPEED),
                    markers_view(paths.EMERGENCY),
                    row_shares=[2, 2, 2, 1],
                    name="Robot",
                ),
                *filter_tabs(paths.EMERGENCY),
            ),
            rrb.Vertical(events_view("Keys", paths.KEY), events_view()) if keys else events_view(),
            column_shares=[3, 2, 2],
        ),
        *panels(),
    )


def commanded_blueprint(focus: Focus | None = None) -> rrb.Blueprint:
    """Drive's and localize's layout: teleop's without its Keys view (their commands come over UDP)."""
    return teleop_blueprint(focus, keys=False)

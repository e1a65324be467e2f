"""Views the blueprints share: the top-down map and the filter's time series."""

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


def filter_views() -> list[rrb.View]:
    """The filter's time series: each state with its ±2σ band, the innovation, NIS."""
    return [
        *[rrb.TimeSeriesView(name=f"{axis} with ±2σ", origin=f"{paths.STATE}/{axis}") for axis in paths.STATE_AXES],
        rrb.TimeSeriesView(name="Innovation", origin=paths.INNOVATION),
        rrb.TimeSeriesView(name="NIS and χ²(3) bounds", origin=paths.NIS),
    ]

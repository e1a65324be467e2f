"""Views the blueprints share: the top-down map and the filter's time series."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.record import paths

#: (centre x m, centre y m, extent m) the top-down camera frames.
Focus = tuple[float, float, float]
#: Default framing: a square test's 1.8 m legs, either direction, from the origin.
DEFAULT_FOCUS: Focus = (0.9, 0.0, 4.0)
#: Eye height per metre of extent to frame: the viewer sees about 45° up and down and 34° across
#: in a map view of the default layout (taller than wide), so 1.65 shows the extent across.
_HEIGHT_PER_EXTENT = 1.65


#: The timeline every row is on (a tuple: the views' ranges are given per timeline).
TIMELINES = (paths.RUN_TIMELINE,)


def _ranges(start: rrb.TimeRangeBoundary, end: rrb.TimeRangeBoundary) -> list[rrb.VisibleTimeRange]:
    return [rrb.VisibleTimeRange(timeline, start=start, end=end) for timeline in TIMELINES]


#: Trails and markers: everything from the start to the cursor, nothing after it.
UP_TO_CURSOR = rrb.VisibleTimeRanges(
    _ranges(rrb.TimeRangeBoundary.infinite(), rrb.TimeRangeBoundary.cursor_relative(seconds=0.0))
)
#: The measurements of the last second: the updates that just happened.
RECENT = rrb.VisibleTimeRanges(
    _ranges(rrb.TimeRangeBoundary.cursor_relative(seconds=-1.0), rrb.TimeRangeBoundary.cursor_relative(seconds=0.0))
)


def map_view(
    name: str = "Map (top-down)",
    focus: Focus | None = None,
    origin: str = paths.WORLD,
    recent: str = paths.MEASUREMENT,
) -> rrb.Spatial3DView:
    """Top-down map of the floor: x right, y up, heading counter-clockwise; the poses at the
    cursor, the trails and markers up to it, the ``recent`` measurements over the last second
    (a replay's: its mocap, which is its measurements)."""
    cx, cy, extent = focus or DEFAULT_FOCUS
    grid = 0.5 if extent > 1.5 else 0.1
    overrides: dict[str, rrb.VisibleTimeRanges] = dict.fromkeys(paths.MAP_HISTORY, UP_TO_CURSOR)
    overrides[recent] = RECENT
    return rrb.Spatial3DView(
        name=name,
        origin=origin,
        overrides=overrides,  # type: ignore[arg-type]
        eye_controls=rrb.EyeControls3D(
            kind=rrb.Eye3DKind.Orbital,
            position=(cx, cy, _HEIGHT_PER_EXTENT * extent),
            look_target=(cx, cy, 0.0),
            eye_up=(0.0, 1.0, 0.0),
        ),
        line_grid=rrb.LineGrid3D(visible=True, spacing=grid),
    )


#: Plots show the whole run, not a window around the cursor: all of it queried, all of it on the axis.
WHOLE_RUN = _ranges(rrb.TimeRangeBoundary.infinite(), rrb.TimeRangeBoundary.infinite())
WHOLE_AXIS = rrb.TimeAxis(
    view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
)


def series_view(
    name: str, origin: str, contents: list[str] | None = None, *, legend: bool = True
) -> rrb.TimeSeriesView:
    """A time series over the whole run, its legend in a corner (``contents``: some of
    ``origin``'s series only; ``legend`` False where the title says what the lines are)."""
    return rrb.TimeSeriesView(
        name=name,
        origin=origin,
        contents=contents or "$origin/**",
        time_ranges=WHOLE_RUN,
        axis_x=WHOLE_AXIS,
        plot_legend=rrb.PlotLegend("LeftTop", visible=legend),
    )


def innovation_views() -> list[rrb.TimeSeriesView]:
    """The innovation, one unit an axis: x and y (mm) together, θ (°) apart."""
    return [
        series_view("Innovation x, y (mm)", paths.INNOVATION_XY),
        series_view("Innovation θ (°)", paths.INNOVATION_THETA),
    ]


def events_view(name: str = "Events", origin: str = paths.EVENTS) -> rrb.TextLogView:
    """A text log with the time and the message only (entity path and level take the width)."""
    return rrb.TextLogView(
        name=name,
        origin=origin,
        columns=rrb.TextLogColumns(
            timeline_columns=[
                rrb.encodings.TimelineColumn(paths.RUN_TIMELINE),
            ],
            text_log_columns=[
                rrb.encodings.TextLogColumn("Body"),
                rrb.encodings.TextLogColumn("EntityPath", visible=False),
                rrb.encodings.TextLogColumn("LogLevel", visible=False),
            ],
        ),
    )


def panels() -> list[rrb.BlueprintPart]:
    """Side panels out of the way, the time bar kept, playback paused at the start."""
    return [
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(timeline=paths.RUN_TIMELINE, state="collapsed", play_state="paused"),
    ]


def nis_view() -> rrb.TimeSeriesView:
    """NIS on a log scale: values near 0 and the 9.35 bound both readable."""
    return series_view("log₁₀ NIS and the χ²(3) 95 % band", paths.NIS_LOG10_PLOT)


def markers_view(*extra: str) -> rrb.TimeSeriesView:
    """The events strip under the plots: when the mocap was there (1) or out (0), rejections and
    re-starts as points (and ``extra`` series, e.g. the emergency stop)."""
    contents = [f"+ {paths.MARKERS}/**", *(f"+ {entity}" for entity in extra)]
    return series_view("Mocap available, rejections, re-starts", paths.PLOTS, contents)


#: The state axes' plot titles: the value's unit, and what the lines are (the legend is off:
#: it would cover a quarter of the data).
STATE_TITLES = {
    "x_m": "x (m) with ±2σ",
    "y_m": "y (m) with ±2σ",
    "theta_rad": "θ (rad, unwrapped) with ±2σ",
}


def state_views() -> list[rrb.View]:
    """Each state with its ±2σ band, and the smoother's (and a 2016 run's logged estimate)
    beside it when the run has one."""
    return [
        series_view(
            STATE_TITLES[axis],
            paths.PLOTS,
            [f"+ {paths.STATE}/{axis}/**", f"+ {paths.smoothed_entity(axis)}"],
            legend=False,
        )
        for axis in paths.STATE_AXES
    ]


def filter_views() -> list[rrb.View]:
    """The filter's time series: each state with its ±2σ band, the innovation, NIS."""
    return [*state_views(), *innovation_views(), nis_view(), markers_view()]


def filter_tabs(*extra: str) -> list[rrb.Vertical]:
    """The filter's plots on two tabs, four plots at most a tab (seven stacked were 100 px
    each, their axes a single "0"): the states, then the innovation and NIS; the events strip
    under each (``extra``: its other series, e.g. the emergency stop)."""
    return [
        rrb.Vertical(*state_views(), markers_view(*extra), row_shares=[3, 3, 3, 2], name="Filter"),
        rrb.Vertical(*innovation_views(), nis_view(), markers_view(*extra), row_shares=[3, 3, 3, 2], name="Innovation"),
    ]

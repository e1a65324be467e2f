"""What happened, drawn where and when it happened: the mocap's outages and returns, gate
rejections, re-starts and emergency stops, as a strip of steps and points under the plots and
as labelled points on the map (shown from the start to the cursor)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from rollo.numerics.availability import Availability
from rollo.record import paths
from rollo.record.style import Styles, layer_z
from rollo.record.timeline import Timelines

#: The marker's y in the events strip: the step series is 0 or 1, the points sit between.
_POINT_Y = 0.5


def log_availability(
    rec: rr.RecordingStream,
    styles: Styles,
    times: Timelines,
    availability: Availability,
    measured_s: np.ndarray,
    end_s: float,
    t_s: np.ndarray,
    xy: np.ndarray,
) -> None:
    """The step series and, on the map, where each outage began and where the mocap came back
    (``t_s``, ``xy``: the estimate's rows, to place them)."""
    stamps, values, gaps, changes = availability.steps(measured_s, end_s)
    if not len(stamps):
        return
    styles.apply(rec, paths.MOCAP_AVAILABLE)
    rec.send_columns(paths.MOCAP_AVAILABLE, indexes=times.columns(stamps), columns=rr.Scalars.columns(scalars=values))
    if not len(t_s):
        return
    # dots, not labels: a run with an outage every 30 s would bury the map in text; one at each
    # end of an outage (a live run's pieces each end on a hold of the value: not an outage again)
    for entity, rows in (
        (paths.OUTAGE_BEGAN, (values == 0.0) & changes),
        (paths.OUTAGE_ENDED, (values == 1.0) & changes & ~np.isnan(gaps)),  # not the first rise
    ):
        if rows.any():
            styles.apply(rec, entity)
            where = xy[np.clip(np.searchsorted(t_s, stamps[rows]), 0, len(t_s) - 1)]
            z = np.full(int(rows.sum()), layer_z(entity))
            rec.send_columns(
                entity,
                indexes=times.columns(stamps[rows]),
                columns=rr.Points3D.columns(positions=np.column_stack([where, z])),
            )


def log_map_markers(
    rec: rr.RecordingStream,
    times: Timelines,
    t_s: np.ndarray,
    xy: np.ndarray,
    labels: list[str],
    colors: list[tuple[int, int, int]],
    entity: str = paths.MAP_MARKERS,
) -> None:
    """Labelled points on the map, one row each."""
    count = len(t_s)
    rec.send_columns(
        entity,
        indexes=times.columns(t_s),
        columns=rr.Points3D.columns(
            positions=np.column_stack([xy[:, 0], xy[:, 1], np.full(count, layer_z(entity))]),
            labels=labels,
            colors=colors,
            radii=[-6.0] * count,
        ),
    )


def log_point_markers(rec: rr.RecordingStream, styles: Styles, times: Timelines, entity: str, t_s: np.ndarray) -> None:
    """Points in the events strip (rejections, re-starts)."""
    if len(t_s):
        styles.apply(rec, entity)
        rec.send_columns(
            entity, indexes=times.columns(t_s), columns=rr.Scalars.columns(scalars=np.full(len(t_s), _POINT_Y))
        )


#: Legend rows apart, and its top-left corner from the framing's centre, as fractions of the
#: framed extent: above and left of the data, which the framing keeps within ±0.39 of it.
_LEGEND_ROW = 0.035
_LEGEND_LEFT = -0.38
_LEGEND_TOP = 0.58


def log_legend(
    rec: rr.RecordingStream, sources: list[tuple[str, tuple[int, int, int]]], framing: tuple[float, float, float]
) -> None:
    """The map's legend, static: a dot in each source's colour with its name, in a column at the
    top left of the framed map (``framing``: centre x, centre y, extent, m)."""
    if not sources:
        return
    cx, cy, extent = framing
    rows = np.arange(len(sources), dtype=np.float64)
    x = np.full(len(sources), cx + _LEGEND_LEFT * extent)
    y = cy + (_LEGEND_TOP - rows * _LEGEND_ROW) * extent
    rec.log(
        paths.MAP_LEGEND,
        rr.Points3D(
            np.column_stack([x, y, np.zeros(len(sources))]),
            labels=[label for label, _ in sources],
            colors=[color for _, color in sources],
            radii=-5.0,
            show_labels=True,
        ),
        static=True,
    )


__all__ = [
    "log_availability",
    "log_legend",
    "log_map_markers",
    "log_point_markers",
]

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


def nice_step(reach: float, ticks: int = 4) -> float:
    """A spacing of 1, 2 or 5 × 10ⁿ giving about ``ticks`` steps on ``reach``."""
    raw = max(reach, 1e-9) / ticks
    power = 10.0 ** np.floor(np.log10(raw))
    return float(min((m * power for m in (1.0, 2.0, 5.0, 10.0)), key=lambda step: abs(step - raw)))


def scale_text(length_m: float) -> str:
    """A scale bar's label: ``1 m``, ``20 cm``, ``5 mm``."""
    if length_m >= 1.0:
        return f"{length_m:g} m"
    if length_m >= 0.01:
        return f"{length_m * 100:g} cm"
    return f"{length_m * 1000:g} mm"


def log_scale_bar(rec: rr.RecordingStream, framing: tuple[float, float, float], color: tuple[int, int, int]) -> None:
    """A labelled scale bar at the bottom left of the framed map, static: about a quarter of the
    extent, 1, 2 or 5 × 10ⁿ m long, with end ticks (the grid's cell changes with the zoom)."""
    cx, cy, extent = framing
    length = nice_step(extent, 4)
    x0, y0 = cx + _LEGEND_LEFT * extent, cy - _LEGEND_TOP * extent
    tick = 0.02 * extent
    strips = [
        np.array([[x0, y0, 0.0], [x0 + length, y0, 0.0]]),
        np.array([[x0, y0 - tick, 0.0], [x0, y0 + tick, 0.0]]),
        np.array([[x0 + length, y0 - tick, 0.0], [x0 + length, y0 + tick, 0.0]]),
    ]
    rec.log(
        paths.MAP_SCALE,
        rr.LineStrips3D(strips, colors=[color], radii=[-1.5], labels=[scale_text(length), "", ""], show_labels=True),
        static=True,
    )


def leaving(
    t_s: np.ndarray, xy: np.ndarray, framing: tuple[float, float, float]
) -> tuple[float, np.ndarray, str] | None:
    """Where a trail first leaves the framed map (the box of ``framing``'s extent about its
    centre): (its stamp, the point on the frame's edge, a label saying where the trail ends);
    None when it stays inside."""
    cx, cy, extent = framing
    half = extent / 2.0
    outside = (np.abs(xy[:, 0] - cx) > half) | (np.abs(xy[:, 1] - cy) > half)
    if not outside.any():
        return None
    k = int(np.argmax(outside))
    edge = np.clip(xy[k], [cx - half, cy - half], [cx + half, cy + half])
    end = xy[-1]
    label = f"dead reckoning leaves the map here (it ends at {end[0]:.1f}, {end[1]:.1f} m)"
    return float(t_s[k]), edge, label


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
    "leaving",
    "log_availability",
    "log_legend",
    "log_map_markers",
    "log_point_markers",
    "log_scale_bar",
    "nice_step",
    "scale_text",
]

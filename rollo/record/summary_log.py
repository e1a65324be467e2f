"""A run's summary: static, about the whole run. Text, and tables as named columns."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import rerun as rr

from rollo.record import paths
from rollo.record.markers import nice_step
from rollo.record.style import BOUND

Columns = Mapping[str, Sequence[float | int | str] | float]


def log_summary_text(rec: rr.RecordingStream, text: str, *, markdown: bool = False) -> None:
    media = rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT
    rec.log(paths.SUMMARY, rr.TextDocument(text, media_type=media), static=True)


#: Marks of the UMBmark plot, in UI points: seen at any zoom, whatever the errors' scale.
ERROR_MARK_UI = -5.0
CENTROID_MARK_UI = -8.0
TICK_UI = -0.6
_AXIS_UI = -0.8


def up(points_mm: np.ndarray) -> np.ndarray:
    """Plot coordinates of (x, y) mm: Rerun's 2D view has y down; the paper's picture has it up."""
    return np.column_stack([points_mm[:, 0], -points_mm[:, 1]]) if len(points_mm) else points_mm.reshape(0, 2)


def log_umbmark_plot(
    rec: rr.RecordingStream,
    errors_mm: np.ndarray,
    labels: Sequence[str],
    colors: Sequence[tuple[int, int, int]],
    centroids_mm: np.ndarray,
    centroid_labels: Sequence[str],
    centroid_colors: Sequence[tuple[int, int, int]],
    e_max_mm: float | None,
) -> None:
    """Borenstein & Feng's picture, as the paper draws it: y up, x and y axes through the start
    with ticks labelled in mm, each run's return error ((n, 2) mm) a mark sized in UI points, the
    centres of gravity ((m, 2) mm) with their radius drawn and labelled and, with both
    directions, the circle of radius E_max,syst about the start. Positions are logged y up
    (:func:`up`): the plot shows (x, −y) of each error; the summary tables hold the values."""
    grey = BOUND.color
    reach = 1.15 * max(
        float(np.max(np.abs(errors_mm), initial=0.0)),
        float(np.max(np.abs(centroids_mm), initial=0.0)),
        e_max_mm or 0.0,
        5.0,
    )
    step = nice_step(reach)
    reach = step * np.ceil(reach / step)
    axes = [np.array([[-reach, 0.0], [reach, 0.0]]), np.array([[0.0, reach], [0.0, -reach]])]
    rec.log(paths.UMBMARK_AXES, rr.LineStrips2D(axes, colors=[grey], radii=[_AXIS_UI]), static=True)
    ticks = np.arange(-reach, reach + step / 2, step)
    ticks = ticks[np.abs(ticks) > step / 2]
    size = 0.04 * reach
    strips = [np.array([[t, -size], [t, size]]) for t in ticks] + [np.array([[-size, t], [size, t]]) for t in ticks]
    rec.log(paths.UMBMARK_TICKS, rr.LineStrips2D(strips, colors=[grey], radii=[TICK_UI]), static=True)
    # the tick values beside the ticks, and each axis's name at its positive end
    positions = [[t, 2.5 * size] for t in ticks] + [[2.5 * size, -t] for t in ticks]
    values = [f"{t:g}" for t in ticks] * 2
    positions += [[reach, -2.5 * size], [2.5 * size, -reach]]
    values += ["x (mm)", "y (mm)"]
    rec.log(
        paths.UMBMARK_TICK_LABELS,
        rr.Points2D(positions, labels=values, colors=[grey], radii=[-0.1], show_labels=True),
        static=True,
    )
    rec.log(
        paths.UMBMARK_ERRORS,
        rr.Points2D(up(errors_mm), labels=list(labels), colors=list(colors), radii=[ERROR_MARK_UI]),
        static=True,
    )
    if len(centroids_mm):
        shown = up(centroids_mm)
        rec.log(
            paths.UMBMARK_CENTROIDS,
            rr.Points2D(shown, labels=list(centroid_labels), colors=list(centroid_colors), radii=[CENTROID_MARK_UI]),
            static=True,
        )
        radii = [np.array([[0.0, 0.0], point]) for point in shown]
        rec.log(
            paths.UMBMARK_RADII,
            rr.LineStrips2D(radii, colors=list(centroid_colors), radii=[_AXIS_UI]),
            static=True,
        )
    if e_max_mm is not None:
        angle = np.linspace(0.0, 2.0 * np.pi, 181)
        circle = np.column_stack([e_max_mm * np.cos(angle), e_max_mm * np.sin(angle)])
        rec.log(
            paths.UMBMARK_E_MAX,
            rr.LineStrips2D([circle], colors=[grey], radii=[_AXIS_UI], labels=[f"E_max,syst {e_max_mm:.1f} mm"]),
            static=True,
        )


def log_summary_table(rec: rr.RecordingStream, entity: str, columns: Columns) -> None:
    """One table of the summary (e.g. :data:`~rollo.record.paths.SUMMARY_SQUARES`)."""
    table = rr.AnyValues()
    for name, values in columns.items():
        table = table.with_component_from_data(name, values)
    rec.log(entity, table, static=True)


__all__ = ["Columns", "log_summary_table", "log_summary_text", "log_umbmark_plot"]

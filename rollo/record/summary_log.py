"""A run's summary: static, about the whole run. Text, and tables as named columns."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import rerun as rr

from rollo.record import paths

Columns = Mapping[str, Sequence[float | int | str] | float]


def log_summary_text(rec: rr.RecordingStream, text: str, *, markdown: bool = False) -> None:
    media = rr.MediaType.MARKDOWN if markdown else rr.MediaType.TEXT
    rec.log(paths.SUMMARY, rr.TextDocument(text, media_type=media), static=True)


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
    """Borenstein & Feng's picture: the return errors ((n, 2) mm), the centroids ((m, 2) mm) and,
    with both directions, the circle of radius E_max,syst about the start; axes through the start
    that reach past everything (they also give a plot of one point its scale)."""
    reach = 1.2 * max(float(np.max(np.abs(errors_mm), initial=0.0)), e_max_mm or 0.0, 10.0)
    axes = [np.array([[-reach, 0.0], [reach, 0.0]]), np.array([[0.0, -reach], [0.0, reach]])]
    rec.log(paths.UMBMARK_AXES, rr.LineStrips2D(axes, colors=[(90, 90, 90)], labels=["x (mm)", "y (mm)"]), static=True)
    rec.log(
        paths.UMBMARK_ERRORS, rr.Points2D(errors_mm, labels=list(labels), colors=list(colors), radii=6.0), static=True
    )
    if len(centroids_mm):
        rec.log(
            paths.UMBMARK_CENTROIDS,
            rr.Points2D(centroids_mm, labels=list(centroid_labels), colors=list(centroid_colors), radii=12.0),
            static=True,
        )
    if e_max_mm is not None:
        angle = np.linspace(0.0, 2.0 * np.pi, 181)
        circle = np.column_stack([e_max_mm * np.cos(angle), e_max_mm * np.sin(angle)])
        rec.log(
            paths.UMBMARK_E_MAX,
            rr.LineStrips2D([circle], colors=[(150, 150, 150)]),
            static=True,
        )


def log_summary_table(rec: rr.RecordingStream, entity: str, columns: Columns) -> None:
    """One table of the summary (e.g. :data:`~rollo.record.paths.SUMMARY_SQUARES`)."""
    table = rr.AnyValues()
    for name, values in columns.items():
        table = table.with_component_from_data(name, values)
    rec.log(entity, table, static=True)


__all__ = ["Columns", "log_summary_table", "log_summary_text", "log_umbmark_plot"]

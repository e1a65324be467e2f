"""What happened, drawn where and when it happened: the mocap's outages and returns, gate
rejections, re-starts and emergency stops, as a strip of steps and points under the plots and
as labelled points on the map (shown from the start to the cursor)."""

from __future__ import annotations

import numpy as np
import rerun as rr

from rollo.record import paths
from rollo.record.style import Styles, layer_z
from rollo.record.timeline import Timelines

#: The marker's y in the events strip: the step series is 0 or 1, the points sit between.
_POINT_Y = 0.5


class Availability:
    """When measurements were there: 1 from a measurement on, 0 from the filter's timeout in a
    gap until the next. Fed in pieces (a live run) or whole, it gives the same steps."""

    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._last_s: float | None = None
        self._down = True

    def steps(self, measured_s: np.ndarray, end_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stamps, values, gap before each rise (s; NaN for a fall, the first rise and the hold at
        the end)) for a piece of rows with these measurement stamps, ending at ``end_s``."""
        m = np.asarray(measured_s, dtype=np.float64)
        t_out, value, gap = np.zeros(0), np.zeros(0), np.zeros(0)
        if len(m):
            # before each stamp but the first the state is up (the stamp before raised it): a gap
            # longer than the timeout is a fall at its start + timeout, then a rise at the stamp
            before = np.concatenate([[np.nan if self._last_s is None else self._last_s], m[:-1]])
            gaps = m - before  # NaN before the very first stamp
            fall = gaps > self.timeout_s
            fall[0] = fall[0] and not self._down
            rise = fall.copy()
            rise[0] = self._down or fall[0]
            falls, rises = np.flatnonzero(fall), np.flatnonzero(rise)
            order = np.argsort(np.concatenate([2 * falls, 2 * rises + 1]), kind="stable")
            t_out = np.concatenate([before[falls] + self.timeout_s, m[rises]])[order]
            value = np.concatenate([np.zeros(len(falls)), np.ones(len(rises))])[order]
            gap = np.concatenate([np.full(len(falls), np.nan), gaps[rises]])[order]
            self._last_s, self._down = float(m[-1]), False
        tail_t: list[float] = []
        tail_value: list[float] = []
        if self._last_s is not None and not self._down and end_s - self._last_s > self.timeout_s:
            tail_t.append(self._last_s + self.timeout_s)
            tail_value.append(0.0)
            self._down = True
        last_s = tail_t[-1] if tail_t else (float(t_out[-1]) if len(t_out) else None)
        if self._last_s is not None and (last_s is None or end_s > last_s):
            # the state held to the piece's end: a step series of one change draws nothing
            tail_t.append(end_s)
            tail_value.append(0.0 if self._down else 1.0)
        return (
            np.concatenate([t_out, tail_t]),
            np.concatenate([value, tail_value]),
            np.concatenate([gap, np.full(len(tail_t), np.nan)]),
        )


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
    stamps, values, gaps = availability.steps(measured_s, end_s)
    if not len(stamps):
        return
    styles.apply(rec, paths.MOCAP_AVAILABLE)
    rec.send_columns(paths.MOCAP_AVAILABLE, indexes=times.columns(stamps), columns=rr.Scalars.columns(scalars=values))
    if not len(t_s):
        return
    # dots, not labels: a run with an outage every 30 s would bury the map in text
    for entity, rows in (
        (paths.OUTAGE_BEGAN, values == 0.0),
        (paths.OUTAGE_ENDED, (values == 1.0) & ~np.isnan(gaps)),  # not the first rise, not a hold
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
    "Availability",
    "log_availability",
    "log_legend",
    "log_map_markers",
    "log_point_markers",
]

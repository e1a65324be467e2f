"""``rollo eval``'s series, arrays in: the errors over time (one subject, one unit a plot), NEES
on a log scale, the outage-drift curve and the aligned trajectories on a map of their own."""

from __future__ import annotations

import numpy as np
import rerun as rr

from rollo.record import paths
from rollo.record.columns import scalar_rows
from rollo.record.filter_log import log10_of, log10_rows
from rollo.record.style import DEAD_RECKONING, ESTIMATE, Styles, layer_z
from rollo.record.timeline import Timelines


def _series(
    rec: rr.RecordingStream, styles: Styles, times: Timelines, entity: str, t_s: np.ndarray, v: np.ndarray
) -> None:
    if len(t_s):
        styles.apply(rec, entity)
        rec.send_columns(entity, indexes=times.columns(t_s), columns=scalar_rows(v))


def log_errors(
    rec: rr.RecordingStream,
    styles: Styles,
    times: Timelines,
    subject: str,
    ape: tuple[np.ndarray, np.ndarray, np.ndarray],
    rpe: tuple[np.ndarray, np.ndarray],
) -> None:
    """One subject's APE (stamps, position m, heading rad: drawn in mm and °) and its first RPE
    (stamps, position m: drawn in mm)."""
    t, position_m, heading_rad = ape
    ape_mm, heading_deg, rpe_mm = paths.EVAL_METRICS
    _series(rec, styles, times, paths.eval_series(ape_mm, subject), t, 1e3 * position_m)
    _series(rec, styles, times, paths.eval_series(heading_deg, subject), t, np.degrees(heading_rad))
    t_rpe, rpe_m = rpe
    _series(rec, styles, times, paths.eval_series(rpe_mm, subject), t_rpe, 1e3 * rpe_m)


def log_nees(
    rec: rr.RecordingStream,
    styles: Styles,
    times: Timelines,
    t_s: np.ndarray,
    nees: np.ndarray,
    band: tuple[float, float] | None,
) -> None:
    """NEES per row, raw (for tools) and on a log scale with its χ² band (the plot: the rows
    with a logarithm)."""
    drawn = log10_rows(nees)
    for origin, transform, rows in (
        (f"{paths.EVAL}/nees", np.asarray, np.ones(len(nees), dtype=bool)),
        (paths.EVAL_NEES_LOG10, log10_of, drawn),
    ):
        _series(rec, styles, times, f"{origin}/nees", t_s[rows], transform(nees[rows]))
        if band is not None:
            for label, value in zip(("lower_2.5pct", "upper_97.5pct"), band, strict=True):
                _series(rec, styles, times, f"{origin}/{label}", t_s[[0, -1]], transform(np.full(2, value)))


def log_error_bands(
    rec: rr.RecordingStream,
    styles: Styles,
    times: Timelines,
    t_s: np.ndarray,
    error: np.ndarray,
    two_sigma: np.ndarray,
) -> None:
    """Estimate − truth per axis ((n, 3) m, m, rad: drawn in mm, mm, °) with the ±2σ the filter
    claimed ((n, 3), NaN where it is not drawn): one entity per axis, three values a row, as the
    state's bands."""
    scales = (1e3, 1e3, float(np.degrees(1.0)))
    for i, (axis, scale) in enumerate(zip(paths.EVAL_ERROR_AXES, scales, strict=True)):
        entity = paths.eval_error(axis)
        styles.apply(rec, entity)
        values = scale * np.column_stack([error[:, i], two_sigma[:, i], -two_sigma[:, i]])
        rec.send_columns(entity, indexes=times.columns(t_s), columns=scalar_rows(values))


def log_drift(rec: rr.RecordingStream, outage_s: np.ndarray, mean_m: np.ndarray, max_m: np.ndarray) -> None:
    """The outage-drift curve: bars of the mean and the largest error (mm) at each outage length."""
    if not len(outage_s):
        return
    width = 0.35 * float(np.min(np.diff(outage_s))) if len(outage_s) > 1 else 0.5
    for entity, values, shift, color in (
        (paths.EVAL_DRIFT_MEAN, mean_m, -width / 2, ESTIMATE.color),
        (paths.EVAL_DRIFT_MAX, max_m, width / 2, DEAD_RECKONING.color),
    ):
        rec.log(
            entity,
            rr.BarChart(values * 1e3, abscissa=outage_s + shift, widths=np.full(len(outage_s), width), color=color),
            static=True,
        )


def log_aligned_map(rec: rr.RecordingStream, styles: Styles, trajectories: dict[str, np.ndarray]) -> None:
    """The trajectories the scores were computed on ((n, 2) m each; ``truth`` among them), static."""
    for name, xy in trajectories.items():
        if len(xy) > 1:
            entity = f"{paths.EVAL_MAP}/{name}"
            styles.apply(rec, entity)
            z = np.full(len(xy), layer_z(entity))  # the estimate over the truth it follows
            rec.log(entity, rr.LineStrips3D([np.column_stack([xy, z])]), static=True)


__all__ = ["log_aligned_map", "log_drift", "log_error_bands", "log_errors", "log_nees"]

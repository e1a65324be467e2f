"""Columnar logging of filter output: arrays in, ``send_columns`` out."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import rerun as rr

from rollo.numerics.availability import Availability
from rollo.numerics.chi2 import CHI2_3DOF_2P5, CHI2_3DOF_97P5
from rollo.numerics.covariance import covariance_upper
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.columns import point_rows, scalar_rows, strip_rows
from rollo.record.ellipse import DEFAULT_K_SIGMA, clipped, ellipse_polygons
from rollo.record.markers import log_availability, log_map_markers, log_point_markers
from rollo.record.pose_log import (
    ARROW_LENGTH_M,
    GLYPH_STEP_S,
    Trail,
    log_arrows,
    log_dead_reckoning,
    log_trail,
    thinned,
)
from rollo.record.style import RESTART, Styles, layer_z
from rollo.record.timeline import Timelines

#: Covariance ellipses are drawn at most this often (s of data).
ELLIPSE_STEP_S = 0.25
#: An ellipse reaches at most this fraction of the map's framed extent from its centre.
ELLIPSE_REACH = 0.45
#: Corners of the drawn ellipse: round enough at any zoom, half the bytes of 36.
ELLIPSE_POINTS = 20
#: The dead-reckoning pose is drawn at most this often (s of data), as its trail.
DEAD_RECKONING_STEP_S = 0.1


class FilterRows(Protocol):
    """What is drawn of a filter's rows (a :class:`rollo.filter.types.FilterResult` is one):
    per row its stamp (s), state x (m, m, rad), covariance, measurement, innovation and NIS,
    and which rows used, were at, or rejected their measurement."""

    def __len__(self) -> int: ...
    @property
    def t_s(self) -> np.ndarray: ...
    @property
    def x(self) -> np.ndarray: ...
    @property
    def P(self) -> np.ndarray: ...  # noqa: N802 - the filter's own name
    @property
    def z(self) -> np.ndarray: ...
    @property
    def innovation(self) -> np.ndarray: ...
    @property
    def nis(self) -> np.ndarray: ...
    @property
    def accepted(self) -> np.ndarray: ...
    @property
    def measured(self) -> np.ndarray: ...
    @property
    def rejected(self) -> np.ndarray: ...
    @property
    def restarted(self) -> np.ndarray: ...


def _xyz(xy: np.ndarray, entity: str) -> np.ndarray:
    return np.column_stack([xy[:, 0], xy[:, 1], np.full(len(xy), layer_z(entity))])


def drawn_dead_reckoning(reckoned: Trajectory) -> Trajectory:
    """The rows of a dead reckoning that the map draws (one per :data:`DEAD_RECKONING_STEP_S`):
    all a recording needs of it (an hour's is 10 MB whole, 1 MB drawn)."""
    if not len(reckoned):
        return reckoned
    return reckoned.select(thinned(reckoned.t_s, DEAD_RECKONING_STEP_S))


def _series(rec: rr.RecordingStream, indexes: list[rr.TimeColumn], entity: str, values: np.ndarray) -> None:
    rec.send_columns(entity, indexes=indexes, columns=scalar_rows(values))


def _plotted(styles: Styles, entity: str, axis: str, values: np.ndarray) -> np.ndarray:
    """A state axis as its plot draws it: the heading unwrapped (:meth:`Styles.continued`)."""
    return styles.continued(entity, values) if axis == paths.HEADING_AXIS else values


def _log_ellipses(
    rec: rr.RecordingStream,
    times: Timelines,
    entity: str,
    t: np.ndarray,
    x: np.ndarray,
    covariance: np.ndarray,
    k_sigma: float,
    view_extent_m: float | None,
    until_s: float | None = None,
) -> None:
    """k-sigma position ellipses at most every :data:`ELLIPSE_STEP_S` (enough to see them, cheap
    for hour-long runs); one that would not fit the map is clipped and labelled with its size.
    ``until_s``: none past it (an offline run's last measurement: past it they only grow, a
    smoothed run's last frame drew a 49 m ellipse)."""
    drawn = thinned(t, ELLIPSE_STEP_S)
    if until_s is not None:
        drawn = drawn[t[drawn] <= until_s]
        if not len(drawn):
            return
    polygons = ellipse_polygons(x[drawn, :2], covariance[drawn, :2, :2], k_sigma, ELLIPSE_POINTS)
    scale = np.ones(len(drawn))
    if view_extent_m is not None:
        polygons, scale = clipped(x[drawn, :2], polygons, ELLIPSE_REACH * view_extent_m)
    strips = np.zeros((*polygons.shape[:2], 3))
    strips[:, :, :2] = polygons
    strips[:, :, 2] = layer_z(entity)
    whole = scale >= 1.0
    shown = x[drawn]
    # runs of whole and of clipped (labelled) ellipses, sent in time order: a reader that reads
    # the chunks in file order sees the rows in order (rollo check's time-order check)
    edges = np.flatnonzero(np.diff(whole.astype(np.int8))) + 1
    for run in np.split(np.arange(len(drawn)), edges):
        if not len(run):
            continue
        one_each = np.ones(len(run), dtype=np.int64)
        columns = strip_rows(strips[run])
        if whole[run[0]]:
            # no label, said: a row without the labels column would show the last label logged
            # (a clipped ellipse's "6.0 m across") on every ellipse after it
            none = np.zeros(len(run), dtype=np.int64)
            columns += rr.LineStrips3D.columns(labels=np.array([], dtype=str)).partition(none)
        else:
            labels = _clip_labels(k_sigma, polygons[run], shown[run], scale[run])
            columns += rr.LineStrips3D.columns(labels=labels).partition(one_each)
        rec.send_columns(entity, indexes=times.columns(t[drawn][run]), columns=columns)


def _log_covariance(rec: rr.RecordingStream, indexes: list[rr.TimeColumn], entity: str, P: np.ndarray) -> None:  # noqa: N803
    """Full covariances, six values a row (the upper triangle, paths.COVARIANCE_FIELDS): what NEES needs."""
    rec.send_columns(entity, indexes=indexes, columns=scalar_rows(covariance_upper(P)))


def _band_halves(
    t: np.ndarray, covariance: np.ndarray, bands_until_s: float | None, view_extent_m: float | None
) -> np.ndarray:
    """2σ per axis, capped where the band stops meaning anything: θ at ±π, x and y at the framed
    extent, NaN past an offline run's data."""
    half: np.ndarray = 2.0 * np.sqrt(np.clip(np.diagonal(covariance, axis1=1, axis2=2), 0.0, None))
    half[:, 2] = np.minimum(half[:, 2], np.pi)
    if view_extent_m is not None:
        half[:, :2] = np.minimum(half[:, :2], view_extent_m)
    if bands_until_s is not None:
        half[t > bands_until_s] = np.nan
    return half


def _log_banded(
    rec: rr.RecordingStream, indexes: list[rr.TimeColumn], entity: str, value: np.ndarray, half: np.ndarray
) -> None:
    """One entity, three values a row (value, +2σ, −2σ): the time and row columns once."""
    rec.send_columns(entity, indexes=indexes, columns=scalar_rows(np.column_stack([value, value + half, value - half])))


def _clip_labels(k_sigma: float, polygons: np.ndarray, centres: np.ndarray, scale: np.ndarray) -> list[str]:
    """What a clipped ellipse really is: its longest diameter (m)."""
    reach = np.max(np.hypot(*(polygons - centres[:, None, :2]).transpose(2, 0, 1)), axis=1) / scale
    return [f"{k_sigma:g}σ ellipse {2 * r:.1f} m across (drawn clipped)" for r in reach.tolist()]


def log10_of(values: np.ndarray) -> np.ndarray:
    """log₁₀ for a plot whose values span decades (Rerun's axes are linear). No floor: a value of
    1e-9 is drawn at -9, where it is (a floor drew the 2016 runs' NIS as a line of fake values);
    callers leave out what has no logarithm (:func:`log10_rows`)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.log10(np.asarray(values, dtype=np.float64))


def log10_rows(values: np.ndarray) -> np.ndarray:
    """The rows of ``values`` a log plot can draw (positive and finite): a NIS of exactly 0 is
    not drawn as data."""
    v = np.asarray(values, dtype=np.float64)
    return np.isfinite(v) & (v > 0)


def nis_rows(nis: np.ndarray) -> np.ndarray:
    """The rows of :data:`rollo.record.paths.NIS_VALUE`: (log₁₀ NIS, NIS), the log NaN where the
    NIS has none (0: not drawn as data)."""
    values = np.asarray(nis, dtype=np.float64)
    logged = np.full(len(values), np.nan)
    drawn = log10_rows(values)
    logged[drawn] = log10_of(values[drawn])
    return np.column_stack([logged, values])


def _log10_series(rec: rr.RecordingStream, times: Timelines, t: np.ndarray, entity: str, values: np.ndarray) -> None:
    drawn = log10_rows(values)
    if drawn.any():
        _series(rec, times.columns(t[drawn]), entity, log10_of(values[drawn]))


def log_filter(
    rec: rr.RecordingStream,
    result: FilterRows,
    dead_reckoning: Trajectory | None = None,
    logged: Trajectory | None = None,
    k_sigma: float = DEFAULT_K_SIGMA,
    *,
    styles: Styles,
    times: Timelines,
    estimate_trail: Trail | None = None,
    availability: Availability | None = None,
    glyph_m: float = ARROW_LENGTH_M,
    bands_until_s: float | None = None,
    view_extent_m: float | None = None,
    measurements: bool = True,
) -> None:
    """Estimate, ellipse, trail, measurements (unless ``measurements`` is False: a replay's are
    its mocap, drawn as such), state bands, innovations, NIS, the events strip and markers (and
    the logged estimate). A live run logs its rows in pieces and hands its
    ``estimate_trail`` and ``availability`` each time (``availability``: the filter's timeout,
    which makes a gap an outage; None: no outages drawn); ``bands_until_s`` ends the ±2σ bands
    there (an offline run: its last measurement). ``view_extent_m``, the map's framed extent,
    caps the x and y bands (a band wider than the room says only "lost") and clips ellipses
    that would not fit the map, labelled with their true size (the 2016 runs' 6 m ellipse on a
    0.15 m path)."""
    if len(result):
        t, x = result.t_s, result.x
        styles.apply(rec, paths.ESTIMATE_POSE, paths.ESTIMATE_ELLIPSE, paths.ESTIMATE_TRAIL)
        styles.apply(rec, *paths.NIS_LOG10_SERIES)
        measured = result.measured
        # the plots first: cheap to make and the bulk to encode, Rerun's writer works on them
        # while the map's glyphs and ellipses are computed; each set of stamps made into columns once
        rows = times.columns(t)
        _log_covariance(rec, rows, paths.ESTIMATE_COVARIANCE, result.P)
        half = _band_halves(t, result.P, bands_until_s, view_extent_m)
        for i, axis in enumerate(paths.STATE_AXES):
            entity = paths.state_entity(axis)
            styles.apply(rec, entity)
            _log_banded(rec, rows, entity, _plotted(styles, entity, axis, x[:, i]), half[:, i])
        if measured.any():
            styles.apply(rec, paths.INNOVATION_XY, paths.INNOVATION_THETA)
            at_measured = times.columns(t[measured])
            innovation_xy = scalar_rows(1e3 * result.innovation[measured, :2])  # mm: the scale it has
            rec.send_columns(paths.INNOVATION_XY, indexes=at_measured, columns=innovation_xy)
            _series(rec, at_measured, paths.INNOVATION_THETA, np.degrees(result.innovation[measured, 2]))
            nis = scalar_rows(nis_rows(result.nis[measured]))
            rec.send_columns(paths.NIS_VALUE, indexes=at_measured, columns=nis)
        ends = times.columns(t[[0, -1]])
        _series(rec, ends, paths.NIS_LOWER_LOG10, log10_of(np.full(2, CHI2_3DOF_2P5)))
        _series(rec, ends, paths.NIS_UPPER_LOG10, log10_of(np.full(2, CHI2_3DOF_97P5)))
        glyphs = thinned(t, GLYPH_STEP_S)  # the rows themselves are the state entities
        log_arrows(rec, times, paths.ESTIMATE_POSE, t[glyphs], x[glyphs], glyph_m)
        _log_ellipses(rec, times, paths.ESTIMATE_ELLIPSE, t, x, result.P, k_sigma, view_extent_m, bands_until_s)
        log_trail(rec, times, paths.ESTIMATE_TRAIL, estimate_trail or Trail(), t, x[:, 0], x[:, 1])
        used = result.accepted  # updates and re-starts
        if measurements and used.any():
            styles.apply(rec, paths.MEASUREMENT)
            rec.send_columns(
                paths.MEASUREMENT,
                indexes=times.columns(t[used]),
                columns=point_rows(_xyz(result.z[used, :2], paths.MEASUREMENT)),
            )
        rejected = result.rejected
        if rejected.any():
            styles.apply(rec, paths.MEASUREMENT_REJECTED, paths.REJECTED_NIS_LOG10)
            at_rejected = times.columns(t[rejected])
            rec.send_columns(
                paths.MEASUREMENT_REJECTED,
                indexes=at_rejected,
                columns=point_rows(_xyz(result.z[rejected, :2], paths.MEASUREMENT_REJECTED)),
            )
            _log10_series(rec, times, t[rejected], paths.REJECTED_NIS_LOG10, result.nis[rejected])
            log_point_markers(rec, styles, times, paths.REJECTED_MARKER, t[rejected])
        restarted = result.restarted
        if restarted.any():
            log_point_markers(rec, styles, times, paths.RESET_MARKER, t[restarted])
            styles.apply(rec, paths.MAP_MARKERS)
            count = int(restarted.sum())
            log_map_markers(
                rec, times, t[restarted], result.z[restarted, :2], ["re-start"] * count, [RESTART.color] * count
            )
        if availability is not None:
            log_availability(rec, styles, times, availability, t[measured], float(t[-1]), t, x[:, :2])
    if dead_reckoning is not None and len(dead_reckoning):
        log_dead_reckoning(rec, styles, times, Trail(), drawn_dead_reckoning(dead_reckoning))
    if logged is not None and len(logged):
        t_log, pose = logged.t_s, logged.pose
        styles.apply(rec, paths.LOGGED_POSE, paths.LOGGED_TRAIL)
        styles.apply(rec, *(paths.state_series(axis, "logged") for axis in paths.STATE_AXES))
        at_logged = times.columns(t_log)
        rec.send_columns(
            paths.LOGGED_POSE,
            indexes=at_logged,
            columns=point_rows(_xyz(pose[:, :2], paths.LOGGED_POSE)),
        )
        log_trail(rec, times, paths.LOGGED_TRAIL, Trail(), t_log, pose[:, 0], pose[:, 1])
        for i, axis in enumerate(paths.STATE_AXES):
            entity = paths.state_series(axis, "logged")
            _series(rec, at_logged, entity, _plotted(styles, entity, axis, pose[:, i]))


def log_smoothed(
    rec: rr.RecordingStream,
    smoothed: Trajectory,
    *,
    styles: Styles,
    times: Timelines,
    k_sigma: float = DEFAULT_K_SIGMA,
    glyph_m: float = ARROW_LENGTH_M,
    bands_until_s: float | None = None,
    view_extent_m: float | None = None,
) -> None:
    """The smoother's trajectory beside the filter's: pose, ellipse, trail, its states with their
    ±2σ bands (capped as the filter's) and its covariance (what eval's NEES reads)."""
    if not len(smoothed):
        return
    t_s, x, covariance = smoothed.t_s, smoothed.pose, smoothed.covariances
    styles.apply(rec, paths.SMOOTHED_POSE, paths.SMOOTHED_ELLIPSE, paths.SMOOTHED_TRAIL)
    glyphs = thinned(t_s, GLYPH_STEP_S)
    log_arrows(rec, times, paths.SMOOTHED_POSE, t_s[glyphs], x[glyphs], glyph_m)
    _log_ellipses(rec, times, paths.SMOOTHED_ELLIPSE, t_s, x, covariance, k_sigma, view_extent_m, bands_until_s)
    log_trail(rec, times, paths.SMOOTHED_TRAIL, Trail(), t_s, x[:, 0], x[:, 1])
    rows = times.columns(t_s)
    _log_covariance(rec, rows, paths.SMOOTHED_COVARIANCE, covariance)
    half = _band_halves(t_s, covariance, bands_until_s, view_extent_m)
    for i, axis in enumerate(paths.STATE_AXES):
        entity = paths.smoothed_entity(axis)
        styles.apply(rec, entity)
        _log_banded(rec, rows, entity, _plotted(styles, entity, axis, x[:, i]), half[:, i])

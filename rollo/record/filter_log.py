"""Columnar logging of filter output: arrays in, ``send_columns`` out."""

from __future__ import annotations

from typing import Protocol

import numpy as np
import rerun as rr

from rollo.chi2 import CHI2_3DOF_2P5, CHI2_3DOF_97P5
from rollo.covariance import covariance_upper
from rollo.record import paths
from rollo.record.ellipse import DEFAULT_K_SIGMA, ellipse_polygons
from rollo.record.style import DEAD_RECKONING, ESTIMATE, LOGGED, REJECTED, Styles

ARROW_LENGTH_M = 0.05
#: Covariance ellipses are drawn at most this often (s of data).
ELLIPSE_STEP_S = 0.1
#: The dead-reckoning pose is drawn at most this often (s of data); its trail keeps every sample.
DEAD_RECKONING_STEP_S = 0.04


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


def _times(t_s: np.ndarray) -> list[rr.TimeColumn]:
    return [rr.TimeColumn(paths.TIMELINE, timestamp=np.asarray(t_s, dtype=np.float64))]


def _xyz(xy: np.ndarray) -> np.ndarray:
    return np.column_stack([xy[:, 0], xy[:, 1], np.zeros(len(xy))])


def _thinned(t_s: np.ndarray, step_s: float) -> np.ndarray:
    """Indices of the first sample in each ``step_s`` slot."""
    slot = np.floor((t_s - t_s[0]) / step_s)
    return np.flatnonzero(np.append(True, slot[1:] != slot[:-1]))


def _series(rec: rr.RecordingStream, entity: str, t_s: np.ndarray, values: np.ndarray) -> None:
    rec.send_columns(
        entity, indexes=_times(t_s), columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64))
    )


def log_filter(
    rec: rr.RecordingStream,
    result: FilterRows,
    dead_reckoning: tuple[np.ndarray, np.ndarray] | None = None,
    logged: tuple[np.ndarray, np.ndarray] | None = None,
    k_sigma: float = DEFAULT_K_SIGMA,
    *,
    styles: Styles,
    trails: bool = True,
    bands_until_s: float | None = None,
) -> None:
    """Estimate, ellipse, measurements, state bands, innovations, NIS (and the logged estimate).
    ``trails=False`` leaves out the static whole-run trails (a live run logs them at its end);
    ``bands_until_s`` ends the ±2σ bands there (an offline run: its last measurement)."""
    if len(result):
        t, x = result.t_s, result.x
        styles.apply(rec, paths.ESTIMATE_POSE, paths.ESTIMATE_ELLIPSE, paths.MEASUREMENT, paths.NIS_VALUE)
        styles.apply(rec, paths.NIS_LOWER, paths.NIS_UPPER)
        rec.send_columns(
            paths.ESTIMATE_POSE,
            indexes=_times(t),
            columns=rr.Arrows3D.columns(
                origins=_xyz(x[:, :2]),
                vectors=_xyz(ARROW_LENGTH_M * np.column_stack([np.cos(x[:, 2]), np.sin(x[:, 2])])),
            ),
        )
        # the ellipse at most every ELLIPSE_STEP_S: enough to see it, cheap for hour-long runs
        drawn = _thinned(t, ELLIPSE_STEP_S)
        polygons = ellipse_polygons(x[drawn, :2], result.P[drawn, :2, :2], k_sigma)
        strips = np.zeros((*polygons.shape[:2], 3))
        strips[:, :, :2] = polygons
        rec.send_columns(
            paths.ESTIMATE_ELLIPSE,
            indexes=_times(t[drawn]),
            columns=rr.LineStrips3D.columns(strips=strips).partition(np.ones(len(drawn), dtype=np.int64)),
        )
        if trails:
            rec.log(paths.ESTIMATE_TRAIL, rr.LineStrips3D([_xyz(x[:, :2])], colors=[ESTIMATE.color]), static=True)
        used = result.accepted  # updates and re-starts
        measured = result.measured
        if used.any():
            rec.send_columns(
                paths.MEASUREMENT,
                indexes=_times(t[used]),
                columns=rr.Points3D.columns(positions=_xyz(result.z[used, :2])),
            )
        rejected = result.rejected
        if rejected.any():
            styles.apply(rec, paths.MEASUREMENT_REJECTED, paths.REJECTED_NIS)
            count = int(rejected.sum())
            rec.send_columns(
                paths.MEASUREMENT_REJECTED,
                indexes=_times(t[rejected]),
                columns=rr.Points3D.columns(
                    positions=_xyz(result.z[rejected, :2]), colors=[REJECTED.color] * count, radii=[0.01] * count
                ),
            )
            rec.send_columns(
                paths.REJECTED_NIS,
                indexes=_times(t[rejected]),
                columns=rr.Scalars.columns(scalars=result.nis[rejected]),
            )
        upper = covariance_upper(result.P)
        rec.send_columns(
            paths.ESTIMATE_COVARIANCE,
            indexes=_times(t),
            columns=rr.Scalars.columns(scalars=upper.ravel()).partition(np.full(len(t), 6)),
        )
        sigma = np.sqrt(np.clip(np.diagonal(result.P, axis1=1, axis2=2), 0.0, None))
        # the bands stop where they stop meaning anything: past the data (offline), θ beyond ±π
        banded = np.ones(len(t), dtype=bool) if bands_until_s is None else t <= bands_until_s
        half = 2.0 * sigma
        half[:, 2] = np.minimum(half[:, 2], np.pi)
        for i, axis in enumerate(paths.STATE_AXES):
            parts = ("estimate", "plus_2sigma", "minus_2sigma")
            styles.apply(rec, *(paths.state_series(axis, part) for part in parts), paths.innovation_series(axis))
            _series(rec, paths.state_series(axis, "estimate"), t, x[:, i])
            _series(rec, paths.state_series(axis, "plus_2sigma"), t[banded], (x[:, i] + half[:, i])[banded])
            _series(rec, paths.state_series(axis, "minus_2sigma"), t[banded], (x[:, i] - half[:, i])[banded])
            if measured.any():
                _series(rec, paths.innovation_series(axis), t[measured], result.innovation[measured, i])
        if measured.any():
            _series(rec, paths.NIS_VALUE, t[measured], result.nis[measured])
        _series(rec, paths.NIS_LOWER, t[[0, -1]], np.full(2, CHI2_3DOF_2P5))
        _series(rec, paths.NIS_UPPER, t[[0, -1]], np.full(2, CHI2_3DOF_97P5))
    if dead_reckoning is not None and len(dead_reckoning[0]):
        t_dr, pose = dead_reckoning
        styles.apply(rec, paths.DEAD_RECKONING_POSE)
        shown = _thinned(t_dr, DEAD_RECKONING_STEP_S)
        rec.send_columns(
            paths.DEAD_RECKONING_POSE,
            indexes=_times(t_dr[shown]),
            columns=rr.Points3D.columns(positions=_xyz(pose[shown, :2])),
        )
        trail = rr.LineStrips3D([_xyz(pose[:, :2])], colors=[DEAD_RECKONING.color])
        rec.log(paths.DEAD_RECKONING_TRAIL, trail, static=True)
    if logged is not None and len(logged[0]):
        t_log, pose = logged
        styles.apply(rec, paths.LOGGED_POSE, *(paths.state_series(axis, "logged") for axis in paths.STATE_AXES))
        rec.send_columns(
            paths.LOGGED_POSE, indexes=_times(t_log), columns=rr.Points3D.columns(positions=_xyz(pose[:, :2]))
        )
        rec.log(paths.LOGGED_TRAIL, rr.LineStrips3D([_xyz(pose[:, :2])], colors=[LOGGED.color]), static=True)
        for i, axis in enumerate(paths.STATE_AXES):
            _series(rec, paths.state_series(axis, "logged"), t_log, pose[:, i])

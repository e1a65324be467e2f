"""Timing policy ``ordered`` (rollo's default) with the fixes of the original's bugs.

Every measurement is used at its own stamp, the odometry integrated up to it in closed form
(:mod:`rollo.filter.segment`). Wheel speeds hold from their stamp to the next one. Fixes, on by
default: angles wrapped in state and innovation; duplicate and non-increasing stamps handled
(exact duplicates dropped, dt = 0 updates allowed); a sensor timeout (no measurement for
``timeout_s``: the filter predicts on odometry alone, emits prediction rows so the growing
covariance shows, and says so in ``events``; the first measurement after it is gated like any
other); a χ² innovation gate given as a probability (3 DOF) with every rejection kept; Q per step
or per second; the Joseph-form update.

:func:`run_ordered` filters sorted arrays. :class:`OrderedFilter` takes measurements as they
arrive; one that arrives late is inserted by re-filtering from a bounded history.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rollo.filter.model import update
from rollo.filter.segment import propagate
from rollo.filter.types import (
    DEFAULT_TIMEOUT_S,
    FilterConfig,
    FilterEvent,
    FilterResult,
    Status,
    accepted_of,
    back_event,
    duplicates_event,
    rejected_event,
    reset_event,
    timeout_event,
    too_late_event,
)
from rollo.numerics.angles import wrap_angle
from rollo.numerics.timeseries import Odometry, OdometryLike, last_per_stamp, one_per_stamp_in_order
from rollo.numerics.trajectory import Trajectory

#: Mocap periods without a fix before the filter says it is predicting: one fix missed is enough.
TIMEOUT_PERIODS = 1.5
#: How far back a late measurement may be inserted (s).
DEFAULT_HISTORY_S = 2.0


def sensor_timeout_s(mocap_rate_hz: float) -> float:
    """The sensor timeout for mocap at this rate: 1.5 periods, never below ``DEFAULT_TIMEOUT_S``."""
    return max(DEFAULT_TIMEOUT_S, TIMEOUT_PERIODS / mocap_rate_hz)


def stream_rate_hz(t_s: np.ndarray, at_most_hz: float) -> float:
    """A stream's rate from its median interval (robust to gaps), capped at ``at_most_hz``."""
    steps = np.diff(t_s)
    steps = steps[steps > 0]
    return min(at_most_hz, 1.0 / float(np.median(steps))) if len(steps) else at_most_hz


@dataclass(slots=True)
class _Rows:
    t: list[float] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    P: list[np.ndarray] = field(default_factory=list)
    z: list[np.ndarray] = field(default_factory=list)
    nu: list[np.ndarray] = field(default_factory=list)
    nis: list[float] = field(default_factory=list)
    status: list[int] = field(default_factory=list)

    def add(
        self, t: float, x: np.ndarray, P: np.ndarray, z: np.ndarray, nu: np.ndarray, nis: float, status: int
    ) -> None:
        self.t.append(t)
        self.x.append(x)
        self.P.append(P)
        self.z.append(z)
        self.nu.append(nu)
        self.nis.append(nis)
        self.status.append(status)

    def result(self) -> FilterResult:
        n = len(self.t)
        status = np.array(self.status, dtype=np.int8)
        estimate = Trajectory(np.array(self.t), np.array(self.x).reshape(n, 3), np.array(self.P).reshape(n, 3, 3))
        return FilterResult(
            estimate,
            z=np.array(self.z).reshape(n, 3),
            innovation=np.array(self.nu).reshape(n, 3),
            nis=np.array(self.nis),
            accepted=accepted_of(status),
            status=status,
        )


def clean_odometry(odometry: Odometry) -> Odometry:
    """Sorted by stamp; of samples with the same stamp the last one counts."""
    if one_per_stamp_in_order(odometry.t_s):
        return odometry  # nothing to sort or drop (arrays are not written to: no copy)
    keep = last_per_stamp(odometry.t_s)
    return Odometry(odometry.t_s[keep], odometry.left_rad_s[keep], odometry.right_rad_s[keep])


def clean_measurements(measurements: Trajectory) -> tuple[Trajectory, int]:
    """Sorted by stamp, exact duplicates (same stamp, same pose) dropped; returns the count dropped."""
    if one_per_stamp_in_order(measurements.t_s):
        return measurements, 0  # nothing to sort or drop
    order = np.argsort(measurements.t_s, kind="stable")
    t, z = measurements.t_s[order], measurements.pose[order]
    cov = None if measurements.covariance is None else measurements.covariance[order]
    duplicate = np.append(False, (t[1:] == t[:-1]) & np.all(z[1:] == z[:-1], axis=1))
    kept = None if cov is None else cov[~duplicate]
    return Trajectory(t[~duplicate], z[~duplicate], kept), int(duplicate.sum())


def segment_inputs(odometry: OdometryLike, t_a: float, t_b: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(dt, ω_L, ω_R) pieces covering [t_a, t_b) with forward-held wheel speeds (zero before the
    first sample)."""
    if t_b <= t_a:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    ot = odometry.t_s
    j0 = int(np.searchsorted(ot, t_a, side="right")) - 1
    j1 = int(np.searchsorted(ot, t_b, side="left")) - 1
    inner = ot[j0 + 1 : j1 + 1]
    boundaries = np.concatenate([[t_a], inner, [t_b]])
    dt = np.diff(boundaries)
    index = np.arange(j0, j1 + 1)
    valid = index >= 0
    left = np.where(valid, odometry.left_rad_s[np.clip(index, 0, None)], 0.0) if len(ot) else np.zeros(len(dt))
    right = np.where(valid, odometry.right_rad_s[np.clip(index, 0, None)], 0.0) if len(ot) else np.zeros(len(dt))
    return dt, left, right


@dataclass(slots=True)
class _State:
    t: float
    x: np.ndarray
    P: np.ndarray
    last_measurement_s: float
    timed_out: bool = False
    rejected_in_a_row: int = 0


class _Core:
    """The per-measurement step shared by the batch and the incremental filter."""

    def __init__(self, odometry: OdometryLike, config: FilterConfig) -> None:
        self.odometry = odometry
        self.config = config
        self.Q = config.noise.Q
        self.R = config.noise.R
        self.gate = config.gate
        self.nan3 = np.full(3, np.nan)

    def advance(self, state: _State, t: float) -> None:
        dt, left, right = segment_inputs(self.odometry, state.t, t)
        x, P = propagate(
            state.x,
            state.P,
            dt,
            left,
            right,
            self.Q,
            q_mode=self.config.q_mode,
            q_drive=self.config.q_drive,
            q_turn=self.config.q_turn,
        )
        if self.config.wrap:
            x[2] = float(wrap_angle(x[2]))
        state.t, state.x, state.P = max(state.t, t), x, P

    def outage_rows(self, state: _State, until_s: float, rows: _Rows, events: list[FilterEvent]) -> None:
        """Prediction rows while no measurement came for longer than the timeout."""
        start = state.last_measurement_s + self.config.timeout_s
        if until_s <= start:
            return
        if not state.timed_out:
            state.timed_out = True
            events.append(timeout_event(start, self.config.timeout_s))
        step = 1.0 / self.config.output_rate_hz
        # live, this runs again at every mocap batch: start at the first row not yet behind the
        # state instead of walking the whole outage each time
        first = max(0, int(np.floor((state.t - start) / step)))
        for j in range(first, int(np.ceil((until_s - start) / step - 1e-12))):
            t = start + step * j
            if t < state.t:
                continue
            self.advance(state, t)
            rows.add(t, state.x.copy(), state.P.copy(), self.nan3, self.nan3, np.nan, Status.PREDICTION)

    def measure(self, state: _State, t: float, z: np.ndarray, rows: _Rows, events: list[FilterEvent]) -> None:
        self.outage_rows(state, t, rows, events)
        self.advance(state, t)
        result = update(state.x, state.P, z, self.R, wrap=self.config.wrap, joseph=self.config.joseph)
        # the timeout watches the sensor: any measurement, accepted or not, ends an outage
        if state.timed_out:
            events.append(back_event(t, t - state.last_measurement_s))
            state.timed_out = False
        state.last_measurement_s = t
        if result.nis > self.gate:
            state.rejected_in_a_row += 1
            reset_after = self.config.reset_after
            if reset_after and state.rejected_in_a_row >= reset_after:
                # the measurements agree with each other, not with the estimate: the estimate is lost
                state.x = z.astype(np.float64).copy()
                if self.config.wrap:
                    state.x[2] = float(wrap_angle(state.x[2]))
                state.P = self.R.copy()
                state.rejected_in_a_row = 0
                rows.add(t, state.x.copy(), state.P.copy(), z, result.innovation, result.nis, Status.RESET)
                events.append(reset_event(t, reset_after))
                return
            rows.add(t, state.x.copy(), state.P.copy(), z, result.innovation, result.nis, Status.REJECTED)
            events.append(rejected_event(t, result.nis, self.gate))
            return
        state.rejected_in_a_row = 0
        state.x, state.P = result.x, result.P
        rows.add(t, result.x.copy(), result.P.copy(), z, result.innovation, result.nis, Status.UPDATE)


def _initial_state(config: FilterConfig, t: float, z: np.ndarray) -> _State:
    x = z.astype(np.float64).copy()
    if config.wrap:
        x[2] = float(wrap_angle(x[2]))
    return _State(t, x, np.diag(config.initial_variance).astype(np.float64), t)


def run_ordered(
    odometry: Odometry,
    measurements: Trajectory,
    config: FilterConfig,
    init: tuple[float, np.ndarray, np.ndarray] | None = None,
) -> tuple[FilterResult, list[FilterEvent]]:
    """Filter sorted (or unsorted: they are sorted first) arrays. The filter starts at ``init``
    (t, x, P) when given, measurements before it skipped; else at the first measurement with
    P0 = diag(initial_variance)."""
    odometry = clean_odometry(odometry)
    measurements, duplicates = clean_measurements(measurements)
    rows, events = _Rows(), []
    if duplicates:
        events.append(duplicates_event(float(measurements.t_s[0]), duplicates))
    if not len(measurements.t_s):
        return rows.result(), events
    core = _Core(odometry, config)
    if init is None:
        t0, z0 = float(measurements.t_s[0]), measurements.pose[0]
        state = _initial_state(config, t0, z0)
        rows.add(t0, state.x.copy(), state.P.copy(), z0, np.zeros(3), 0.0, Status.UPDATE)
        first = 1
    else:
        t0 = float(init[0])
        state = _State(t0, init[1].astype(np.float64).copy(), init[2].astype(np.float64).copy(), t0)
        first = int(np.searchsorted(measurements.t_s, t0, side="right"))
    for t, z in zip(measurements.t_s[first:], measurements.pose[first:], strict=True):
        core.measure(state, float(t), z, rows, events)
    if len(odometry.t_s) and odometry.t_s[-1] > state.t:
        core.outage_rows(state, float(odometry.t_s[-1]), rows, events)
    return rows.result(), events


class OrderedFilter:
    """Measurements as they arrive (odometry given up front). A measurement older than the last
    one used is inserted by re-filtering from the snapshot before it, within ``history_s``."""

    def __init__(
        self, odometry: OdometryLike, config: FilterConfig, history_s: float = DEFAULT_HISTORY_S, *, live: bool = False
    ) -> None:
        # live: the odometry object grows while the filter runs (rollo.filter.live.GrowingOdometry)
        self.core = _Core(
            odometry if live else clean_odometry(Odometry(odometry.t_s, odometry.left_rad_s, odometry.right_rad_s)),
            config,
        )
        self.config = config
        self.history_s = history_s
        self.live = live  # live: rows that can no longer be revised are forgotten (hours of a run)
        self.first_row: tuple[float, np.ndarray] | None = None  # (t, x) of the very first row
        self._state: _State | None = None
        self._history: list[tuple[float, np.ndarray, _State]] = []  # (t, z, state before it)
        self.dropped_late = 0
        self.events: list[FilterEvent] = []
        self._rows: dict[float, tuple[np.ndarray, np.ndarray, int, np.ndarray, np.ndarray, float]] = {}
        self._touched: list[float] = []

    def add(self, t_s: float, z: np.ndarray) -> None:
        if self._state is None:
            self._state = _initial_state(self.config, t_s, z)
            self.first_row = (t_s, self._state.x.copy())
            self._rows[t_s] = (self._state.x.copy(), self._state.P.copy(), Status.UPDATE, z.copy(), np.zeros(3), 0.0)
            self._touched.append(t_s)
            self._history.append((t_s, z, _copy(self._state)))
            return
        if t_s >= self._state.t:
            self._step(t_s, z)
            return
        start = next((i for i, (t, _, _) in enumerate(self._history) if t > t_s), None)
        if start is None or self._history[-1][0] - t_s > self.history_s:
            self.dropped_late += 1
            self.events.append(too_late_event(t_s))
            return
        replay = sorted([(t_s, z), *[(t, zz) for t, zz, _ in self._history[start:]]], key=lambda item: item[0])
        if start == 0:  # older than the first measurement: the filter starts from it instead
            self._rows.clear()
            self._history.clear()
            self._state = None
            for t, zz in replay:
                self.add(t, zz)
            return
        self._state = _copy(self._history[start][2])
        del self._history[start:]
        for t, zz in replay:
            self._step(t, zz)

    def _step(self, t_s: float, z: np.ndarray) -> None:
        assert self._state is not None
        before = _copy(self._state)
        rows = _Rows()
        self.core.measure(self._state, t_s, z, rows, self.events)
        self._store(rows)
        self._history.append((t_s, z, before))
        horizon = t_s - self.history_s
        while len(self._history) > 1 and self._history[0][0] < horizon:
            self._history.pop(0)

    def _store(self, rows: _Rows) -> None:
        for t, x, P, z, nu, nis, status in zip(
            rows.t, rows.x, rows.P, rows.z, rows.nu, rows.nis, rows.status, strict=True
        ):
            self._rows[t] = (x, P, status, z, nu, nis)
            self._touched.append(t)

    #: A live filter keeps its rows this long beyond its history (s): they can still be asked for.
    KEPT_S = 5.0
    #: ... and, in an outage (no measurement, prediction rows only), this long behind its state.
    OUTAGE_KEPT_S = 60.0

    def forget_handed_out(self) -> None:
        """A live filter's rows older than any measurement can revise (the history and
        :data:`KEPT_S`), or long behind the state in an outage, go: the caller has taken them
        (:meth:`rows_at`). Rows are keyed in the order they were made."""
        if not self.live or not self._history or self._state is None:
            return
        horizon = max(self._history[0][0] - self.KEPT_S, self._state.t - self.OUTAGE_KEPT_S)
        while self._rows:
            oldest = next(iter(self._rows))
            if oldest >= horizon:
                break
            del self._rows[oldest]

    def latest(self) -> tuple[float, np.ndarray, float] | None:
        """(t, x, the newest measurement's stamp) of the newest state (None: not started)."""
        if self._state is None:
            return None
        return self._state.t, self._state.x.copy(), self._state.last_measurement_s

    def oldest_needed_s(self) -> float | None:
        """The earliest time a measurement can still take the filter back to (None: not started)."""
        return self._history[0][2].t if self._history else None

    def add_live(self, t_s: float, z: np.ndarray) -> list[float]:
        """:meth:`add`, returning the stamps of the rows it added or revised."""
        self._touched = []
        self.add(t_s, z)
        return self._touched

    def predict_until(self, t_s: float) -> list[float]:
        """Prediction rows up to ``t_s`` when the measurements have been silent past the timeout."""
        if self._state is None:
            return []
        rows = _Rows()
        self.core.outage_rows(self._state, t_s, rows, self.events)
        fresh = _Rows()
        for t, x, P, z, nu, nis, status in zip(
            rows.t, rows.x, rows.P, rows.z, rows.nu, rows.nis, rows.status, strict=True
        ):
            if t not in self._rows:
                fresh.add(t, x, P, z, nu, nis, status)
        self._touched = []
        self._store(fresh)
        return self._touched

    def rows_at(self, stamps: list[float]) -> FilterResult:
        """The rows at these stamps, as a FilterResult."""
        rows = _Rows()
        for t in stamps:
            x, P, status, z, nu, nis = self._rows[t]
            rows.add(t, x, P, z, nu, nis, status)
        return rows.result()

    def estimates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, x, status) of every row so far, by stamp."""
        times = np.array(sorted(self._rows))
        x = np.array([self._rows[t][0] for t in times]).reshape(len(times), 3)
        status = np.array([self._rows[t][2] for t in times], dtype=np.int8)
        return times, x, status


def _copy(state: _State) -> _State:
    return _State(
        state.t, state.x.copy(), state.P.copy(), state.last_measurement_s, state.timed_out, state.rejected_in_a_row
    )

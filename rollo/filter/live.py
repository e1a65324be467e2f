"""The filter on live streams: wheel speeds and mocap samples as they come, rows out as they happen.

:class:`GrowingOdometry` is an append-only odometry log the ordered filter reads in place.
:class:`LivePreprocessor` is the preprocessor of :mod:`rollo.mocap.preprocess` one sample at a
time (same output: at each tick the latest valid sample, published when a later sample shows the
tick has passed). :class:`LiveLocalizer` ties them to an :class:`OrderedFilter` and is
thread-safe: the real-time simulator feeds mocap from its own thread.
"""

from __future__ import annotations

import contextlib
import math
from collections import deque
from contextlib import AbstractContextManager
from dataclasses import dataclass

import numpy as np

from rollo.filter.ordered import OrderedFilter
from rollo.filter.seed import dead_reckoning_held, held_until
from rollo.filter.types import FilterConfig, FilterResult
from rollo.mocap.preprocess import DEFAULT_RATE_HZ, DEFAULT_SAMPLESIZE
from rollo.numerics.angles import wrap_angle
from rollo.numerics.timeseries import Odometry
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import OdometryParams

_TICK_SLACK_S = 1e-6


class GrowingOdometry:
    """Wheel speeds appended in time order; ``t_s`` etc. are views of what is filled."""

    def __init__(self, capacity: int = 1024) -> None:
        self._data = np.empty((3, capacity))
        self._n = 0

    def append(self, t_s: float, left_rad_s: float, right_rad_s: float) -> None:
        if self._n and t_s < self._data[0, self._n - 1]:
            return  # out of order odometry is dropped; the driver's clock does not step back
        if self._n and t_s == self._data[0, self._n - 1]:
            self._n -= 1  # the same stamp again: the last one counts
        if self._n == self._data.shape[1]:
            grown = np.empty((3, 2 * self._n))
            grown[:, : self._n] = self._data[:, : self._n]
            self._data = grown
        self._data[:, self._n] = (t_s, left_rad_s, right_rad_s)
        self._n += 1

    def forget_before(self, t_s: float) -> None:
        """Drop the samples before the last one at or before ``t_s`` (that one is held from its
        stamp: it is still the speed at ``t_s``). The log is compacted when more than half of it
        would go: amortised, a live run's log stays the size of its recent past."""
        drop = int(np.searchsorted(self._data[0, : self._n], t_s, side="right")) - 1
        if drop <= 0 or drop < self._n // 2:
            return
        self._data[:, : self._n - drop] = self._data[:, drop : self._n]
        self._n -= drop

    @property
    def t_s(self) -> np.ndarray:
        return self._data[0, : self._n]

    @property
    def left_rad_s(self) -> np.ndarray:
        return self._data[1, : self._n]

    @property
    def right_rad_s(self) -> np.ndarray:
        return self._data[2, : self._n]


#: A stream is regular when its last intervals are whole multiples of the shortest (to this share
#: of it): a camera-synced mocap's frames, some of them lost.
REGULAR_TOLERANCE = 0.01
#: A mocap sample reaches the filter at most this long after its stamp (s): once the clock is past
#: a tick by this much with no later sample, the latest one is the tick's (the last measurement
#: before an outage, else held until the mocap came back, seconds late, and dropped).
MEASUREMENT_DELAY_S = 0.1
#: How many intervals show a stream regular.
REGULAR_INTERVALS = 8
#: A sample is the latest at a tick for sure when the next can come no earlier than this share of
#: the stream's interval before the tick.
NEXT_SAMPLE_MARGIN = 0.05


class LivePreprocessor:
    """Mocap samples one by one → measurements at ``rate_hz`` (latest or mean of ``samplesize``).

    A tick's measurement is known for sure once a sample after the tick has come: the next
    sample's. On a regular stream (Motive's camera-synced frames: intervals whole multiples of
    the frame period, some frames lost) the next sample comes no earlier than one period after
    this one: when that is past the tick, this sample is the latest there and goes out at its
    arrival, not a frame later. The measurements are the batch preprocessor's
    (:func:`rollo.mocap.preprocess.preprocess`) except when the stream's interval shrinks (its
    rate raised): a sample then at or before a tick already published adds a measurement there.
    """

    def __init__(
        self,
        rate_hz: float = DEFAULT_RATE_HZ,
        mode: str = "latest",
        samplesize: int = DEFAULT_SAMPLESIZE,
        yaw_offset_rad: float = 0.0,
    ) -> None:
        self.period_s = 1.0 / rate_hz
        self.mode = mode
        self.yaw_offset_rad = yaw_offset_rad
        self._window: deque[tuple[float, float, float, float]] = deque(maxlen=samplesize)
        self._first_s: float | None = None
        self._tick = 0  # index of the next tick to publish
        self._published_sample = -1
        self._count = 0
        self._stamps: deque[float] = deque(maxlen=REGULAR_INTERVALS + 1)  # of the valid samples

    def _least_next_s(self) -> float | None:
        """The earliest stamp the next sample can have on a regular stream (None: not regular)."""
        stamps = self._stamps
        if len(stamps) <= REGULAR_INTERVALS:
            return None
        intervals = [b - a for a, b in zip(stamps, list(stamps)[1:], strict=False)]
        period = min(intervals)
        if period <= 0.0:
            return None
        for interval in intervals:
            ratio = interval / period
            if abs(ratio - round(ratio)) > REGULAR_TOLERANCE:
                return None
        return stamps[-1] + period * (1.0 - NEXT_SAMPLE_MARGIN)

    def _tick_s(self, k: int) -> float:
        assert self._first_s is not None
        return self._first_s + k * self.period_s

    def _first_tick_not_before(self, target_s: float) -> int:
        """The smallest tick index after the current one whose time is not before ``target_s``
        (the current tick's time is before it)."""
        assert self._first_s is not None
        k = max(self._tick + 1, math.ceil((target_s - self._first_s) / self.period_s))
        while self._tick_s(k) < target_s:  # float rounding: a step or two at most
            k += 1
        while k - 1 > self._tick and self._tick_s(k - 1) >= target_s:
            k -= 1
        return k

    def _emit(self) -> tuple[float, np.ndarray]:
        if self.mode == "latest":
            t, x, y, th = self._window[-1]
        else:
            t0 = self._window[0][0]  # from the first: a sum of epoch stamps loses µs to rounding
            t = t0 + sum(s[0] - t0 for s in self._window) / len(self._window)
            x = sum(s[1] for s in self._window) / len(self._window)
            y = sum(s[2] for s in self._window) / len(self._window)
            th = math.atan2(sum(math.sin(s[3]) for s in self._window), sum(math.cos(s[3]) for s in self._window))
        return t, np.array([x, y, float(wrap_angle(th + self.yaw_offset_rad))])

    def due(self, until_s: float) -> list[tuple[float, np.ndarray]]:
        """The measurement of a tick the clock has passed (``until_s``: the clock less
        :data:`MEASUREMENT_DELAY_S`) with no sample after it: the latest one, once."""
        if not self._window or self._published_sample == self._count - 1:
            return []
        if self._tick_s(self._tick) > until_s:
            return []
        self._published_sample = self._count - 1
        return [self._emit()]

    def add(self, t_s: float, xyz: np.ndarray, valid: bool = True) -> list[tuple[float, np.ndarray]]:
        """Measurements that fall due with this sample (usually none or one)."""
        if not valid or not math.isfinite(t_s) or not np.all(np.isfinite(xyz)):
            return []
        if self._window and t_s < self._window[-1][0]:
            return []  # out of order: the mocap client's clock map does not step back
        out: list[tuple[float, np.ndarray]] = []
        if self._first_s is None:
            self._first_s = t_s
        # ticks passed before this sample: the latest sample then was the previous one, published
        # once; the next tick is found by arithmetic, not by a step per tick (a sample after a
        # long outage, or one stamped far ahead, must not cost a loop over every tick between)
        target = t_s - _TICK_SLACK_S
        if self._window and self._tick_s(self._tick) < target:
            if self._published_sample != self._count - 1:
                out.append(self._emit())
                self._published_sample = self._count - 1
            self._tick = self._first_tick_not_before(target)
        self._window.append((t_s, float(xyz[0]), float(xyz[1]), float(xyz[2])))
        self._stamps.append(t_s)
        self._count += 1
        tick_s = self._tick_s(self._tick)
        if abs(tick_s - t_s) <= _TICK_SLACK_S:  # a sample right on its tick
            out.append(self._emit())
            self._published_sample = self._count - 1
            self._tick += 1
        else:
            least_next = self._least_next_s()
            if least_next is not None and least_next > tick_s + _TICK_SLACK_S:
                # the latest at the coming tick, for sure: out now; the tick passes with the next sample
                out.append(self._emit())
                self._published_sample = self._count - 1
        return out


@dataclass(frozen=True, slots=True)
class LatestState:
    """The filter's newest state: what :meth:`LiveLocalizer.estimate_at` brings forward."""

    t_s: float
    x: np.ndarray  # x (m), y (m), θ (rad)
    last_measurement_s: float  # the newest measurement it has taken (used or rejected)


@dataclass(frozen=True, slots=True)
class LiveEstimate:
    """The live estimate brought to a moment with the wheel speeds since the filter's newest
    state (held from their stamps: what was commanded)."""

    t_s: float
    pose: np.ndarray  # x (m), y (m), θ (rad, wrapped)
    state_s: float  # the filter state it comes from
    last_measurement_s: float


#: Wheel speeds kept for :meth:`LiveLocalizer.estimate_at` (a sample per tick and per change).
RECENT_ODOMETRY = 4096


class LiveLocalizer:
    """The live filter of a run: odometry and mocap in, new rows out. Every call holds ``lock``:
    a run whose mocap arrives on another thread gives a ``threading.Lock`` (this module starts
    no threads), but :meth:`odometry_sample` and :meth:`estimate_at`, which the driver's thread
    calls: they wait on nothing."""

    def __init__(
        self,
        config: FilterConfig,
        preprocessor: LivePreprocessor | None = None,
        odometry_params: OdometryParams | None = None,
        lock: AbstractContextManager[object] | None = None,
    ) -> None:
        self.odometry_params = odometry_params or OdometryParams()
        self.odometry = GrowingOdometry()
        self.filter = OrderedFilter(self.odometry, config, live=True)
        self.preprocessor = preprocessor or LivePreprocessor()
        self._lock = lock if lock is not None else contextlib.nullcontext()
        self._dr_pose: np.ndarray | None = None  # dead reckoning: last pose and its stamp
        self._dr_t = 0.0
        self._dr_shown_s = -np.inf  # the latest stamp returned: what is returned never goes back
        #: wheel speeds handed over by the driver's thread, taken in under the lock by the others
        self._incoming: deque[tuple[float, float, float]] = deque()
        #: ... and kept by the driver's thread for its own estimate_at (no other thread reads it)
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=RECENT_ODOMETRY)
        #: the newest state, replaced whole under the lock, read without it
        self.latest: LatestState | None = None

    def odometry_sample(self, t_s: float, left_rad_s: float, right_rad_s: float) -> None:
        """A commanded wheel-speed pair, taken as the robot executes it (fitted scales and lag).
        Called on the driver's thread: it only hands the pair over (a ``deque`` append), never
        waits for the lock the mocap's thread holds while it filters."""
        self._incoming.append((t_s, left_rad_s, right_rad_s))
        self._recent.append((t_s, left_rad_s, right_rad_s))

    def estimate_at(self, now_s: float) -> LiveEstimate | None:
        """The filter's newest state brought to ``now_s`` on the wheel speeds since (None before
        the filter's first row). Called on the driver's thread, the one that hands the wheel
        speeds over: it takes no lock (the state is read whole, the wheel speeds are its own)."""
        latest = self.latest
        if latest is None:
            return None
        pose = latest.x
        recent = list(self._recent)
        if now_s > latest.t_s and recent:
            reckoned = dead_reckoning_held(held_until(self._executed(recent), now_s), pose, latest.t_s)
            if len(reckoned):
                pose = reckoned.pose[-1]
        return LiveEstimate(
            now_s, np.array([pose[0], pose[1], float(wrap_angle(pose[2]))]), latest.t_s, latest.last_measurement_s
        )

    def _keep_latest(self) -> None:
        """The filter's newest state, for estimate_at (under the lock)."""
        state = self.filter.latest()
        if state is not None:
            self.latest = LatestState(*state)

    def _executed(self, samples: list[tuple[float, float, float]]) -> Odometry:
        """Commanded (t, left, right) samples as the robot executes them (the fit's scales and lag)."""
        t, left, right = (np.array(column) for column in zip(*samples, strict=True))
        odometry = Odometry(t, left, right)
        return odometry if self.odometry_params == OdometryParams() else self.odometry_params.apply(odometry)

    def _take_odometry(self) -> None:
        """The wheel speeds handed over so far, into the log (under the lock)."""
        taken = [self._incoming.popleft() for _ in range(len(self._incoming))]  # the others' go on
        if not taken:
            return
        moved = self._executed(taken)
        for t_s, left_rad_s, right_rad_s in zip(
            moved.t_s.tolist(), moved.left_rad_s.tolist(), moved.right_rad_s.tolist(), strict=True
        ):
            self.odometry.append(t_s, left_rad_s, right_rad_s)

    def mocap_samples(self, t_s: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> FilterResult | None:
        """Feed mocap samples; returns the filter rows they produced (or revised), if any."""
        with self._lock:
            self._take_odometry()
            touched: list[float] = []
            for t, pose, ok in zip(t_s.tolist(), xyz, valid.tolist(), strict=True):
                for stamp, z in self.preprocessor.add(t, pose, ok):
                    touched.extend(self.filter.add_live(stamp, z))
            rows = self.filter.rows_at(sorted(set(touched))) if touched else None
            self.filter.forget_handed_out()
            self._keep_latest()
            return rows

    def dead_reckoning(self, now_s: float | None = None) -> Trajectory | None:
        """New dead-reckoning poses (same control, no correction) since the last call, from the
        filter's first estimate: at the odometry stamps known so far, and at ``now_s`` with the
        last wheel speeds held (that last pose is shown, not built on)."""
        with self._lock:
            self._take_odometry()
            if self._dr_pose is None:
                first = self.filter.first_row
                if first is None:
                    return None
                self._dr_t, self._dr_pose = first[0], first[1].copy()
            odometry = Odometry(self.odometry.t_s, self.odometry.left_rad_s, self.odometry.right_rad_s)
            reckoned = dead_reckoning_held(odometry, self._dr_pose, self._dr_t)
            if len(reckoned):
                self._dr_t, self._dr_pose = float(reckoned.t_s[-1]), reckoned.pose[-1].copy()
            if now_s is not None and now_s > self._dr_t and len(odometry.t_s):
                last = Odometry(
                    np.array([self._dr_t]), odometry.left_rad_s[-1:].copy(), odometry.right_rad_s[-1:].copy()
                )
                extra = dead_reckoning_held(held_until(last, now_s), self._dr_pose, self._dr_t)
                reckoned = Trajectory.concatenate([reckoned, extra])
            # Odometry can arrive stamped before a held pose already shown at an earlier call's
            # ``now_s`` (another thread shows it): those poses are not shown, time never goes back.
            reckoned = reckoned.select(reckoned.t_s > self._dr_shown_s)
            if len(reckoned):
                self._dr_shown_s = float(reckoned.t_s[-1])
            self._forget_odometry()
            return reckoned if len(reckoned) else None

    #: Wheel speeds are kept this long before what the filter and the dead reckoning still need (s).
    ODOMETRY_KEPT_S = 10.0

    def _forget_odometry(self) -> None:
        """The wheel speeds nothing can use again go (under the lock): a live run of hours."""
        needed = self.filter.oldest_needed_s()
        if needed is None or self._dr_pose is None:
            return
        self.odometry.forget_before(min(needed, self._dr_t) - self.ODOMETRY_KEPT_S)

    def advance(self, t_s: float) -> FilterResult | None:
        """Let time pass: the measurement of a tick long passed (:meth:`LivePreprocessor.due`),
        prediction rows when mocap has been silent for longer than the timeout."""
        with self._lock:
            self._take_odometry()
            touched: list[float] = []
            for stamp, z in self.preprocessor.due(t_s - MEASUREMENT_DELAY_S):
                touched.extend(self.filter.add_live(stamp, z))
            stamps = sorted(set(touched + self.filter.predict_until(t_s)))
            rows = self.filter.rows_at(stamps) if stamps else None
            self.filter.forget_handed_out()
            self._keep_latest()
            return rows


__all__ = ["GrowingOdometry", "LatestState", "LiveEstimate", "LiveLocalizer", "LivePreprocessor"]

"""A run's recording: the run's objects (datagrams, simulator samples, filter rows, the UMBmark
summary) turned into the arrays that :mod:`rollo.record` logs, buffered where columns pay off.

The blueprint comes from the command (:data:`BlueprintFor`): the library does not choose
layouts.
"""

from __future__ import annotations

import contextlib
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Concatenate, Generic, ParamSpec, TypeVar

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rollo.errors import RecordingError
from rollo.filter.types import DEFAULT_TIMEOUT_S, FilterResult
from rollo.io.link import Endpoint
from rollo.numerics.availability import Availability
from rollo.numerics.trajectory import Trajectory
from rollo.process.background import Background
from rollo.record import paths
from rollo.record.filter_log import drawn_dead_reckoning, log_filter, log_smoothed
from rollo.record.live_log import (
    Repeats,
    ScalarLog,
    log_command,
    log_datagrams,
    log_emergency,
    log_event,
    log_key,
    log_wheel_speed_columns,
    log_wheel_speeds,
)
from rollo.record.markers import leaving, log_legend, log_map_markers, log_scale_bar
from rollo.record.pose_log import Trail, glyph_length_m, log_dead_reckoning, log_mocap, log_truth
from rollo.record.sink import RecordingSink
from rollo.record.style import BOUND, CCW, CW, DEAD_RECKONING, EMERGENCY_STOP, Styles, layer_z
from rollo.record.summary_log import log_summary_table, log_summary_text, log_umbmark_plot
from rollo.record.timeline import Timelines
from rollo.robot.kinematics import WheelSpeeds
from rollo.robot.model import datagram_wheel_speeds
from rollo.robot.protocol import decode_datagram, hex_string
from rollo.robot.square import Direction, UmbmarkSummary, summary_markdown
from rollo.run.viewer_relay import RelayStart, ViewerRelay
from rollo.run.web_viewer import start_serving
from rollo.sim.robot import SimSamples

#: The map's framing: centre x (m), centre y (m), extent (m) that the top-down camera shows.
Framing = tuple[float, float, float]
#: A recording's layout, chosen by the command: from the application id, the map's framing
#: where the run knows it, and (at the end) the entities the recording holds, so that no view is
#: empty (None: all of them, at the opening); None: no blueprint.
BlueprintFor = Callable[[str, Framing | None, frozenset[str] | None], rrb.Blueprint | None]
#: Room kept around the data on the map, as a fraction of its size on each side.
FRAMING_MARGIN = 0.15
#: The smallest extent framed (m): a robot standing still still shows its surroundings.
FRAMING_LEAST_M = 0.5


def _box(x_m: np.ndarray, y_m: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(low, high) corners of the finite points (x[i], y[i]); None without one. Column by column,
    without a stacked copy: an hour's replay frames 180,000 points."""
    x, y = np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64)
    finite = np.isfinite(x) & np.isfinite(y)
    if not finite.all():
        x, y = x[finite], y[finite]
    if not len(x):
        return None
    return np.array([x.min(), y.min()]), np.array([x.max(), y.max()])


def framing_of(*xy: np.ndarray) -> Framing | None:
    """The framing that shows every point given ((n, 2+) arrays, x and y first), with a margin;
    None without a finite point."""
    arrays = [np.asarray(points) for points in xy if len(points)]
    boxes = [box for points in arrays if (box := _box(points[:, 0], points[:, 1])) is not None]
    if not boxes:
        return None
    low, high = np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)
    centre = (low + high) / 2.0
    extent = max(float(np.max(high - low)) * (1.0 + 2.0 * FRAMING_MARGIN), FRAMING_LEAST_M)
    return float(centre[0]), float(centre[1]), extent


#: A live run's rows (simulator samples, filter rows, datagrams, dead reckoning) are buffered and
#: sent in columns of at least this much time (s): a viewer still sees them move.
FLUSH_SPAN_S = 0.25
#: A virtual-clock run's (a simulated square): its data time runs far ahead of the wall clock,
#: so columns of this span (s of data, milliseconds of wall time) cost the writer a fraction of
#: the calls (a closed-loop square sends a datagram every tick).
VIRTUAL_FLUSH_SPAN_S = 5.0


T = TypeVar("T")


class _SpanBuffer(Generic[T]):
    """Parts of a stream held until they span ``span_s`` of data time, then sent in columns."""

    def __init__(self, span_s: float) -> None:
        self.span_s = span_s
        self._parts: list[T] = []
        self._first_s = 0.0

    def add(self, part: T, first_s: float, last_s: float) -> bool:
        """Hold ``part`` (its stamps from ``first_s`` to ``last_s``); whether it is time to send."""
        if not self._parts:
            self._first_s = first_s
        self._parts.append(part)
        return last_s - self._first_s >= self.span_s

    def take(self) -> list[T]:
        """What is held, in order; the buffer empty."""
        parts, self._parts = self._parts, []
        return parts


@dataclass(frozen=True, slots=True)
class ViewerOptions:
    """The recording's blueprint and where else it is shown."""

    spawn: bool = False
    connect_url: str | None = None
    blueprint: BlueprintFor | None = None
    #: ``--serve-web``: the web viewer started when the recording opens, streamed to like
    #: ``connect_url``, holding these blueprints for viewers that come late; ``told`` prints its URL
    serve_web: Endpoint | None = None
    serve_blueprints: tuple[Path, ...] = ()
    told: Callable[[str], None] | None = None


class _Bounds:
    """The box of the positions drawn on the map so far: a live run's framing at its end."""

    def __init__(self) -> None:
        self.low = np.full(2, np.inf)
        self.high = np.full(2, -np.inf)

    def add(self, x_m: np.ndarray, y_m: np.ndarray) -> None:
        box = _box(x_m, y_m)
        if box is not None:
            self.low = np.minimum(self.low, box[0])
            self.high = np.maximum(self.high, box[1])

    def framing(self) -> Framing | None:
        return framing_of(np.vstack([self.low, self.high])) if np.all(np.isfinite(self.low)) else None


P = ParamSpec("P")
#: How long closing a live recording waits for its writer to catch up (s): a disk that takes
#: longer than this for what a run queued has stalled (a hung network file system).
CATCH_UP_S = 30.0


def _queued(method: Callable[Concatenate[Recorder, P], None]) -> Callable[Concatenate[Recorder, P], None]:
    """A logging call of a live run: queued for the recording's writer thread (and the viewer's
    process), so the caller never waits on the file, the stream's lock or a viewer. Called on the
    writer thread, or on a recorder without one, it runs at once."""
    name = method.__name__

    def call(self: Recorder, /, *args: P.args, **kwargs: P.kwargs) -> None:
        if self._relay is not None:
            self._relay.call(name, args, kwargs)
        writer = self._writer
        if writer is None or threading.current_thread() is writer.thread:
            method(self, *args, **kwargs)
            return
        if threading.current_thread() is self._owner:
            self.check()  # a failed write ends the run at its next log call, in the run's thread
        writer.submit(method, self, *args, **kwargs)  # a queue that is full drops it: told at the end

    call.__name__, call.__qualname__, call.__doc__ = name, method.__qualname__, method.__doc__
    return call


class Recorder:
    """One run's recording. Thread-safe: the real-time simulator logs from its own thread.

    ``origin_s`` (s since the epoch) is run time 0. ``framing`` is the map's, when the run knows
    where the robot will go. ``remake`` makes the blueprint again at the end from the framing
    (without one, framed on what was drawn: a live run's path is known only then) and the
    entities drawn, so that the recording opens with no empty view.

    A live run's recorder (``live=True``, :func:`open_recorder`) does its logging on a thread of
    its own: the driver's tick, the mocap's thread and the simulator's only queue their calls
    (:func:`_queued`), and a write error is raised at the run thread's next call (or by
    :meth:`check`). Its viewer, if any, is fed by :class:`~rollo.run.viewer_relay.ViewerRelay`."""

    def __init__(
        self,
        sink: RecordingSink,
        origin_s: float,
        framing: Framing | None = None,
        remake: Callable[[Framing | None, frozenset[str]], rrb.Blueprint | None] | None = None,
        *,
        live: bool = False,
        relay: ViewerRelay | None = None,
        flush_span_s: float = FLUSH_SPAN_S,
    ) -> None:
        self._writer = Background("rollo-recorder") if live else None
        self._owner = threading.current_thread()
        self._relay = relay
        self._late_error: BaseException | None = None  # the writer's, not raised before its end
        self.sink = sink
        self.path = sink.path
        self.blueprint_path = self.sink.blueprint_path
        self.datagrams = 0
        self.styles = Styles()
        self.times = Timelines(origin_s)
        self.times.state_origin(self.sink.stream)  # nothing else logs yet; a write error is told at the next call
        # out before any row: Rerun holds static chunks back until a flush, and a file cut short
        # (a full disk, a kill) without the origin would have rows whose stamps cannot be read
        self.sink.stream.flush()
        #: the filter's timeout: a gap in the measurements longer than it is an outage
        self.outage_timeout_s = DEFAULT_TIMEOUT_S
        self._framing = framing
        self._glyph_m = glyph_length_m(None if framing is None else framing[2])
        self._remake = remake
        self._bounds = _Bounds()
        self._scalars = ScalarLog(self.styles, self.times)
        self.flush_span_s = flush_span_s
        self._buffer: list[SimSamples] = []
        self._filter_buffer: _SpanBuffer[FilterResult] = _SpanBuffer(flush_span_s)
        # (t, datagram, with its wheel speeds)
        self._datagram_buffer: _SpanBuffer[tuple[float, bytes, bool]] = _SpanBuffer(flush_span_s)
        self._reckoning_buffer: _SpanBuffer[Trajectory] = _SpanBuffer(flush_span_s)
        self._estimate_trail = Trail()
        self._dead_reckoning_trail = Trail()
        self._truth_trail = Trail()
        self._mocap_trail = Trail()
        self._availability: Availability | None = None
        self._last_xy: np.ndarray | None = None  # where the robot was last drawn: an emergency's marker
        self._final_blueprint: rrb.Blueprint | None = None
        self._repeats = Repeats()
        self._reckoned: list[Trajectory] = []  # the dead reckoning as drawn: where it leaves the map

    @property
    def stream(self) -> rr.RecordingStream:
        """The recording stream, for columnar logging by offline runs (one thread)."""
        return self.sink.stream

    # --- live samples ---------------------------------------------------------------------

    @_queued
    def datagram(self, t_s: float, datagram: bytes, *, with_wheel_speeds: bool = True) -> None:
        """One datagram sent: its row, the commanded levels and (unless the caller publishes them
        itself, as the driver does at every tick) the modelled wheel speeds."""
        with self.sink.writing() as rec:
            self.datagrams += 1
            if self._datagram_buffer.add((t_s, datagram, with_wheel_speeds), t_s, t_s):
                self._flush_datagrams(rec)

    def _flush_datagrams(self, rec: rr.RecordingStream) -> None:
        rows = self._datagram_buffer.take()
        if not rows:
            return
        decoded = [decode_datagram(datagram) for _, datagram, _ in rows]
        log_datagrams(
            rec,
            self.styles,
            self.times,
            np.array([t for t, _, _ in rows]),
            [hex_string(datagram) for _, datagram, _ in rows],
            [d.mode.name.lower() for d in decoded],
            np.array([d.left_pct for d in decoded]),
            np.array([d.right_pct for d in decoded]),
        )
        with_speeds = [(t, datagram_wheel_speeds(datagram)) for t, datagram, with_wheels in rows if with_wheels]
        if with_speeds:
            log_wheel_speed_columns(
                rec,
                self.styles,
                self.times,
                np.array([t for t, _ in with_speeds]),
                np.array([w.left_rad_s for _, w in with_speeds]),
                np.array([w.right_rad_s for _, w in with_speeds]),
            )

    @_queued
    def wheel_speeds(self, t_s: float, speeds: WheelSpeeds) -> None:
        """Modelled wheel speeds published by the driver (rad/s)."""
        with self.sink.writing() as rec:
            self._flush_datagrams(rec)  # any of theirs first: each entity's rows in time order
            log_wheel_speeds(rec, self._scalars, t_s, speeds.left_rad_s, speeds.right_rad_s)

    @_queued
    def command(self, t_s: float, linear: float, angular: float, source: str) -> None:
        """A velocity command taken by the driver."""
        with self.sink.writing() as rec:
            log_command(rec, self._scalars, t_s, linear, angular, source)

    @_queued
    def key(self, t_s: float, key: str, speed: float, turn: float) -> None:
        """A key pressed in teleop and the speed/turn it gave."""
        with self.sink.writing() as rec:
            self.styles.mark(paths.KEY)
            log_key(rec, self.times, t_s, key, speed, turn)

    @_queued
    def emergency(self, t_s: float, active: bool, text: str) -> None:
        with self.sink.writing() as rec:
            log_emergency(rec, self._scalars, t_s, active, text)
            if active and self._last_xy is not None:
                self.styles.apply(rec, paths.MAP_MARKERS)
                log_map_markers(
                    rec,
                    self.times,
                    np.array([t_s]),
                    self._last_xy[None, :],
                    [EMERGENCY_STOP.label],
                    [EMERGENCY_STOP.color],
                )

    @_queued
    def event(self, t_s: float, text: str, level: str | None = "INFO") -> None:
        """An event in the log; one that repeats the one before it is counted, told once."""
        self._log_events(self._repeats.take(t_s, text, level))

    def _log_events(self, told: list[tuple[float, str, str | None]]) -> None:
        if told:
            self.styles.mark(paths.EVENTS)
            with self.sink.writing() as rec:
                for t, line, how in told:
                    log_event(rec, self.times, t, line, how)

    @_queued
    def summary(self, summary: UmbmarkSummary) -> None:
        """The UMBmark summary, as text and as numbers (static: it is about the whole run)."""
        with self.sink.writing() as rec:
            self.styles.mark(paths.SUMMARY)
            log_summary_text(rec, summary_markdown(summary), markdown=True)
            squares = summary.squares
            if squares:
                side = {Direction.CW: CW.color, Direction.CCW: CCW.color}
                centroids = summary.centroids
                e_max = summary.e_max_syst_m
                self.styles.mark(paths.UMBMARK_ERRORS)
                log_umbmark_plot(
                    rec,
                    np.array([[s.error_x_m * 1e3, s.error_y_m * 1e3] for s in squares]),
                    [""] * len(squares),  # the centres of gravity carry the labels: runs of a direction overlap
                    [side[s.direction] for s in squares],
                    np.array([[c.x_m * 1e3, c.y_m * 1e3] for c in centroids]).reshape(-1, 2),
                    [f"{c.direction.value}: r {c.radius_m * 1e3:.0f} mm" for c in centroids],
                    [side[c.direction] for c in centroids],
                    None if e_max is None else e_max * 1e3,
                )
            if squares:
                log_summary_table(
                    rec,
                    paths.SUMMARY_SQUARES,
                    {
                        "square": [s.square for s in squares],
                        "direction": [s.direction.value for s in squares],
                        "error_x_m": [s.error_x_m for s in squares],
                        "error_y_m": [s.error_y_m for s in squares],
                        "heading_error_rad": [s.heading_error_rad for s in squares],
                    },
                )
            if summary.centroids:
                e_max = summary.e_max_syst_m
                log_summary_table(
                    rec,
                    paths.SUMMARY_CENTROIDS,
                    {
                        "direction": [c.direction.value for c in summary.centroids],
                        "x_m": [c.x_m for c in summary.centroids],
                        "y_m": [c.y_m for c in summary.centroids],
                        "radius_m": [c.radius_m for c in summary.centroids],
                        "e_max_syst_m": math.nan if e_max is None else e_max,
                    },
                )

    @_queued
    def cross_track(self, t_s: float, cross_track_m: float) -> None:
        """``rollo follow``'s distance of the estimate from its leg at a decision (m; mm logged;
        NaN where a turn breaks the line)."""
        with self.sink.writing() as rec:
            self._scalars.times.set(rec, t_s)
            self._scalars.log(rec, paths.FOLLOW_CROSS_TRACK, cross_track_m * 1e3)

    @_queued
    def path_distance(self, t_s: np.ndarray, distance_m: np.ndarray) -> None:
        """The truth's distance from a followed path over the run (m; mm logged), in columns."""
        if len(t_s):
            with self.sink.writing() as rec:
                self.styles.apply(rec, paths.FOLLOW_TRUTH_DISTANCE)
                rec.send_columns(
                    paths.FOLLOW_TRUTH_DISTANCE,
                    indexes=self.times.columns(t_s),
                    columns=rr.Scalars.columns(scalars=np.asarray(distance_m) * 1e3),
                )

    @_queued
    def text_summary(self, text: str) -> None:
        with self.sink.writing() as rec:
            self.styles.mark(paths.SUMMARY)
            log_summary_text(rec, text)

    # --- simulator output (columnar) ------------------------------------------------------

    @_queued
    def sim_samples(self, samples: SimSamples) -> None:
        """Buffer simulator output; it is sent in columns every :data:`FLUSH_SPAN_S`."""
        self._add_samples(samples)

    @_queued
    def mocap(self, mocap: Trajectory, valid: np.ndarray) -> None:
        """Mocap poses from a live stream (NatNet) or an input: the valid ones are recorded like
        the simulator's."""
        # Not through sim_samples: that is queued (and relayed to the viewer) a second time.
        self._add_samples(SimSamples(mocap=mocap, mocap_arrival_s=mocap.t_s, mocap_valid=valid))

    def _add_samples(self, samples: SimSamples) -> None:
        if not len(samples.truth) and not len(samples.mocap):
            return
        with self.sink.writing() as rec:
            self._buffer.append(samples)
            first = self._buffer[0]
            if len(samples.truth) and len(first.truth):
                span = samples.truth.t_s[-1] - first.truth.t_s[0]
            elif len(samples.mocap) and len(first.mocap):
                span = samples.mocap.t_s[-1] - first.mocap.t_s[0]
            else:
                span = 0.0
            if span >= self.flush_span_s:
                self._flush_samples(rec)

    def _flush_samples(self, rec: rr.RecordingStream) -> None:
        if not self._buffer:
            return
        merged = SimSamples.concatenate(self._buffer)
        self._buffer = []
        truth = merged.truth
        if len(truth):
            log_truth(rec, self.styles, self.times, self._truth_trail, truth, self._glyph_m)
            self._bounds.add(truth.xy[:, 0], truth.xy[:, 1])
            self._last_xy = truth.xy[-1]
        valid = merged.mocap_valid
        if np.any(valid):
            mocap = merged.mocap.select(valid)
            log_mocap(rec, self.styles, self.times, self._mocap_trail, mocap)
            self._bounds.add(mocap.xy[:, 0], mocap.xy[:, 1])

    # --- live filter ----------------------------------------------------------------------

    @_queued
    def filter_rows(self, rows: FilterResult) -> None:
        """Rows of the live filter, buffered and sent in columns."""
        with self.sink.writing() as rec:
            if self._filter_buffer.add(rows, float(rows.t_s[0]), float(rows.t_s[-1])):
                self._flush_filter(rec)

    def _flush_filter(self, rec: rr.RecordingStream) -> None:
        parts = self._filter_buffer.take()
        if not parts:
            return
        chunk = FilterResult.concatenate(parts)
        if self._availability is None:
            self._availability = Availability(self.outage_timeout_s)
        log_filter(
            rec,
            chunk,
            styles=self.styles,
            times=self.times,
            estimate_trail=self._estimate_trail,
            availability=self._availability,
            glyph_m=self._glyph_m,
            view_extent_m=self._view_extent_m(),
        )
        self._bounds.add(chunk.x[:, 0], chunk.x[:, 1])
        self._last_xy = chunk.x[-1, :2]

    def _map_framing(self) -> Framing | None:
        """The map's framing: the run's, else (a live run) on what was drawn so far."""
        return self._framing if self._framing is not None else self._bounds.framing()

    def _view_extent_m(self) -> float:
        """What the map frames (m), so far: an ellipse wider than it is clipped and labelled with
        its size, as a replay's is."""
        framing = self._map_framing()
        return FRAMING_LEAST_M if framing is None else framing[2]

    def filter_run(
        self,
        result: FilterResult,
        dead_reckoning: Trajectory | None,
        logged: Trajectory | None,
        k_sigma: float,
        *,
        bands_until_s: float | None,
    ) -> None:
        """A whole offline run of the filter at once (a replay), columnar; one thread. Its
        measurements are the mocap it was given (:meth:`mocap`): drawn as that, not twice."""
        rec = self.stream
        log_filter(
            rec,
            result,
            dead_reckoning,
            logged,
            k_sigma,
            styles=self.styles,
            times=self.times,
            estimate_trail=self._estimate_trail,
            availability=Availability(self.outage_timeout_s),
            glyph_m=self._glyph_m,
            bands_until_s=bands_until_s,
            view_extent_m=None if self._framing is None else self._framing[2],
            measurements=False,
        )
        self._bounds.add(result.x[:, 0], result.x[:, 1])
        if dead_reckoning is not None and len(dead_reckoning):
            self._reckoned.append(drawn_dead_reckoning(dead_reckoning))

    def written(self) -> None:
        """Wait until Rerun has written out what was logged (an offline run, between its bulk
        calls): it encodes a whole stream's chunks at once, and what waits to be encoded is held
        in memory (the hour-long replay in a wheel-only venv peaked at 290 MB without this, 260 MB with it)."""
        self.sink.stream.flush()

    def smoothed_run(self, smoothed: Trajectory, k_sigma: float, bands_until_s: float | None) -> None:
        """The smoother's trajectory of an offline run (with its covariances), beside the
        filter's; one thread."""
        log_smoothed(
            self.stream,
            smoothed,
            styles=self.styles,
            times=self.times,
            k_sigma=k_sigma,
            glyph_m=self._glyph_m,
            bands_until_s=bands_until_s,
            view_extent_m=None if self._framing is None else self._framing[2],
        )

    @_queued
    def dead_reckoning(self, reckoned: Trajectory) -> None:
        """Dead-reckoning poses as they come, buffered and sent in columns, and their trail."""
        if not len(reckoned):
            return
        with self.sink.writing() as rec:
            if self._reckoning_buffer.add(reckoned, float(reckoned.t_s[0]), float(reckoned.t_s[-1])):
                self._flush_reckoning(rec)

    def _flush_reckoning(self, rec: rr.RecordingStream) -> None:
        parts = self._reckoning_buffer.take()
        if not parts:
            return
        reckoned = Trajectory.concatenate(parts)
        log_dead_reckoning(rec, self.styles, self.times, self._dead_reckoning_trail, reckoned)
        self._reckoned.append(drawn_dead_reckoning(reckoned))

    # --- end ------------------------------------------------------------------------------

    @_queued
    def flush(self) -> None:
        with self.sink.writing() as rec:
            self._flush_samples(rec)
            self._flush_datagrams(rec)
            self._flush_reckoning(rec)

    @_queued
    def plan(self, xy: np.ndarray) -> None:
        """A square's plan ((n, 2) m: where its commands take the robot in the model), drawn from
        the start: a square sent to a robot with no mocap shows what it meant to drive."""
        if len(xy) > 1:
            self._bounds.add(xy[:, 0], xy[:, 1])
            with self.sink.writing() as rec:
                self.styles.apply(rec, paths.PLAN)
                z = np.full(len(xy), layer_z(paths.PLAN))
                rec.log(paths.PLAN, rr.LineStrips3D([np.column_stack([xy, z])]), static=True)

    @_queued
    def marks(self, t_s: np.ndarray, xy: np.ndarray, labels: list[str], colors: list[tuple[int, int, int]]) -> None:
        """A square's legs and ends: labelled points on the map where and when the robot was."""
        if len(t_s):
            with self.sink.writing() as rec:
                self.styles.apply(rec, paths.SQUARE_MARKS)
                log_map_markers(rec, self.times, t_s, xy, labels, colors, paths.SQUARE_MARKS)

    def _last(self, rec: rr.RecordingStream) -> None:
        self._flush_samples(rec)
        self._flush_filter(rec)
        self._flush_datagrams(rec)
        self._flush_reckoning(rec)
        framing = self._map_framing()
        if framing is not None:
            drawn = self.styles.drawn()
            log_legend(
                rec,
                [(source.label, source.color) for entity, source in self.styles.map_sources() if entity in drawn],
                framing,
            )
            log_scale_bar(rec, framing, BOUND.color)
            self._mark_dead_reckoning_exit(rec, framing)

    def _mark_dead_reckoning_exit(self, rec: rr.RecordingStream, framing: Framing) -> None:
        """The map is framed on the estimate, the truth and the mocap, not on the dead reckoning,
        which drifts: where it leaves the frame, a label says so and where it ends."""
        if not self._reckoned:
            return
        reckoned = Trajectory.concatenate(self._reckoned)
        exit_ = leaving(reckoned.t_s, reckoned.xy, framing) if len(reckoned) else None
        if exit_ is not None:
            t_s, edge, label = exit_
            self.styles.apply(rec, paths.MAP_MARKERS)
            log_map_markers(rec, self.times, np.array([t_s]), edge[None, :], [label], [DEAD_RECKONING.color])

    @_queued
    def settings(self, values: dict[str, float | str]) -> None:
        """State settings the run is made with (name → number or text), as the recording's property
        (:data:`rollo.record.paths.SETTINGS_PROPERTY`): what ``rollo check`` expects by."""
        any_values: Any = rr.AnyValues  # its keyword arguments are the values' names
        with self.sink.writing() as rec:
            rec.send_property(paths.SETTINGS_PROPERTY, any_values(**values))

    @_queued
    def set_outage_timeout(self, timeout_s: float) -> None:
        """The filter's timeout: a gap in the measurements longer than it is an outage."""
        self.outage_timeout_s = timeout_s

    def check(self) -> None:
        """Raise the live writer's first error (a failed write: RecordingError), once."""
        if self._writer is not None:
            _raise_as_recording_error(self.path, self._writer.take_error())

    def _catch_up(self) -> None:
        """A live recorder's queue, written out before the end (bounded: see :data:`CATCH_UP_S`)."""
        writer = self._writer
        if writer is None:
            return
        self._writer = None  # from here on every call runs here, at once
        if not writer.stop(CATCH_UP_S):
            raise RecordingError(f"{str(self.path)!r}: the recording did not catch up in {CATCH_UP_S:g} s")
        self._late_error = writer.take_error()
        if writer.dropped:
            with contextlib.suppress(RecordingError):
                self.event(self.times.origin_s, f"recording: {writer.dropped} calls dropped (it fell behind)", "WARN")

    def close(self) -> None:
        """Flush everything, frame the map on what was drawn (a run that did not know its path)
        and put the recording in place of the target; safe to call twice (see
        :meth:`RecordingSink.close`). The viewer's process gets the same end, and is gone after
        at most a few seconds."""
        try:
            try:
                self._catch_up()
                self._log_events(self._repeats.flush())  # the last event's repeats, counted
            finally:
                self.sink.close(self._last, self._framed_blueprint_once)
            late, self._late_error = self._late_error, None
            _raise_as_recording_error(self.path, late)
        finally:
            self._close_relay()

    def close_viewer(self, final_blueprint: rrb.Blueprint | None) -> None:
        """A viewer's recorder (no file): its last drawing, and the run's final blueprint."""
        self.sink.close(self._last, lambda: final_blueprint)

    def _framed_blueprint(self) -> rrb.Blueprint | None:
        """The layout made again at the end: framed on what was drawn (a run that did not know
        its path), with the views of what the recording holds only."""
        if self._remake is None:
            return None
        return self._remake(self._map_framing(), self.styles.drawn())

    def _framed_blueprint_once(self) -> rrb.Blueprint | None:
        self._final_blueprint = self._framed_blueprint()
        return self._final_blueprint

    def _close_relay(self) -> None:
        relay, self._relay = self._relay, None
        if relay is not None:
            relay.close(self._final_blueprint)

    def end(self, *, kept: bool) -> None:
        """A live run's end: :meth:`close` once it drove (its target opened), else :meth:`discard`:
        nothing was driven, and an older file of that name stays as it was."""
        if kept:
            self.close()
        else:
            self.discard()

    def discard(self) -> None:
        """Close without keeping anything: an older file of that name stays as it was."""
        writer, self._writer = self._writer, None
        if writer is not None:
            writer.stop(0.0)
        relay, self._relay = self._relay, None
        if relay is not None:
            relay.kill()
        self.sink.discard()


def _raise_as_recording_error(path: Path | None, error: BaseException | None) -> None:
    if isinstance(error, RecordingError):
        raise error
    if error is not None:
        raise RecordingError(f"cannot record {str(path)!r}: {type(error).__name__}: {error}") from error


def open_recorder(
    output: Path,
    application_id: str,
    viewer: ViewerOptions,
    origin_s: float,
    framing: Framing | None = None,
    *,
    wall_clock: bool = True,
) -> Recorder:
    """The live recording of a run that starts at ``origin_s`` (s since the epoch), with the
    blueprint the command chose (framed on ``framing`` when the run knows where the robot will
    go, else on what was drawn, at the end), written from a thread of its own; a viewer (spawned,
    or ``--connect``) is fed from a process of its own. A run on the wall clock (``wall_clock``:
    it may last hours) writes its file without Rerun's footer, whose chunk list Rerun holds in
    memory until the end (see :class:`~rollo.record.sink.RecordingSink`): its memory stays flat."""
    choose = viewer.blueprint
    blueprint = None if choose is None else choose(application_id, framing, None)
    sink = RecordingSink(output, application_id, blueprint, footer=not wall_clock)
    relay = None
    connect_url = viewer.connect_url
    if viewer.spawn or connect_url is not None or viewer.serve_web is not None:
        try:
            if viewer.serve_web is not None:
                served = start_serving(viewer.serve_web, viewer.serve_blueprints)
                if viewer.told is not None:
                    viewer.told(f"web viewer at {served.url}")
                connect_url = served.connect_url
            relay = ViewerRelay(
                RelayStart(application_id, sink.recording_id, viewer.spawn, connect_url, blueprint, origin_s, framing)
            )
        except BaseException:
            sink.discard()
            raise
    remake = None if choose is None else (lambda framed, drawn: choose(application_id, framed, drawn))
    span_s = FLUSH_SPAN_S if wall_clock else VIRTUAL_FLUSH_SPAN_S
    return Recorder(sink, origin_s, framing, remake, live=True, relay=relay, flush_span_s=span_s)

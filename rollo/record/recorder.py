"""The Rerun recorder: one .rrd per run with its default blueprint embedded and a .rbl beside it.

Live samples (datagrams, events) are logged one by one; simulator output arrives as arrays and
goes out with ``send_columns``. The file sink writes as it goes, so a run that stops early
(Ctrl-C, an error) still leaves a readable recording once :meth:`Recorder.close` has run.
"""

from __future__ import annotations

import contextlib
import math
import os
import threading
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rollo.errors import RecordingError
from rollo.files import blueprint_path
from rollo.filter.types import FilterResult
from rollo.protocol import decode_datagram, hex_string
from rollo.record import paths
from rollo.record.filter_log import log_filter
from rollo.record.rrd_file import RrdFile
from rollo.robot import WheelSpeeds, datagram_wheel_speeds
from rollo.sim.robot import SimSamples
from rollo.square import UmbmarkSummary, format_summary

#: Length of the heading arrow on the map (m).
ARROW_LENGTH_M = 0.15
#: Simulator samples are buffered and sent in columns of at least this much time (s).
FLUSH_SPAN_S = 0.25
#: Trajectories are drawn from points this far apart in time (s).
TRAIL_STEP_S = 0.1
#: A trajectory is re-logged whole at most every this long, or 2 % of the time elapsed when
#: that is longer, so its cost stays linear-ish in the run length (s).
TRAIL_SNAPSHOT_S = 1.0
TRAIL_SNAPSHOT_FRACTION = 0.02

DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"
#: How long closing a recording waits for its viewers (s); the file does not wait on them.
STREAM_FLUSH_TIMEOUT_S = 3.0


def default_output(kind: str, now: datetime | None = None) -> Path:
    """``rollo-<kind>-YYYYmmdd-HHMMSS.rrd`` in the current directory."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    return Path(f"rollo-{kind}-{stamp}.rrd")


def display_available() -> bool:
    """True when a viewer window can be opened here."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _times(t_s: np.ndarray) -> rr.TimeColumn:
    return rr.TimeColumn(paths.TIMELINE, timestamp=np.asarray(t_s, dtype=np.float64))


def _xyz(x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    return np.column_stack([x_m, y_m, np.zeros_like(x_m)])


_FILTER_FIELDS = ("t_s", "x", "P", "z", "innovation", "nis", "accepted", "status")
_STEP_SERIES = (
    paths.COMMAND_LEFT_PCT,
    paths.COMMAND_RIGHT_PCT,
    paths.WHEEL_SPEED_LEFT,
    paths.WHEEL_SPEED_RIGHT,
    paths.TWIST_LINEAR,
    paths.TWIST_ANGULAR,
    paths.EMERGENCY,
)


class _Trail:
    """A path decimated to :data:`TRAIL_STEP_S`, re-logged whole at growing intervals."""

    def __init__(self) -> None:
        self._points: list[tuple[float, float, float]] = []
        self._start_s: float | None = None
        self._last_point_s = -math.inf
        self._last_snapshot_s = -math.inf

    def points(self) -> np.ndarray:
        return np.array(self._points)

    def extend(self, t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> list[tuple[float, np.ndarray]]:
        """Add samples; return the (time, strip) snapshots that fall due."""
        snapshots = []
        last = len(t_s) - 1
        for i, (t, x, y) in enumerate(zip(t_s.tolist(), x_m.tolist(), y_m.tolist(), strict=True)):
            if self._start_s is None:
                self._start_s = t
            if t - self._last_point_s >= TRAIL_STEP_S - 1e-9 or i == last:
                self._points.append((x, y, 0.0))
                self._last_point_s = t
            interval = max(TRAIL_SNAPSHOT_S, TRAIL_SNAPSHOT_FRACTION * (t - self._start_s))
            if t - self._last_snapshot_s >= interval - 1e-9 or i == last:
                snapshots.append((t, np.array(self._points)))
                self._last_snapshot_s = t
        return snapshots


class Recorder:
    """Writes one recording. Thread-safe: the real-time simulator logs from its own thread."""

    def __init__(
        self,
        path: Path,
        application_id: str,
        blueprint: rrb.Blueprint,
        *,
        spawn_viewer: bool = False,
        connect_url: str | None = None,
    ) -> None:
        self.path = path
        self.blueprint_path = blueprint_path(path)
        self.datagrams = 0
        self._lock = threading.Lock()
        self._buffer: list[SimSamples] = []
        self._filter_buffer: list[FilterResult] = []
        self._estimate_trail: list[np.ndarray] = []
        self._dead_reckoning_parts: list[np.ndarray] = []
        self._truth_trail = _Trail()
        self._mocap_trail = _Trail()
        self._closed = False
        try:
            self._file = RrdFile(path, (application_id, blueprint))
        except (OSError, RuntimeError) as exc:
            raise RecordingError(f"cannot write {str(path)!r}: {_reason(exc)}") from None
        self._rec = rr.RecordingStream(application_id)
        sinks: list[rr.FileSink | rr.GrpcSink] = [rr.FileSink(self._file.sink_path)]
        if spawn_viewer:
            rr.spawn(connect=False)
            sinks.append(rr.GrpcSink(DEFAULT_VIEWER_URL))
        if connect_url is not None:
            sinks.append(rr.GrpcSink(connect_url))
        self._rec.set_sinks(*sinks, default_blueprint=blueprint)
        self._rec.log(paths.WORLD, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._styled: set[str] = set()

    @contextlib.contextmanager
    def _writing(self) -> Iterator[None]:
        """The lock, and the file's health: a failed write is raised once, at the first log call
        after it (later calls go on: their data is dropped, so cleanup code can still run)."""
        with self._lock:
            self._raise_write_error()
            yield

    def _raise_write_error(self) -> None:
        error = self._file.take_error()
        if error is not None:
            raise RecordingError(f"cannot write {str(self.path)!r}: {_reason(error)}; {self._kept()}")

    def _kept(self) -> str:
        return f"the {self._file.written_bytes / 1024:.0f} KiB recorded before it are kept in {str(self.path)!r}"

    def _scalar(self, entity: str, value: float) -> None:
        """Log one scalar; step series get their style (steps, no pixel averaging) on first use."""
        if entity in _STEP_SERIES and entity not in self._styled:
            self._styled.add(entity)
            # A command holds until the next one: draw steps, and every point.
            self._rec.log(
                entity,
                rr.SeriesLines(
                    names=entity.rsplit("/", 1)[-1], interpolation_mode="StepAfter", aggregation_policy="Off"
                ),
                static=True,
            )
        self._rec.log(entity, rr.Scalars(value))

    # --- live samples ---------------------------------------------------------------------

    def datagram(self, t_s: float, datagram: bytes, *, with_wheel_speeds: bool = True) -> None:
        """One datagram sent: its row, the commanded levels and (unless the caller publishes them
        itself, as the driver does at every tick) the modelled wheel speeds."""
        decoded = decode_datagram(datagram)
        speeds = datagram_wheel_speeds(datagram)
        with self._writing():
            self.datagrams += 1
            self._rec.set_time(paths.TIMELINE, timestamp=t_s)
            self._rec.log(
                paths.DATAGRAM,
                rr.AnyValues(
                    hex=hex_string(datagram),
                    mode=decoded.mode.name.lower(),
                    left_pct=decoded.left_pct,
                    right_pct=decoded.right_pct,
                ),
            )
            self._scalar(paths.COMMAND_LEFT_PCT, decoded.left_pct)
            self._scalar(paths.COMMAND_RIGHT_PCT, decoded.right_pct)
            if with_wheel_speeds:
                self._scalar(paths.WHEEL_SPEED_LEFT, speeds.left_rad_s)
                self._scalar(paths.WHEEL_SPEED_RIGHT, speeds.right_rad_s)

    def wheel_speeds(self, t_s: float, speeds: WheelSpeeds) -> None:
        """Modelled wheel speeds published by the driver (rad/s)."""
        with self._writing():
            self._rec.set_time(paths.TIMELINE, timestamp=t_s)
            self._scalar(paths.WHEEL_SPEED_LEFT, speeds.left_rad_s)
            self._scalar(paths.WHEEL_SPEED_RIGHT, speeds.right_rad_s)

    def command(self, t_s: float, linear: float, angular: float, source: str) -> None:
        """A velocity command taken by the driver."""
        with self._writing():
            self._rec.set_time(paths.TIMELINE, timestamp=t_s)
            self._rec.log(paths.COMMAND, rr.AnyValues(linear=linear, angular=angular, source=source))
            self._scalar(paths.TWIST_LINEAR, linear)
            self._scalar(paths.TWIST_ANGULAR, angular)

    def key(self, t_s: float, key: str, speed: float, turn: float) -> None:
        """A key pressed in teleop and the speed/turn it gave."""
        with self._writing():
            self._rec.set_time(paths.TIMELINE, timestamp=t_s)
            self._rec.log(
                paths.KEY,
                rr.TextLog(f"{key} → speed {speed:+.1f}, turn {turn:+.1f}", level="INFO"),
                rr.AnyValues(key=key, speed=speed, turn=turn),
            )

    def emergency(self, t_s: float, active: bool, text: str) -> None:
        with self._writing():
            self._rec.set_time(paths.TIMELINE, timestamp=t_s)
            self._scalar(paths.EMERGENCY, 1.0 if active else 0.0)
            self._rec.log(paths.EVENTS, rr.TextLog(text, level="WARN" if active else "INFO"))

    @property
    def stream(self) -> rr.RecordingStream:
        """The recording stream, for columnar logging by offline paths (:mod:`rollo.record.filter_log`)."""
        return self._rec

    def event(self, t_s: float, text: str, level: str | None = "INFO") -> None:
        with self._writing():
            self._rec.set_time(paths.TIMELINE, timestamp=t_s)
            self._rec.log(paths.EVENTS, rr.TextLog(text, level=level))

    def summary(self, summary: UmbmarkSummary) -> None:
        """The UMBmark summary, as text and as numbers (static: it is about the whole run)."""
        with self._writing():
            self._rec.log(paths.SUMMARY, rr.TextDocument(format_summary(summary)), static=True)
            squares = summary.squares
            if squares:
                self._rec.log(
                    paths.SUMMARY_SQUARES,
                    rr.AnyValues(
                        square=[s.square for s in squares],
                        direction=[s.direction.value for s in squares],
                        error_x_m=[s.error_x_m for s in squares],
                        error_y_m=[s.error_y_m for s in squares],
                        heading_error_rad=[s.heading_error_rad for s in squares],
                    ),
                    static=True,
                )
            if summary.centroids:
                e_max = summary.e_max_syst_m
                self._rec.log(
                    paths.SUMMARY_CENTROIDS,
                    rr.AnyValues(
                        direction=[c.direction.value for c in summary.centroids],
                        x_m=[c.x_m for c in summary.centroids],
                        y_m=[c.y_m for c in summary.centroids],
                        radius_m=[c.radius_m for c in summary.centroids],
                        e_max_syst_m=math.nan if e_max is None else e_max,
                    ),
                    static=True,
                )

    def text_summary(self, text: str) -> None:
        with self._writing():
            self._rec.log(paths.SUMMARY, rr.TextDocument(text), static=True)

    # --- simulator output (columnar) ------------------------------------------------------

    def sim_samples(self, samples: SimSamples) -> None:
        """Buffer simulator output; it is sent in columns every :data:`FLUSH_SPAN_S`."""
        if not len(samples.t_s) and not len(samples.mocap_t_s):
            return
        with self._writing():
            self._buffer.append(samples)
            first = self._buffer[0]
            if len(samples.t_s) and len(first.t_s):
                span = samples.t_s[-1] - first.t_s[0]
            elif len(samples.mocap_t_s) and len(first.mocap_t_s):
                span = samples.mocap_t_s[-1] - first.mocap_t_s[0]
            else:
                span = 0.0
            if span >= FLUSH_SPAN_S:
                self._flush_locked()

    def mocap(self, t_s: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> None:
        """Mocap poses from a live stream (NatNet): the valid ones are recorded like the simulator's."""
        self.sim_samples(
            SimSamples(
                mocap_t_s=t_s,
                mocap_arrival_s=t_s,
                mocap_x_m=xyz[:, 0],
                mocap_y_m=xyz[:, 1],
                mocap_theta_rad=xyz[:, 2],
                mocap_valid=valid,
            )
        )

    def _flush_locked(self) -> None:
        if not self._buffer:
            return
        merged = SimSamples.concatenate(self._buffer)
        self._buffer = []
        if len(merged.t_s):
            t = merged.t_s
            self._rec.send_columns(
                paths.TRUTH_POSE,
                indexes=[_times(t)],
                columns=rr.Arrows3D.columns(
                    origins=_xyz(merged.x_m, merged.y_m),
                    vectors=_xyz(ARROW_LENGTH_M * np.cos(merged.theta_rad), ARROW_LENGTH_M * np.sin(merged.theta_rad)),
                ),
            )
            self._rec.send_columns(
                paths.HEADING_TRUTH, indexes=[_times(t)], columns=rr.Scalars.columns(scalars=merged.theta_rad)
            )
            self._log_trail(paths.TRUTH_TRAJECTORY, self._truth_trail, t, merged.x_m, merged.y_m)
        valid = merged.mocap_valid
        if np.any(valid):
            mt = merged.mocap_t_s[valid]
            mx, my, mth = merged.mocap_x_m[valid], merged.mocap_y_m[valid], merged.mocap_theta_rad[valid]
            self._rec.send_columns(
                paths.MOCAP_POSE, indexes=[_times(mt)], columns=rr.Points3D.columns(positions=_xyz(mx, my))
            )
            self._rec.send_columns(paths.HEADING_MOCAP, indexes=[_times(mt)], columns=rr.Scalars.columns(scalars=mth))
            self._log_trail(paths.MOCAP_TRAIL, self._mocap_trail, mt, mx, my)

    def _log_trail(self, entity: str, trail: _Trail, t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray) -> None:
        for snapshot_t, points in trail.extend(t_s, x_m, y_m):
            self._rec.set_time(paths.TIMELINE, timestamp=snapshot_t)
            self._rec.log(entity, rr.LineStrips3D([points]))

    # --- live filter ----------------------------------------------------------------------

    def filter_rows(self, rows: FilterResult) -> None:
        """Rows of the live filter, buffered and sent in columns."""
        with self._writing():
            self._filter_buffer.append(rows)
            if rows.t_s[-1] - self._filter_buffer[0].t_s[0] >= FLUSH_SPAN_S:
                self._flush_filter_locked()

    def _flush_filter_locked(self) -> None:
        if not self._filter_buffer:
            return
        parts, self._filter_buffer = self._filter_buffer, []
        chunk = FilterResult(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FILTER_FIELDS))
        log_filter(self._rec, chunk, trails=False)
        self._estimate_trail.append(chunk.x[:, :2])

    def dead_reckoning(self, t_s: np.ndarray, poses: np.ndarray) -> None:
        """Dead-reckoning poses as they come (columnar); the trail is drawn whole at the end."""
        with self._writing():
            self._rec.send_columns(
                paths.DEAD_RECKONING_POSE,
                indexes=[_times(t_s)],
                columns=rr.Points3D.columns(positions=_xyz(poses[:, 0], poses[:, 1])),
            )
            self._dead_reckoning_parts.append(poses[:, :2])

    # --- end ------------------------------------------------------------------------------

    def flush(self) -> None:
        with self._writing():
            self._flush_locked()

    def close(self) -> None:
        """Flush everything, close the stream and put the recording in place of the target; safe
        to call twice. A write error not raised yet is raised here, after what was written before
        it has been put in place."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._flush_locked()
            self._flush_filter_locked()
            if self._estimate_trail:
                trail = np.concatenate(self._estimate_trail)
                xyz = np.column_stack([trail, np.zeros(len(trail))])
                self._rec.log(paths.ESTIMATE_TRAIL, rr.LineStrips3D([xyz], colors=[(80, 200, 255)]), static=True)
            if self._dead_reckoning_parts:
                trail = np.concatenate(self._dead_reckoning_parts)
                xyz = np.column_stack([trail, np.zeros(len(trail))])
                self._rec.log(paths.DEAD_RECKONING_TRAIL, rr.LineStrips3D([xyz], colors=[(255, 120, 200)]), static=True)
            whole = self._truth_trail.points()
            if len(whole) > 1:
                self._rec.log(
                    paths.TRUTH_WHOLE_RUN, rr.LineStrips3D([whole], colors=[(128, 128, 128, 160)]), static=True
                )
        self._end_stream()
        try:
            self._file.commit()
        except OSError as exc:
            raise RecordingError(f"cannot write {str(self.path)!r}: {_reason(exc)}") from None
        with self._lock:
            self._raise_write_error()

    def discard(self) -> None:
        """Close without keeping anything (the run failed before it recorded anything): an older
        file of that name stays as it was."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._end_stream()
        self._file.discard()

    def _end_stream(self) -> None:
        # a viewer that went away must not hold the run's end: the file sink never blocks
        with contextlib.suppress(RuntimeError):
            self._rec.flush(timeout_sec=STREAM_FLUSH_TIMEOUT_S)
        self._rec.disconnect()


def _reason(exc: BaseException) -> str:
    return (exc.strerror if isinstance(exc, OSError) and exc.strerror else None) or str(exc)

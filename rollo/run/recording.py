"""A run's recording: the run's objects (datagrams, simulator samples, filter rows, the UMBmark
summary) turned into the arrays that :mod:`rollo.record` logs, buffered where columns pay off.

The blueprint comes from the command (:data:`BlueprintFor`): the library does not choose
layouts.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from rollo.filter.types import FilterResult
from rollo.protocol import decode_datagram, hex_string
from rollo.record import paths
from rollo.record.filter_log import log_filter
from rollo.record.live_log import (
    ScalarLog,
    log_command,
    log_datagram,
    log_emergency,
    log_event,
    log_key,
    log_wheel_speeds,
)
from rollo.record.pose_log import Trail, log_dead_reckoning, log_mocap, log_truth, log_whole_trails
from rollo.record.sink import RecordingSink
from rollo.record.style import CCW, CW, Styles
from rollo.record.summary_log import log_summary_table, log_summary_text, log_umbmark_plot
from rollo.robot import WheelSpeeds, datagram_wheel_speeds
from rollo.sim.robot import SimSamples
from rollo.square import Direction, UmbmarkSummary, summary_markdown

#: The map's framing: centre x (m), centre y (m), extent (m) that the top-down camera shows.
Framing = tuple[float, float, float]
#: A recording's layout, chosen by the command: from the application id and, where the run knows
#: it, the map's framing; None: no blueprint.
BlueprintFor = Callable[[str, Framing | None], rrb.Blueprint | None]
#: Room kept around the data on the map, as a fraction of its size on each side.
FRAMING_MARGIN = 0.15
#: The smallest extent framed (m): a robot standing still still shows its surroundings.
FRAMING_LEAST_M = 0.5


def framing_of(*xy: np.ndarray) -> Framing | None:
    """The framing that shows every point given ((n, 2+) arrays, x and y first), with a margin;
    None without a finite point."""
    points = [np.asarray(p, dtype=np.float64)[:, :2] for p in xy if len(p)]
    if not points:
        return None
    allxy = np.concatenate(points)
    allxy = allxy[np.all(np.isfinite(allxy), axis=1)]
    if not len(allxy):
        return None
    low, high = allxy.min(axis=0), allxy.max(axis=0)
    centre = (low + high) / 2.0
    extent = max(float(np.max(high - low)) * (1.0 + 2.0 * FRAMING_MARGIN), FRAMING_LEAST_M)
    return float(centre[0]), float(centre[1]), extent


#: Simulator samples are buffered and sent in columns of at least this much time (s).
FLUSH_SPAN_S = 0.25

_FILTER_FIELDS = ("t_s", "x", "P", "z", "innovation", "nis", "accepted", "status")


@dataclass(frozen=True, slots=True)
class ViewerOptions:
    """The recording's blueprint and where else it is shown."""

    spawn: bool = False
    connect_url: str | None = None
    blueprint: BlueprintFor | None = None


class Recorder:
    """One run's recording. Thread-safe: the real-time simulator logs from its own thread."""

    def __init__(self, sink: RecordingSink) -> None:
        self.sink = sink
        self.path = sink.path
        self.blueprint_path = self.sink.blueprint_path
        self.datagrams = 0
        self.styles = Styles()
        self._scalars = ScalarLog(self.styles)
        self._buffer: list[SimSamples] = []
        self._filter_buffer: list[FilterResult] = []
        self._estimate_trail: list[np.ndarray] = []
        self._dead_reckoning_parts: list[np.ndarray] = []
        self._truth_trail = Trail()
        self._mocap_trail = Trail()

    @property
    def stream(self) -> rr.RecordingStream:
        """The recording stream, for columnar logging by offline runs (one thread)."""
        return self.sink.stream

    # --- live samples ---------------------------------------------------------------------

    def datagram(self, t_s: float, datagram: bytes, *, with_wheel_speeds: bool = True) -> None:
        """One datagram sent: its row, the commanded levels and (unless the caller publishes them
        itself, as the driver does at every tick) the modelled wheel speeds."""
        decoded = decode_datagram(datagram)
        speeds = datagram_wheel_speeds(datagram)
        with self.sink.writing() as rec:
            self.datagrams += 1
            mode = decoded.mode.name.lower()
            log_datagram(rec, self._scalars, t_s, hex_string(datagram), mode, decoded.left_pct, decoded.right_pct)
            if with_wheel_speeds:
                log_wheel_speeds(rec, self._scalars, t_s, speeds.left_rad_s, speeds.right_rad_s)

    def wheel_speeds(self, t_s: float, speeds: WheelSpeeds) -> None:
        """Modelled wheel speeds published by the driver (rad/s)."""
        with self.sink.writing() as rec:
            log_wheel_speeds(rec, self._scalars, t_s, speeds.left_rad_s, speeds.right_rad_s)

    def command(self, t_s: float, linear: float, angular: float, source: str) -> None:
        """A velocity command taken by the driver."""
        with self.sink.writing() as rec:
            log_command(rec, self._scalars, t_s, linear, angular, source)

    def key(self, t_s: float, key: str, speed: float, turn: float) -> None:
        """A key pressed in teleop and the speed/turn it gave."""
        with self.sink.writing() as rec:
            log_key(rec, t_s, key, speed, turn)

    def emergency(self, t_s: float, active: bool, text: str) -> None:
        with self.sink.writing() as rec:
            log_emergency(rec, self._scalars, t_s, active, text)

    def event(self, t_s: float, text: str, level: str | None = "INFO") -> None:
        with self.sink.writing() as rec:
            log_event(rec, t_s, text, level)

    def summary(self, summary: UmbmarkSummary) -> None:
        """The UMBmark summary, as text and as numbers (static: it is about the whole run)."""
        with self.sink.writing() as rec:
            log_summary_text(rec, summary_markdown(summary), markdown=True)
            squares = summary.squares
            if squares:
                side = {Direction.CW: CW.color, Direction.CCW: CCW.color}
                centroids = summary.centroids
                e_max = summary.e_max_syst_m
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

    def text_summary(self, text: str) -> None:
        with self.sink.writing() as rec:
            log_summary_text(rec, text)

    # --- simulator output (columnar) ------------------------------------------------------

    def sim_samples(self, samples: SimSamples) -> None:
        """Buffer simulator output; it is sent in columns every :data:`FLUSH_SPAN_S`."""
        if not len(samples.t_s) and not len(samples.mocap_t_s):
            return
        with self.sink.writing() as rec:
            self._buffer.append(samples)
            first = self._buffer[0]
            if len(samples.t_s) and len(first.t_s):
                span = samples.t_s[-1] - first.t_s[0]
            elif len(samples.mocap_t_s) and len(first.mocap_t_s):
                span = samples.mocap_t_s[-1] - first.mocap_t_s[0]
            else:
                span = 0.0
            if span >= FLUSH_SPAN_S:
                self._flush_samples(rec)

    def mocap(self, t_s: np.ndarray, pose: np.ndarray, valid: np.ndarray) -> None:
        """Mocap poses from a live stream (NatNet): the valid ones are recorded like the simulator's."""
        self.sim_samples(
            SimSamples(
                mocap_t_s=t_s,
                mocap_arrival_s=t_s,
                mocap_x_m=pose[:, 0],
                mocap_y_m=pose[:, 1],
                mocap_theta_rad=pose[:, 2],
                mocap_valid=valid,
            )
        )

    def _flush_samples(self, rec: rr.RecordingStream) -> None:
        if not self._buffer:
            return
        merged = SimSamples.concatenate(self._buffer)
        self._buffer = []
        if len(merged.t_s):
            log_truth(rec, self.styles, self._truth_trail, merged.t_s, merged.x_m, merged.y_m, merged.theta_rad)
        valid = merged.mocap_valid
        if np.any(valid):
            log_mocap(
                rec,
                self.styles,
                self._mocap_trail,
                merged.mocap_t_s[valid],
                merged.mocap_x_m[valid],
                merged.mocap_y_m[valid],
                merged.mocap_theta_rad[valid],
            )

    # --- live filter ----------------------------------------------------------------------

    def filter_rows(self, rows: FilterResult) -> None:
        """Rows of the live filter, buffered and sent in columns."""
        with self.sink.writing() as rec:
            self._filter_buffer.append(rows)
            if rows.t_s[-1] - self._filter_buffer[0].t_s[0] >= FLUSH_SPAN_S:
                self._flush_filter(rec)

    def _flush_filter(self, rec: rr.RecordingStream) -> None:
        if not self._filter_buffer:
            return
        parts, self._filter_buffer = self._filter_buffer, []
        chunk = FilterResult(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FILTER_FIELDS))
        log_filter(rec, chunk, styles=self.styles, trails=False)
        self._estimate_trail.append(chunk.x[:, :2])

    def dead_reckoning(self, t_s: np.ndarray, poses: np.ndarray) -> None:
        """Dead-reckoning poses as they come (columnar); the trail is drawn whole at the end."""
        with self.sink.writing() as rec:
            log_dead_reckoning(rec, self.styles, t_s, poses)
            self._dead_reckoning_parts.append(poses[:, :2])

    # --- end ------------------------------------------------------------------------------

    def flush(self) -> None:
        with self.sink.writing() as rec:
            self._flush_samples(rec)

    def _last(self, rec: rr.RecordingStream) -> None:
        self._flush_samples(rec)
        self._flush_filter(rec)
        log_whole_trails(
            rec,
            np.concatenate(self._estimate_trail) if self._estimate_trail else None,
            np.concatenate(self._dead_reckoning_parts) if self._dead_reckoning_parts else None,
            self._truth_trail.points(),
        )

    def close(self) -> None:
        """Flush everything, draw the whole-run trails and put the recording in place of the
        target; safe to call twice (see :meth:`RecordingSink.close`)."""
        self.sink.close(self._last)

    def discard(self) -> None:
        """Close without keeping anything: an older file of that name stays as it was."""
        self.sink.discard()


def open_recorder(output: Path, application_id: str, viewer: ViewerOptions, framing: Framing | None = None) -> Recorder:
    """The recording of a run, with the blueprint the command chose (framed on ``framing`` when
    the run knows where the robot will go) and the viewer options."""
    blueprint = None if viewer.blueprint is None else viewer.blueprint(application_id, framing)
    return Recorder(
        RecordingSink(output, application_id, blueprint, spawn_viewer=viewer.spawn, connect_url=viewer.connect_url)
    )

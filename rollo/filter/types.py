"""The filter's vocabulary, shared by every timing policy and by the compiled kernel.

:class:`FilterConfig` is what a run is asked for, :class:`FilterResult` what it gives (one row
per filter step), :class:`Status` what each row is, and :class:`FilterEvent` what the filter
says along the way; the ``*_event`` functions are the one place its sentences are written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from enum import IntEnum, StrEnum
from typing import Final

import numpy as np

from rollo.filter.gate import DEFAULT_GATE_PROBABILITY, chi2_quantile
from rollo.filter.model import Noise
from rollo.numerics.trajectory import Trajectory

#: Consecutive rejections after which the gate gives way (the estimate is lost, not the sensor).
DEFAULT_RESET_AFTER = 3
DEFAULT_TIMEOUT_S = 0.5
DEFAULT_OUTPUT_RATE_HZ = 10.0


class Status(IntEnum):
    """What a row of a :class:`FilterResult` is (stored as int8)."""

    UPDATE = 0  #: a measurement was used
    REJECTED = 1  #: a measurement was rejected by the gate: prediction only at its stamp
    PREDICTION = 2  #: odometry only: no measurement for longer than the timeout (or a grid row)
    RESET = 3  #: the estimate re-started at the measurement after ``reset_after`` rejections in a row


class StatusCode:
    """:class:`Status` as plain ints: what status arrays are compared with and filled with. With
    an IntEnum operand numpy looks its ``__array_ufunc__`` up through enum's Python-level
    ``EnumType.__getattr__`` (Python 3.11) and drops whatever that lookup raises (numpy gh-14801):
    a Ctrl-C whose handler ran there was lost, and calibrate's grid (thousands of comparisons) ran
    to its end (7 of 80 SIGINTs in its first 50 ms)."""

    UPDATE: Final = int(Status.UPDATE)
    REJECTED: Final = int(Status.REJECTED)
    PREDICTION: Final = int(Status.PREDICTION)
    RESET: Final = int(Status.RESET)


class QMode(StrEnum):
    """How the process noise Q is scaled."""

    STEP = "step"  #: per odometry step (the original)
    TIME = "time"  #: per second


#: The Q mode of a filter nothing else chose for (the original's).
DEFAULT_Q_MODE = QMode.STEP


class Timing(StrEnum):
    """When the filter updates."""

    #: every measurement at its own stamp, the original's bugs fixed (rollo's: :mod:`rollo.filter.ordered`)
    ORDERED = "ordered"
    #: the original's (2016) loop: updates at wheel-speed ticks, interpolated measurements (:mod:`rollo.filter.seed`)
    SEED = "seed"


class Init(StrEnum):
    """Where the filter starts."""

    LOGGED = "logged"  #: at the logged estimate's first row (2016 EKF runs)
    FIRST = "first"  #: at the first measurement, P0 = I (the original)


@dataclass(frozen=True, slots=True)
class FilterResult:
    """One row per filter step: the estimate (a trajectory with its covariances) and, per row,
    the measurement it met; ``z`` and ``innovation`` columns are x (m), y (m), θ (rad)."""

    estimate: Trajectory  # with covariance
    z: np.ndarray  # (n, 3) the measurement used (interpolated by the seed policy); NaN without one
    innovation: np.ndarray  # (n, 3)
    nis: np.ndarray  # (n,)
    accepted: np.ndarray  # (n,) bool: the measurement went into the estimate (UPDATE or RESET)
    status: np.ndarray  # (n,) int8, a Status per row

    def __post_init__(self) -> None:
        if self.estimate.covariance is None:
            raise ValueError("a filter's estimate has its covariances")

    def __len__(self) -> int:
        return len(self.estimate)

    @staticmethod
    def concatenate(parts: Sequence[FilterResult]) -> FilterResult:
        return FilterResult(
            Trajectory.concatenate([p.estimate for p in parts]),
            *(np.concatenate([getattr(p, name) for p in parts]) for name in _ROW_FIELDS),
        )

    @property
    def t_s(self) -> np.ndarray:
        """The rows' stamps (s), the estimate's."""
        return self.estimate.t_s

    @property
    def x(self) -> np.ndarray:
        """(n, 3) the state at each row: x (m), y (m), θ (rad)."""
        return self.estimate.pose

    @property
    def P(self) -> np.ndarray:  # noqa: N802 - the filter's own name
        """(n, 3, 3) the state's covariance at each row."""
        return self.estimate.covariances

    def select(self, rows: np.ndarray | slice) -> FilterResult:
        """The rows at ``rows`` (a mask, indices or a slice)."""
        return FilterResult(self.estimate.select(rows), *(getattr(self, name)[rows] for name in _ROW_FIELDS))

    def shifted(self, offset_s: float) -> FilterResult:
        """The same rows, ``offset_s`` later (on a recording's timeline)."""
        return replace(self, estimate=self.estimate.shifted(offset_s))

    @property
    def measured(self) -> np.ndarray:
        """Rows at a measurement (used or rejected), not prediction rows."""
        measured: np.ndarray = self.status != StatusCode.PREDICTION
        return measured

    @property
    def rejected(self) -> np.ndarray:
        """Rows whose measurement the gate rejected."""
        rejected: np.ndarray = self.status == StatusCode.REJECTED
        return rejected

    @property
    def restarted(self) -> np.ndarray:
        """Rows where the estimate re-started at the measurement (after rejections in a row)."""
        restarted: np.ndarray = self.status == StatusCode.RESET
        return restarted


_ROW_FIELDS = ("z", "innovation", "nis", "accepted", "status")


@dataclass(frozen=True, slots=True)
class FilterConfig:
    noise: Noise = field(default_factory=Noise)
    q_mode: QMode = DEFAULT_Q_MODE
    gate_probability: float | None = DEFAULT_GATE_PROBABILITY  # None: no gate
    timeout_s: float = DEFAULT_TIMEOUT_S
    output_rate_hz: float = DEFAULT_OUTPUT_RATE_HZ  # prediction rows during an outage
    q_drive: float = 0.0  # m per √m driven: x and y variance q_drive²·|ΔS| per step
    q_turn: float = 0.0  # rad per √rad turned: θ variance q_turn²·|Δθ| per step
    grid_s: float | None = None  # offline (batch) only: prediction rows on this grid between measurements too
    wrap: bool = True
    joseph: bool = True
    initial_variance: tuple[float, float, float] = (1.0, 1.0, 1.0)  # P0 (the original: I)
    reset_after: int = DEFAULT_RESET_AFTER  # re-start at the measurement after this many rejections in a row; 0: never

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "q_mode", QMode(self.q_mode))
        except ValueError:
            raise ValueError(f"q mode must be 'step' or 'time', got {self.q_mode!r}") from None
        if self.timeout_s <= 0 or self.output_rate_hz <= 0 or (self.grid_s is not None and self.grid_s <= 0):
            raise ValueError("timeout, output rate and grid must be positive")

    @property
    def gate(self) -> float:
        """NIS threshold (inf without a gate)."""
        return np.inf if self.gate_probability is None else chi2_quantile(self.gate_probability, 3)


@dataclass(frozen=True, slots=True)
class FilterEvent:
    t_s: float
    text: str
    kind: str = ""  # TIMEOUT, BACK, or another's (said as it is)
    gap_s: float = math.nan  # BACK: the gap the measurements came back after (s)


TIMEOUT, BACK = "timeout", "back"


def timeout_event(t_s: float, timeout_s: float) -> FilterEvent:
    return FilterEvent(t_s, f"no measurement for {timeout_s:g} s: predicting on odometry alone", TIMEOUT)


def back_event(t_s: float, gap_s: float) -> FilterEvent:
    return FilterEvent(t_s, f"measurements back after {gap_s:.2f} s", BACK, gap_s)


def outage_spans(events: Sequence[FilterEvent]) -> list[FilterEvent]:
    """The events with each outage one event, at its start: a timeout and the return that ends
    it become "outage of 11.00 s: …" (a run with an outage every 30 s has one line each, not
    two); a timeout that nothing ended stays as it is."""
    merged: list[FilterEvent] = []
    open_at: int | None = None  # the index in ``merged`` of the outage not yet ended
    for event in sorted(events, key=lambda e: e.t_s):
        if event.kind == BACK and open_at is not None:
            began = merged[open_at]
            merged[open_at] = FilterEvent(
                began.t_s,
                f"outage of {event.gap_s:.2f} s without measurements: predicted on odometry alone",
                TIMEOUT,
            )
            open_at = None
            continue
        if event.kind == TIMEOUT:
            open_at = len(merged)
        merged.append(event)
    return merged


def rejected_event(t_s: float, nis: float, gate: float) -> FilterEvent:
    return FilterEvent(t_s, f"measurement rejected: NIS {nis:.1f} > {gate:.2f}")


def reset_event(t_s: float, reset_after: int) -> FilterEvent:
    return FilterEvent(t_s, f"estimate re-started at the measurement after {reset_after} rejections")


def duplicates_event(t_s: float, count: int) -> FilterEvent:
    return FilterEvent(t_s, f"{count} duplicate measurements dropped")


def too_late_event(t_s: float) -> FilterEvent:
    return FilterEvent(t_s, "measurement too late for the history: dropped")


def empty_result() -> FilterResult:
    """A run with no rows."""
    empty = np.zeros(0)
    estimate = Trajectory(empty, np.zeros((0, 3)), np.zeros((0, 3, 3)))
    return FilterResult(estimate, np.zeros((0, 3)), np.zeros((0, 3)), empty, empty.astype(bool), empty.astype(np.int8))


def accepted_of(status: np.ndarray) -> np.ndarray:
    """Which rows used their measurement."""
    accepted: np.ndarray = (status == StatusCode.UPDATE) | (status == StatusCode.RESET)
    return accepted

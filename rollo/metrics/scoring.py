"""The one score of an estimate against its truth, for every command that prints one (pure).

The absolute pose error (evo's, :func:`rollo.metrics.pose_errors.ape`) over every row of the
estimate that meets the truth, and over the rows inside the mocap's outages when there are any.
``rollo replay`` scores the rows as it filters them, ``rollo eval`` the rows it reads back from
the recording: the same function, so the two print the same figures for the same run.

An outage is what the filter's availability says (:class:`rollo.numerics.availability.Availability`,
the series a recording holds as ``plots/markers/mocap_available``): from its timeout after the
last measurement until the next one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rollo.metrics.association import Alignment, MetricsError, align, associate
from rollo.metrics.consistency import nees
from rollo.metrics.pose_errors import PoseErrors, Stats, ape
from rollo.numerics.timeseries import last_per_stamp
from rollo.numerics.trajectory import Trajectory

#: The truth is not interpolated across a gap longer than this (s), nor than twice its usual
#: period (:func:`truth_max_gap_s`): a slow truth (a 1.4 Hz AMCL pose) is scored between its
#: samples, a dropout in it is not bridged.
DEFAULT_MAX_GAP_S = 0.5
#: A gap this many times the truth's median period is a dropout, not its rate.
GAP_PERIODS = 2.0


def truth_max_gap_s(truth: Trajectory, given_s: float | None = None) -> float:
    """The longest gap (s) the truth is interpolated across: ``given_s`` when given, else 0.5 s,
    or twice its median period when it is slower than 4 Hz."""
    if given_s is not None:
        return given_s
    if len(truth) < 2:
        return DEFAULT_MAX_GAP_S
    return max(DEFAULT_MAX_GAP_S, GAP_PERIODS * float(np.median(np.diff(truth.t_s))))


def truth_is_fused(source: str = "mocap") -> str:
    """The sentence said when the truth is the stream the filter fused (MRCLAM's Vicon without
    noise or outages, a bag whose truth topic is its pose topic); ``source`` names the stream."""
    return f"the truth is the fused {source}: this measures the filter's lag, not its accuracy"


TRUTH_IS_FUSED = truth_is_fused()


def inside_outages(t_s: np.ndarray, steps_t_s: np.ndarray, steps_value: np.ndarray) -> np.ndarray:
    """Which stamps fall inside an outage: where the availability step in effect (the last one
    at or before the stamp) is 0. Stamps before the first step are not inside one."""
    t = np.asarray(t_s, dtype=np.float64)
    if not len(steps_t_s):
        return np.zeros(len(t), dtype=bool)
    at = np.searchsorted(np.asarray(steps_t_s, dtype=np.float64), t, side="right") - 1
    value = np.asarray(steps_value, dtype=np.float64)[np.clip(at, 0, None)]
    inside: np.ndarray = (at >= 0) & (value == 0.0)
    return inside


@dataclass(frozen=True, slots=True)
class Score:
    """An estimate's APE against its truth; ``outage`` marks the scored rows inside outages."""

    name: str
    ape: PoseErrors
    outage: np.ndarray  # (n,) bool, per scored row
    rows: int  # of the estimate, scored or not
    aligned: Trajectory  # the estimate as scored (associated, moved by the alignment)
    reference: Trajectory  # the truth at its stamps

    @property
    def scored(self) -> int:
        return len(self.ape.t_s)

    @property
    def translation(self) -> Stats:
        return self.ape.translation

    @property
    def in_outage(self) -> Stats | None:
        """The position errors inside outages (None: the run had none)."""
        return Stats.of(self.ape.translation_m[self.outage]) if self.outage.any() else None

    def describe(self) -> str:
        """One line: RMSE, mean and max of the position error (mm) and the heading's RMSE, over
        all rows and inside outages, and how many rows each is over."""
        t = self.translation
        line = (
            f"{self.name}: APE RMSE {t.rmse * 1e3:.1f} mm, mean {t.mean * 1e3:.1f} mm, max {t.max * 1e3:.1f} mm,"
            f" heading RMSE {math.degrees(self.ape.rotation.rmse):.2f}° over {self.scored}/{self.rows} rows"
        )
        outage = self.in_outage
        if outage is not None:
            line += (
                f"; inside outages RMSE {outage.rmse * 1e3:.1f} mm, mean {outage.mean * 1e3:.1f} mm,"
                f" max {outage.max * 1e3:.1f} mm over {outage.n} rows"
            )
        return line


def _one_per_recorded_stamp(estimate: Trajectory) -> Trajectory:
    """The estimate ordered, one row per stamp in whole nanoseconds (the last row of a stamp), as
    its recording holds it: replay, which gives stamps as they are recorded
    (:meth:`rollo.record.timeline.Timelines.recorded_s`), scores what eval reads back."""
    return estimate.select(last_per_stamp(np.rint(estimate.t_s * 1e9)))


def score(
    name: str,
    estimate: Trajectory,
    truth: Trajectory,
    *,
    availability: tuple[np.ndarray, np.ndarray] | None = None,
    max_gap_s: float | None = None,
    offset_s: float = 0.0,
    alignment: Alignment = Alignment.NONE,
) -> Score:
    """The APE of ``estimate`` against ``truth``: its rows ordered one per stamp (the last of a
    stamp, in whole nanoseconds, as a recording read back has them), associated with the truth interpolated
    there (not across gaps longer than ``max_gap_s``, by default :func:`truth_max_gap_s`;
    ``offset_s`` added to the estimate's stamps), moved by ``alignment``. ``availability``
    (stamps, 1/0 steps) marks the outages."""
    ordered = _one_per_recorded_stamp(estimate)
    _, est, ref = associate(ordered, truth, truth_max_gap_s(truth, max_gap_s), offset_s)
    moved, _, _ = align(est, ref, alignment)
    outage = np.zeros(len(est), dtype=bool) if availability is None else inside_outages(est.t_s, *availability)
    return Score(name, ape(moved, ref), outage, len(ordered), moved, ref)


def nees_of(scored: Score) -> np.ndarray:
    """The NEES of an unaligned score's rows (:func:`score` with ``alignment`` none): what
    :func:`nees_against` gives for the same estimate and truth, the rows associated once."""
    estimate = scored.aligned
    if estimate.covariance is None:
        raise MetricsError(f"{scored.name}: the estimate has no covariances")
    return nees(estimate.pose, estimate.covariances, scored.reference.pose)


def nees_against(
    estimate: Trajectory, truth: Trajectory, *, max_gap_s: float | None = None, offset_s: float = 0.0
) -> tuple[Trajectory, Trajectory, np.ndarray]:
    """The NEES of an estimate with its covariances against the truth interpolated at its rows
    (not aligned: an alignment would move the errors the covariance describes): the estimate
    and the truth associated, and the NEES of each of those rows."""
    ordered = _one_per_recorded_stamp(estimate)
    _, est, ref = associate(ordered, truth, truth_max_gap_s(truth, max_gap_s), offset_s)
    return est, ref, nees(est.pose, est.covariances, ref.pose)


__all__ = [
    "DEFAULT_MAX_GAP_S",
    "TRUTH_IS_FUSED",
    "Score",
    "inside_outages",
    "nees_against",
    "nees_of",
    "score",
    "truth_is_fused",
    "truth_max_gap_s",
]

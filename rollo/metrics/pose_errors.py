"""Absolute and relative pose errors of an associated pair of trajectories (pure, arrays).

The definitions are evo's (and the TUM RGB-D benchmark's) in the plane: APE is the error of each
pose, E = Q⁻¹P; RPE is the error of each relative motion, E = (Qᵢ⁻¹Qⱼ)⁻¹(Pᵢ⁻¹Pⱼ), over pairs
(i, j) that are ``delta`` apart, consecutive pairs as evo makes them: path length (metres), rows
(evo's frames), heading turned (degrees or radians, the angle accumulated along the path) or time
(seconds, rollo's own). Translation errors are |E|'s translation (m), rotation errors |E|'s angle
(rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rollo.metrics.association import Alignment, MetricsError, align, associate
from rollo.numerics.angles import wrap_angle
from rollo.numerics.trajectory import Trajectory

#: RPE pair distances: metres of path, seconds, rows (evo's frames), degrees or radians turned
DELTA_UNITS = ("m", "s", "f", "deg", "rad")
_UNIT_WORDS = {"m": "m", "s": "s", "f": "rows", "deg": "°", "rad": "rad"}


@dataclass(frozen=True, slots=True)
class RpeDelta:
    """How far apart an RPE's pairs are: ``delta`` in ``unit`` (one of :data:`DELTA_UNITS`)."""

    delta: float
    unit: str = "m"

    def __post_init__(self) -> None:
        if self.unit not in DELTA_UNITS:
            raise MetricsError(f"the RPE's unit is one of {', '.join(DELTA_UNITS)}, not {self.unit!r}")
        if not (self.delta > 0 and np.isfinite(self.delta)):
            raise MetricsError(f"the RPE needs a positive delta, not {self.delta:g} {self.unit}")
        if self.unit == "f" and self.delta != int(self.delta):
            raise MetricsError(f"an RPE delta in rows (f) is a whole number, not {self.delta:g}")
        if self.unit in ("deg", "rad") and self.delta > (180.0 if self.unit == "deg" else np.pi):
            raise MetricsError(f"an RPE delta angle is at most 180° (π rad), not {self.delta:g} {self.unit}")

    @property
    def label(self) -> str:
        """``RPE 1 m``, ``RPE 10 rows``, ``RPE 90°``: the table's and the plots' name."""
        word = _UNIT_WORDS[self.unit]
        return f"RPE {self.delta:g}{'' if word == '°' else ' '}{word}"

    @property
    def key(self) -> str:
        """``rpe_1m``, ``rpe_10f``, ``rpe_90deg``: the JSON/CSV metric name."""
        return f"rpe_{self.delta:g}{self.unit}"


#: eval's RPEs unless told: per metre of path and per second
DEFAULT_RPE: tuple[RpeDelta, ...] = (RpeDelta(1.0, "m"), RpeDelta(1.0, "s"))


@dataclass(frozen=True, slots=True)
class Stats:
    """evo's statistics of an error array."""

    rmse: float
    mean: float
    median: float
    std: float
    min: float
    max: float
    sse: float
    n: int

    @staticmethod
    def of(values: np.ndarray) -> Stats:
        v = np.asarray(values, dtype=np.float64)
        if not len(v):
            nan = float("nan")
            return Stats(nan, nan, nan, nan, nan, nan, nan, 0)
        return Stats(
            float(np.sqrt(np.mean(v * v))),
            float(np.mean(v)),
            float(np.median(v)),
            float(np.std(v)),
            float(np.min(v)),
            float(np.max(v)),
            float(np.sum(v * v)),
            len(v),
        )

    def as_dict(self) -> dict[str, float | int]:
        return {f: getattr(self, f) for f in self.__dataclass_fields__}


@dataclass(frozen=True, slots=True)
class PoseErrors:
    """Per-pose (or per-pair) translation (m) and rotation (rad) errors, at ``t_s``."""

    t_s: np.ndarray
    translation_m: np.ndarray
    rotation_rad: np.ndarray

    @property
    def translation(self) -> Stats:
        return Stats.of(self.translation_m)

    @property
    def rotation(self) -> Stats:
        return Stats.of(self.rotation_rad)


def ape(estimate: Trajectory, reference: Trajectory) -> PoseErrors:
    """Absolute pose errors of associated trajectories (same stamps, already aligned)."""
    _same_length(estimate, reference)
    translation = np.hypot(*(estimate.xy - reference.xy).T)
    return PoseErrors(estimate.t_s, translation, np.abs(wrap_angle(estimate.theta - reference.theta)))


def _same_length(estimate: Trajectory, reference: Trajectory) -> None:
    if len(estimate) != len(reference):
        raise MetricsError("associate the trajectories first: they differ in length")


def _consecutive(ids: list[int] | np.ndarray) -> np.ndarray:
    """The (k, 2) pairs of consecutive pair ends: (ids[0], ids[1]), (ids[1], ids[2]), …"""
    ends = np.asarray(ids, dtype=np.int64)
    return np.column_stack([ends[:-1], ends[1:]]) if len(ends) > 1 else np.zeros((0, 2), np.int64)


def _pairs_by_sum(steps: np.ndarray, delta: float) -> np.ndarray:
    """evo's consecutive pairs by an amount summed along the trajectory (path, angle turned): a
    new pair end whenever the sum of ``steps`` since the last one reaches ``delta``."""
    ids = [0]
    summed = 0.0
    for i, step in enumerate(steps.tolist(), start=1):  # sequential by definition (the sum restarts)
        summed += step
        if summed >= delta:
            ids.append(i)
            summed = 0.0
    return _consecutive(ids)


def pairs_by_path(trajectory: Trajectory, delta_m: float) -> np.ndarray:
    """evo's consecutive pairs by path length: a new pair end whenever ≥ ``delta_m`` was travelled."""
    return _pairs_by_sum(np.hypot(*np.diff(trajectory.xy, axis=0).T), delta_m)


def pairs_by_time(trajectory: Trajectory, delta_s: float) -> np.ndarray:
    """Consecutive pairs by time: a new pair end at the first stamp ≥ ``delta_s`` after the last."""
    t = trajectory.t_s
    ids = [0]
    while True:
        # at least the next stamp: a delta below the slack (1e-300) would find the same one forever
        nxt = max(int(np.searchsorted(t, t[ids[-1]] + delta_s - 1e-12, side="left")), ids[-1] + 1)
        if nxt >= len(t):
            break
        ids.append(nxt)
    return _consecutive(ids)


def pairs_by_rows(count: int, delta: int) -> np.ndarray:
    """evo's consecutive pairs by index: rows 0, delta, 2·delta, …"""
    return _consecutive(np.arange(0, count, delta, dtype=np.int64))


def pairs_by_angle(trajectory: Trajectory, delta_rad: float) -> np.ndarray:
    """evo's consecutive pairs by angle: a new pair end whenever the heading turned (summed
    |Δθ| along the path) reaches ``delta_rad``."""
    return _pairs_by_sum(np.abs(wrap_angle(np.diff(trajectory.theta))), delta_rad)


def pairs(trajectory: Trajectory, delta: RpeDelta) -> np.ndarray:
    """The (k, 2) row pairs of an RPE ``delta`` apart on ``trajectory``."""
    if delta.unit == "m":
        return pairs_by_path(trajectory, delta.delta)
    if delta.unit == "s":
        return pairs_by_time(trajectory, delta.delta)
    if delta.unit == "f":
        return pairs_by_rows(len(trajectory), int(delta.delta))
    return pairs_by_angle(trajectory, delta.delta if delta.unit == "rad" else np.radians(delta.delta))


def _relative(poses_xy: np.ndarray, theta: np.ndarray, i: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pᵢ⁻¹Pⱼ for each pair: translation in frame i, angle."""
    d = poses_xy[j] - poses_xy[i]
    c, s = np.cos(theta[i]), np.sin(theta[i])
    local = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])
    return local, theta[j] - theta[i]


def rpe(
    estimate: Trajectory, reference: Trajectory, delta: float, unit: str = "m", *, pairs_from_reference: bool = False
) -> PoseErrors:
    """Relative pose errors over pairs ``delta`` apart in ``unit`` (:class:`RpeDelta`). The pairs
    are cut on the estimate (evo's default) or on the reference. Each error is stamped with the
    pair's end."""
    _same_length(estimate, reference)
    cut = pairs(reference if pairs_from_reference else estimate, RpeDelta(delta, unit))
    if not len(cut):
        empty = np.zeros(0)
        return PoseErrors(empty, empty, empty)
    i, j = cut[:, 0], cut[:, 1]
    q_t, q_a = _relative(reference.xy, reference.theta, i, j)
    p_t, p_a = _relative(estimate.xy, estimate.theta, i, j)
    # E = Q_rel⁻¹ P_rel: translation R(q_a)ᵀ(p_t − q_t), angle p_a − q_a; a rotation keeps the norm
    return PoseErrors(estimate.t_s[j], np.hypot(*(p_t - q_t).T), np.abs(wrap_angle(p_a - q_a)))


def best_time_offset(
    estimate: Trajectory,
    reference: Trajectory,
    max_offset_s: float,
    alignment: Alignment = Alignment.NONE,
    max_gap_s: float = 0.5,
) -> float:
    """The offset (added to the estimate's stamps) in ±``max_offset_s`` with the smallest APE
    RMSE: a grid of 1 % of the range, then golden-section refinement to 0.1 ms."""

    def cost(offset: float) -> float:
        try:
            _, est, ref = associate(estimate, reference, max_gap_s, offset)
        except MetricsError:
            return float("inf")
        moved, _, _ = align(est, ref, alignment)
        return ape(moved, ref).translation.rmse

    grid = np.linspace(-max_offset_s, max_offset_s, 201)
    costs = [cost(float(o)) for o in grid]
    k = int(np.argmin(costs))
    low, high = float(grid[max(k - 1, 0)]), float(grid[min(k + 1, len(grid) - 1)])
    ratio = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = high - ratio * (high - low), low + ratio * (high - low)
    fa, fb = cost(a), cost(b)
    while high - low > 1e-4:
        if fa < fb:
            high, b, fb = b, a, fa
            a = high - ratio * (high - low)
            fa = cost(a)
        else:
            low, a, fa = a, b, fb
            b = low + ratio * (high - low)
            fb = cost(b)
    return 0.5 * (low + high)


__all__ = [
    "DEFAULT_RPE",
    "DELTA_UNITS",
    "PoseErrors",
    "RpeDelta",
    "Stats",
    "ape",
    "best_time_offset",
    "pairs",
    "pairs_by_angle",
    "pairs_by_path",
    "pairs_by_rows",
    "pairs_by_time",
    "rpe",
]

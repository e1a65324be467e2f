"""Following a path on a measured pose (pure: no socket, no clock): ``rollo follow``.

A path is straight legs and on-the-spot turns. A leg runs from its planned start along its
heading; at every decision the command is chosen among Rollo's discrete forward pairs as the
closed-loop square chooses it (:func:`rollo.robot.steering.choose`: the line-following law's
turn rate met on average), but on the pose the caller measures — in ``rollo follow`` the live
filter's estimate, brought to the moment of the decision — instead of the model's dead
reckoning. Legs start at the planned corners, not where the last one ended: the path is the plan,
and the cross-track error is measured against it. A turn turns towards its planned heading until
the measured heading reaches it.

A square is ``rollo square``'s: legs and 90° turns, each square's direction by the remaining
order's parity (odd left, even right), a turn-around of twice the turn between squares.
Waypoints: from the start, a turn to face each waypoint, then the leg to it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rollo.errors import PlanError
from rollo.numerics.angles import wrap_angle
from rollo.robot.kinematics import OdometryParams
from rollo.robot.square import (
    DEFAULT_SPEED,
    MAX_LEG_LENGTH_M,
    MAX_ORDER,
    Direction,
    direction_of,
    rotation_datagram,
)
from rollo.robot.steering import (
    MAX_OVERRUN,
    TICK_S,
    Leg,
    Motion,
    Pose,
    choose,
    estimate_s,
    leg_done,
    leg_hold_s,
    leg_motions,
    motion_of,
    turn_done,
    turn_hold_s,
)

#: A waypoint this close to the point before it adds no leg (m).
MIN_LEG_M = 0.005
#: A segment may take this long past its model's time before the follower gives up (s).
SEGMENT_SLACK_S = 5.0


@dataclass(frozen=True, slots=True)
class Segment:
    """One piece of a path: a leg (``leg``), or a turn to ``heading_rad`` (``leg`` None)."""

    label: str
    heading_rad: float  # unwrapped: the leg's heading, or where the turn ends
    leg: Leg | None = None
    direction: Direction | None = None  # a square's side; None for waypoints


def square_path(
    start: Pose, leg_m: float, order: int = 1, turn_rad: float = math.pi / 2.0, *, first_square: int = 1
) -> list[Segment]:
    """``rollo square``'s closed-loop plan from ``start``: ``order`` squares of four legs of
    ``leg_m`` and four turns of ``turn_rad``, a turn-around of twice the turn between them."""
    if not 1 <= order <= MAX_ORDER:
        raise PlanError(f"order must be in 1..{MAX_ORDER}, got {order}")
    if not (math.isfinite(leg_m) and 0.0 < leg_m <= MAX_LEG_LENGTH_M):
        raise PlanError(f"leg length must be 0..{MAX_LEG_LENGTH_M:g} m, got {leg_m:g}")
    segments: list[Segment] = []
    x, y, heading = start.x_m, start.y_m, start.theta_rad
    for square in range(first_square, first_square + order):
        direction = direction_of(order - (square - first_square))
        sign = 1.0 if direction is Direction.CCW else -1.0
        for leg in range(1, 5):
            segments.append(
                Segment(f"square {square} leg {leg}", heading, Leg(Pose(x, y, heading), heading, leg_m), direction)
            )
            x, y = x + leg_m * math.cos(heading), y + leg_m * math.sin(heading)
            heading += sign * turn_rad
            segments.append(Segment(f"square {square} turn {leg}", heading, None, direction))
        if square < first_square + order - 1:
            heading += sign * 2.0 * turn_rad
            segments.append(Segment(f"square {square} turn-around", heading, None, direction))
    return segments


def waypoint_path(start: Pose, waypoints: np.ndarray) -> list[Segment]:
    """From ``start``: for each waypoint ((n, 2) x, y in m) a turn to face it (the shorter way)
    and the leg to it, from the waypoint before (the start for the first)."""
    points = np.asarray(waypoints, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or not len(points):
        raise PlanError("waypoints are rows of x, y (m)")
    if not np.all(np.isfinite(points)):
        raise PlanError("waypoints must be finite numbers")
    segments: list[Segment] = []
    x, y, heading = start.x_m, start.y_m, start.theta_rad
    for k, (wx, wy) in enumerate(points.tolist(), start=1):
        length = math.hypot(wx - x, wy - y)
        if length < MIN_LEG_M:
            continue
        if length > MAX_LEG_LENGTH_M:
            raise PlanError(
                f"waypoint {k} is {length:.1f} m from the point before: a leg is at most {MAX_LEG_LENGTH_M:g} m"
            )
        heading += float(wrap_angle(math.atan2(wy - y, wx - x) - heading))
        segments.append(Segment(f"turn to waypoint {k}", heading))
        segments.append(Segment(f"leg to waypoint {k}", heading, Leg(Pose(x, y, heading), heading, length)))
        x, y = wx, wy
    if not segments:
        raise PlanError("the waypoints are all where the robot starts: nothing to drive")
    return segments


def path_corners(start: Pose, path: Sequence[Segment]) -> np.ndarray:
    """The planned path as a polyline ((n, 2) m): the start, then each leg's end."""
    corners = [(start.x_m, start.y_m)]
    for segment in path:
        if segment.leg is not None:
            origin, length = segment.leg.origin, segment.leg.length_m
            if math.hypot(origin.x_m - corners[-1][0], origin.y_m - corners[-1][1]) > 1e-9:
                corners.append((origin.x_m, origin.y_m))
            heading = segment.heading_rad
            corners.append((origin.x_m + length * math.cos(heading), origin.y_m + length * math.sin(heading)))
    return np.array(corners)


@dataclass(frozen=True, slots=True)
class Decision:
    """What to send now, and for how long before deciding again."""

    datagram: bytes
    hold_s: float
    segment: int  # index into the path
    cross_track_m: float | None  # on a leg: the pose's distance left (+) or right (−) of it


class FollowError(PlanError):
    """The robot does not get along the path (a segment far past its model's time)."""


class Follower:
    """Decides, on each measured pose, the command that follows ``path`` (see the module)."""

    def __init__(
        self,
        path: Sequence[Segment],
        speed: tuple[int, int] = DEFAULT_SPEED,
        odometry: OdometryParams | None = None,
        tick_s: float = TICK_S,
    ) -> None:
        odometry = odometry or OdometryParams()
        self.path = list(path)
        self.tick_s = tick_s
        self.motions: list[Motion] = leg_motions(speed, odometry)
        self.turns = {d: motion_of(rotation_datagram(d), odometry) for d in Direction}
        self.index = 0
        self._carry_rad = 0.0
        self._turn: Motion | None = None  # the current turn's command, chosen at its start
        self._started_s: float | None = None
        self._limit_s = math.inf

    @property
    def done(self) -> bool:
        return self.index >= len(self.path)

    @property
    def segment(self) -> Segment | None:
        return None if self.done else self.path[self.index]

    def _next(self) -> None:
        self.index += 1
        self._carry_rad = 0.0
        self._turn = None
        self._started_s = None

    def _begin(self, segment: Segment, pose: Pose, now_s: float) -> None:
        if segment.leg is not None:
            model_s = estimate_s(segment.leg.length_m, self.motions[0].v_m_s)
        else:
            remaining = segment.heading_rad - pose.theta_rad
            self._turn = self.turns[Direction.CCW if remaining >= 0.0 else Direction.CW]
            model_s = estimate_s(remaining, self._turn.w_rad_s)
        self._started_s = now_s
        self._limit_s = now_s + MAX_OVERRUN * model_s + SEGMENT_SLACK_S

    def decide(self, now_s: float, pose: Pose) -> Decision | None:
        """The command for ``pose`` (heading unwrapped) at ``now_s``; None once the path is done."""
        while not self.done:
            segment = self.path[self.index]
            if self._started_s is None:
                self._begin(segment, pose, now_s)
            if now_s > self._limit_s:
                assert self._started_s is not None
                took_s = now_s - self._started_s
                raise FollowError(f"{segment.label}: not done after {took_s:.0f} s (the robot is not following)")
            if segment.leg is not None:
                speed = self.motions[0].v_m_s
                if leg_done(segment.leg, pose, speed):
                    self._next()
                    continue
                motion, self._carry_rad = choose(segment.leg, pose, self.motions, self._carry_rad, self.tick_s)
                hold_s = leg_hold_s(segment.leg, pose, motion, self.tick_s)
                return Decision(motion.datagram, hold_s, self.index, segment.leg.errors(pose)[1])
            turn = self._turn
            assert turn is not None
            remaining = segment.heading_rad - pose.theta_rad
            if turn_done(remaining, turn):
                self._next()
                continue
            return Decision(turn.datagram, turn_hold_s(remaining, turn, self.tick_s), self.index, None)
        return None


def unwrap_near(theta_rad: float, reference_rad: float) -> float:
    """``theta_rad`` moved by whole turns to within π of ``reference_rad`` (a wrapped estimate's
    heading on the follower's continuous one)."""
    return reference_rad + float(wrap_angle(theta_rad - reference_rad))


def distance_to_path(xy: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Each point's distance to the polyline ``corners`` ((n, 2) and (m, 2), m): the nearest of
    its segments."""
    points = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    if len(corners) < 2:
        alone: np.ndarray = np.hypot(*(points - corners[0]).T)
        return alone
    a, b = corners[:-1], corners[1:]
    ab = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    # (points, segments): where each point projects on each segment, clipped to it
    t = np.clip(np.einsum("pij,ij->pi", points[:, None, :] - a[None, :, :], ab) / length2, 0.0, 1.0)
    nearest = a[None, :, :] + t[..., None] * ab[None, :, :]
    distance: np.ndarray = np.min(np.hypot(*(points[:, None, :] - nearest).transpose(2, 0, 1)), axis=1)
    return distance


__all__ = [
    "Decision",
    "FollowError",
    "Follower",
    "Segment",
    "distance_to_path",
    "path_corners",
    "square_path",
    "unwrap_near",
    "waypoint_path",
]

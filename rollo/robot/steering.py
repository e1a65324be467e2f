"""Closed-loop legs and turns on the model's dead reckoning (pure: no socket, no clock).

UMBmark assumes a robot that follows its own odometry: a leg ends when the odometry says it drove
its length, a turn when the odometry says it turned its angle. Rollo has no encoders, so its
odometry is the wheel model of what was sent (:mod:`rollo.robot.model`), optionally corrected by a fit
(:class:`~rollo.robot.kinematics.OdometryParams`: speed and turn scales, curve per metre). Its wheels
take discrete levels, so a straight leg on unequal wheels is a mix of commands: at every tick the
leg picks, among the forward pairs with each wheel at the leg's level or a neighbouring one (and
a speed near the leg's), the command whose modelled motion is nearest what a line-following law
asks for (the yaw rate that brings the cross-track and heading errors to zero, and the leg's
speed). Each command is held
for a tick, or less when the leg or turn ends inside it, so legs and turns end on the model's
exact length and angle, not on the tick grid.

The fit's lag is left out on purpose: it delays the motion but does not change it, and every
command the leg sends is executed in full, so the end pose of the motion sent is the same.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rollo.numerics.angles import wrap_angle
from rollo.robot.driver import DEFAULT_RATE_HZ
from rollo.robot.kinematics import OdometryParams, arcs, body_velocity
from rollo.robot.model import datagram_wheel_speeds
from rollo.robot.protocol import SPEED_LEVELS_PCT, Mode, encode

#: The driver's tick (s): the rate at which a leg chooses its command, and a timed square on the
#: wall clock repeats its command.
TICK_S = 1.0 / DEFAULT_RATE_HZ
#: Line-following law w* = −k_θ·e_θ − k_y·v·e_y: a critically damped-ish response of about 2 s at
#: Rollo's 7 cm/s (s² + k_θ s + k_y v² with ω_n 0.5 rad/s, ζ 0.7).
HEADING_GAIN_PER_S = 0.7
CROSS_TRACK_GAIN_PER_M2 = 48.0
#: A rad/s of yaw-rate error weighs as much as this many m/s of speed error when choosing: the
#: speed only breaks near-ties, else its pull holds the leg off its line (7 mm at a weight of 1).
YAW_WEIGHT_M = 10.0
#: A leg or turn that the model cannot finish within this many times its own estimate is an error.
MAX_OVERRUN = 3.0
#: A leg or turn this close to its end (s of its motion) is done: less than the resolution of a
#: clock that counts seconds since 1970 in a float, and 0.07 mm or 0.02° of Rollo's motion.
DONE_WITHIN_S = 1e-3


@dataclass(frozen=True, slots=True)
class Pose:
    """Dead-reckoned pose in the run's own frame (m, m, rad CCW, not wrapped)."""

    x_m: float = 0.0
    y_m: float = 0.0
    theta_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class Motion:
    """A command and what the model says it does: forward speed (m/s) and turn rate (rad/s CCW)."""

    datagram: bytes
    v_m_s: float
    w_rad_s: float


def motion_of(datagram: bytes, odometry: OdometryParams) -> Motion:
    """The modelled motion of a datagram, corrected by the fit (nominal: ``OdometryParams()``)."""
    v, w = body_velocity(datagram_wheel_speeds(datagram))
    v_exec, w_exec = odometry.executed(np.array(v), np.array(w))
    return Motion(datagram, float(v_exec), float(w_exec))


def advance(pose: Pose, motion: Motion, dt_s: float) -> Pose:
    """The pose after holding ``motion`` for ``dt_s``: the exact arc (:func:`~rollo.robot.kinematics.arcs`)."""
    x, y, theta = arcs(
        pose.x_m, pose.y_m, pose.theta_rad, np.array([motion.v_m_s * dt_s]), np.array([motion.w_rad_s * dt_s])
    )
    return Pose(float(x[0]), float(y[0]), float(theta[0]))


#: A leg steers only with commands this close to its own speed (ratio): 6/6 is nearly straight
#: too, but it crawls at a seventh of 12/12.
SPEED_BAND = (0.65, 1.35)


def leg_motions(speed: tuple[int, int], odometry: OdometryParams) -> list[Motion]:
    """The motions a leg at ``speed`` chooses from: :func:`leg_candidates` inside
    :data:`SPEED_BAND` of the leg's own pair, which comes first."""
    motions = [motion_of(d, odometry) for d in leg_candidates(speed)]
    own = motions[0].v_m_s
    return [m for m in motions if SPEED_BAND[0] * own <= m.v_m_s <= SPEED_BAND[1] * own]


def leg_candidates(speed: tuple[int, int]) -> tuple[bytes, ...]:
    """Forward pairs with each wheel at its level of ``speed`` or a neighbouring level, the
    nominal pair first."""

    def around(level: int) -> list[int]:
        k = SPEED_LEVELS_PCT.index(level)
        return [SPEED_LEVELS_PCT[j] for j in (k, k - 1, k + 1) if 0 <= j < len(SPEED_LEVELS_PCT)]

    return tuple(encode(Mode.FORWARD, left, right) for left in around(speed[0]) for right in around(speed[1]))


@dataclass(frozen=True, slots=True)
class Leg:
    """A straight leg: from ``origin`` along ``heading_rad`` for ``length_m`` (dead reckoning)."""

    origin: Pose
    heading_rad: float
    length_m: float

    def errors(self, pose: Pose) -> tuple[float, float, float]:
        """(along-track m, cross-track m to the left, heading error rad) of a pose."""
        dx, dy = pose.x_m - self.origin.x_m, pose.y_m - self.origin.y_m
        cos_h, sin_h = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return cos_h * dx + sin_h * dy, -sin_h * dx + cos_h * dy, float(wrap_angle(pose.theta_rad - self.heading_rad))


def wanted_yaw_rate(leg: Leg, pose: Pose, speed_m_s: float) -> float:
    """The line-following law's turn rate (rad/s CCW) at ``pose``."""
    _, cross_m, heading_err = leg.errors(pose)
    return -HEADING_GAIN_PER_S * heading_err - CROSS_TRACK_GAIN_PER_M2 * speed_m_s * cross_m


def choose(
    leg: Leg, pose: Pose, motions: Sequence[Motion], carry_rad: float = 0.0, tick_s: float = TICK_S
) -> tuple[Motion, float]:
    """The motion that best follows the leg from ``pose`` for a tick (``motions[0]`` sets the
    leg's speed), and the turn it leaves owing. The commands' turn rates are discrete and not
    symmetric about 0 (19/12 turns less right than 12/12 turns left on a curving robot), so the
    law's rate is met on average, by error diffusion: ``carry_rad`` is what the motions chosen so
    far turned beyond what the law asked, and each tick takes the motion that leaves the least
    (without it the leg settles where the law asks for the midpoint of two rates: 7 mm off)."""
    speed = motions[0].v_m_s
    wanted = wanted_yaw_rate(leg, pose, speed)
    owed = [carry_rad + (m.w_rad_s - wanted) * tick_s for m in motions]
    costs = [(o * YAW_WEIGHT_M) ** 2 + ((m.v_m_s - speed) * tick_s) ** 2 for o, m in zip(owed, motions, strict=True)]
    best = int(np.argmin(costs))
    # bounded: a law that asks for more than any command gives must not wind the carry up
    spread = max(abs(m.w_rad_s - wanted) for m in motions) * tick_s
    return motions[best], float(np.clip(owed[best], -spread, spread))


def leg_hold_s(leg: Leg, pose: Pose, motion: Motion, tick_s: float = TICK_S) -> float:
    """How long to hold ``motion``: a tick, or until the leg's length is reached inside it."""
    along_m, _, heading_err = leg.errors(pose)
    rate = motion.v_m_s * math.cos(heading_err + 0.5 * motion.w_rad_s * tick_s)
    remaining_m = leg.length_m - along_m
    if rate <= 0.0 or remaining_m >= rate * tick_s:
        return tick_s
    return max(remaining_m, 0.0) / rate


def leg_done(leg: Leg, pose: Pose, speed_m_s: float) -> bool:
    """The leg's length is reached (within :data:`DONE_WITHIN_S` of its speed)."""
    return leg.errors(pose)[0] >= leg.length_m - abs(speed_m_s) * DONE_WITHIN_S


def turn_hold_s(remaining_rad: float, motion: Motion, tick_s: float = TICK_S) -> float:
    """How long to hold a turn with ``remaining_rad`` to go (signed like the turn)."""
    if motion.w_rad_s == 0.0 or remaining_rad / motion.w_rad_s >= tick_s:
        return tick_s
    return max(remaining_rad / motion.w_rad_s, 0.0)


def turn_done(remaining_rad: float, motion: Motion) -> bool:
    """The turn's angle is reached (within :data:`DONE_WITHIN_S` of its rate)."""
    return remaining_rad * math.copysign(1.0, motion.w_rad_s) <= abs(motion.w_rad_s) * DONE_WITHIN_S


def estimate_s(amount: float, rate: float) -> float:
    """The model's time for a leg (m at m/s) or a turn (rad at rad/s); inf if it cannot."""
    return abs(amount / rate) if rate and amount * rate > 0.0 else math.inf


__all__ = [
    "TICK_S",
    "Leg",
    "Motion",
    "Pose",
    "advance",
    "choose",
    "estimate_s",
    "leg_candidates",
    "leg_done",
    "leg_hold_s",
    "leg_motions",
    "motion_of",
    "turn_done",
    "turn_hold_s",
    "wanted_yaw_rate",
]

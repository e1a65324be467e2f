"""Simulated Rollo: datagrams in, true poses and mocap samples out (pure; no sockets, no clock).

The datagram becomes nominal wheel speeds through the wheel model (:mod:`rollo.robot.model`); the
simulated robot then moves with its own, possibly wrong, geometry (wheel radius ratio, effective
axle length) and seeded random wheel noise, integrated exactly on a fixed 1/mocap-rate grid.
Mocap samples the true pose on that grid with noise, dropouts (bursts) and latency.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from rollo.numerics.angles import wrap_angle
from rollo.numerics.trajectory import Trajectory
from rollo.robot.kinematics import AXLE_LENGTH_M, Geometry, WheelSpeeds, integrate
from rollo.robot.model import datagram_wheel_speeds

DEFAULT_MOCAP_RATE_HZ = 120.0


#: The simulator's mocap is also its integration grid: above this it only burns time.
MAX_MOCAP_RATE_HZ = 1000.0


#: The commands' simulator (``--wheel-noise``, ``--mocap-noise``, ``--mocap-heading-noise``): a
#: perfect robot with a little wheel noise and OptiTrack-like mocap noise. ``SimConfig()`` itself
#: is noise-free.
DEFAULT_WHEEL_NOISE = 0.02
DEFAULT_MOCAP_POSITION_NOISE_M = 0.0005
DEFAULT_MOCAP_HEADING_NOISE_DEG = 0.2


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Everything that makes one simulated robot and its mocap differ from the nominal model."""

    radius_ratio: float = 1.0  # E_d = r_R / r_L
    axle_length_m: float = AXLE_LENGTH_M  # effective axle length of the simulated robot
    wheel_noise: float = 0.0  # relative std of each wheel's speed, drawn every grid step
    mocap_rate_hz: float = DEFAULT_MOCAP_RATE_HZ
    mocap_position_noise_m: float = 0.0
    mocap_heading_noise_rad: float = 0.0
    mocap_dropout: float = 0.0  # long-run fraction of mocap samples lost
    mocap_dropout_mean_s: float = 0.25  # mean length of a dropout burst
    mocap_latency_s: float = 0.0  # delivery delay of each mocap sample
    mocap_outage: tuple[float, float] | None = None  # (start, length) s after the start: untracked
    #: the NatNet stand-in streams to this multicast group (Motive's default) instead of unicast
    natnet_multicast: str | None = None
    seed: int = 0
    x0_m: float = 0.0
    y0_m: float = 0.0
    theta0_rad: float = 0.0

    def __post_init__(self) -> None:
        numbers = (
            self.radius_ratio,
            self.axle_length_m,
            self.wheel_noise,
            self.mocap_rate_hz,
            self.mocap_position_noise_m,
            self.mocap_heading_noise_rad,
            self.mocap_dropout,
            self.mocap_dropout_mean_s,
            self.mocap_latency_s,
            *(self.mocap_outage or ()),
        )
        if not all(math.isfinite(value) for value in numbers):
            raise ValueError("invalid simulator setting: every number must be finite")
        checks = {
            "radius ratio (0.5..2)": 0.5 <= self.radius_ratio <= 2.0,
            "axle length (0..1 m)": 0.0 < self.axle_length_m <= 1.0,
            "wheel noise (0..1)": 0.0 <= self.wheel_noise <= 1.0,
            f"mocap rate (1..{MAX_MOCAP_RATE_HZ:g} Hz)": 1.0 <= self.mocap_rate_hz <= MAX_MOCAP_RATE_HZ,
            "mocap position noise": self.mocap_position_noise_m >= 0.0,
            "mocap heading noise": self.mocap_heading_noise_rad >= 0.0,
            "mocap dropout": 0.0 <= self.mocap_dropout < 1.0,
            "mocap dropout length": self.mocap_dropout_mean_s > 0.0,
            "mocap latency (0..10 s)": 0.0 <= self.mocap_latency_s <= 10.0,
            "mocap outage": self.mocap_outage is None or (self.mocap_outage[0] >= 0.0 and self.mocap_outage[1] > 0.0),
        }
        bad = [name for name, ok in checks.items() if not ok]
        if bad:
            raise ValueError(f"invalid simulator setting: {', '.join(bad)}")

    @property
    def geometry(self) -> Geometry:
        return Geometry.with_errors(self.radius_ratio, self.axle_length_m)


_EMPTY = np.zeros(0)


@dataclass(frozen=True, slots=True)
class SimSamples:
    """Columnar simulator output: the true poses on the grid (headings wrapped to (−π, π]) and
    the mocap's samples of them, at the mocap's own stamps, with their arrival (stamp + latency)
    and whether each was tracked."""

    truth: Trajectory = field(default_factory=Trajectory.empty)
    mocap: Trajectory = field(default_factory=Trajectory.empty)
    mocap_arrival_s: np.ndarray = field(default_factory=lambda: _EMPTY)
    mocap_valid: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @staticmethod
    def concatenate(parts: Sequence[SimSamples]) -> SimSamples:
        return SimSamples(
            Trajectory.concatenate([p.truth for p in parts]),
            Trajectory.concatenate([p.mocap for p in parts]),
            np.concatenate([p.mocap_arrival_s for p in parts]),
            np.concatenate([p.mocap_valid for p in parts]),
        )


class SimulatedRollo:
    """State of one simulated robot. Feed it datagrams with :meth:`command` and move it with
    :meth:`advance_to`; both are deterministic for a given config and call sequence."""

    def __init__(self, config: SimConfig, start_s: float) -> None:
        self.config = config
        self._geometry = config.geometry
        self._start_s = start_s
        self.step_s = 1.0 / config.mocap_rate_hz
        self.t_s = start_s
        self._x, self._y, self._theta = config.x0_m, config.y0_m, config.theta0_rad
        self.command_speeds = WheelSpeeds(0.0, 0.0)
        self.datagrams = 0
        wheel_seed, mocap_seed = np.random.SeedSequence(config.seed).spawn(2)
        self._wheel_rng = np.random.default_rng(wheel_seed)
        self._mocap_rng = np.random.default_rng(mocap_seed)
        self._next_k = 0  # index of the next grid sample to emit
        self._noise_k = -1  # grid interval the cached noise belongs to
        self._noise = np.zeros(2)
        self._in_dropout = False

    @property
    def pose(self) -> tuple[float, float, float]:
        """Current true pose (x m, y m, θ rad wrapped)."""
        return self._x, self._y, float(wrap_angle(self._theta))

    def command(self, datagram: bytes) -> WheelSpeeds:
        """Apply a datagram at the current time. Raises ``MalformedDatagramError`` on a bad one
        (the robot ignores those: the previous command stays)."""
        self.command_speeds = datagram_wheel_speeds(datagram)
        self.datagrams += 1
        return self.command_speeds

    def _grid_s(self, k: int) -> float:
        return self._start_s + k * self.step_s

    @property
    def next_sample_s(self) -> float:
        """When the next mocap sample is taken (its stamp): :meth:`advance_to` past it makes it."""
        return self._grid_s(self._next_k)

    def _interval_noise(self, first: int, last: int) -> np.ndarray:
        """Relative wheel noise (n, 2) of grid intervals first..last; one draw per interval."""
        count = last - first + 1
        noise = np.empty((count, 2))
        fresh_from = 0
        if first == self._noise_k:
            noise[0] = self._noise
            fresh_from = 1
        if count > fresh_from:
            noise[fresh_from:] = self._wheel_rng.standard_normal((count - fresh_from, 2))
        self._noise_k, self._noise = last, noise[-1].copy()
        return noise * self.config.wheel_noise

    def advance_to(self, t_s: float) -> SimSamples:
        """Move the robot to ``t_s`` with the current command; return the grid samples passed."""
        if t_s < self.t_s:
            return SimSamples()
        last_k = math.floor((t_s - self._start_s) / self.step_s + 1e-9)
        grid_k = np.arange(self._next_k, last_k + 1)
        grid_t = self._start_s + grid_k * self.step_s
        boundaries = np.concatenate([[self.t_s], grid_t])
        partial = t_s > (grid_t[-1] if len(grid_t) else self.t_s) + 1e-12
        if partial:
            boundaries = np.append(boundaries, t_s)
        dt = np.maximum(np.diff(boundaries), 0.0)
        if not len(dt):
            return SimSamples()
        # Grid interval of each sub-step: the one ending at grid sample k is interval k.
        intervals = np.append(grid_k, last_k + 1) if partial else grid_k
        noise = self._interval_noise(int(intervals[0]), int(intervals[-1]))[intervals - intervals[0]]
        left = self.command_speeds.left_rad_s * (1.0 + noise[:, 0])
        right = self.command_speeds.right_rad_s * (1.0 + noise[:, 1])
        x, y, theta = integrate(self._x, self._y, self._theta, dt, left, right, self._geometry)
        self._x, self._y, self._theta = float(x[-1]), float(y[-1]), float(theta[-1])
        self.t_s = t_s
        self._next_k = last_k + 1
        n = len(grid_t)
        truth = Trajectory(grid_t, np.column_stack([x[:n], y[:n], wrap_angle(theta[:n])]))
        return self._with_mocap(truth, theta[:n])

    def _with_mocap(self, truth: Trajectory, theta: np.ndarray) -> SimSamples:
        """The mocap's samples of ``truth`` (``theta`` its headings, not wrapped)."""
        n = len(truth)
        cfg = self.config
        noise = self._mocap_rng.standard_normal((n, 3))
        valid = self._dropout_mask(n)
        if cfg.mocap_outage is not None:
            since = truth.t_s - self._start_s
            start, length = cfg.mocap_outage
            valid &= ~((since >= start) & (since < start + length))
        mocap = np.column_stack(
            [
                truth.pose[:, 0] + cfg.mocap_position_noise_m * noise[:, 0],
                truth.pose[:, 1] + cfg.mocap_position_noise_m * noise[:, 1],
                wrap_angle(theta + cfg.mocap_heading_noise_rad * noise[:, 2]),
            ]
        )
        return SimSamples(truth, Trajectory(truth.t_s, mocap), truth.t_s + cfg.mocap_latency_s, valid)

    def _dropout_mask(self, n: int) -> np.ndarray:
        """Two-state (tracked/lost) Markov chain whose lost fraction is ``mocap_dropout``."""
        cfg = self.config
        if cfg.mocap_dropout == 0.0:
            return np.ones(n, dtype=bool)
        leave = min(1.0, self.step_s / cfg.mocap_dropout_mean_s)
        enter = min(1.0, cfg.mocap_dropout * leave / (1.0 - cfg.mocap_dropout))
        draws = self._mocap_rng.random(n)
        valid = np.empty(n, dtype=bool)
        for i in range(n):
            self._in_dropout = draws[i] >= leave if self._in_dropout else draws[i] < enter
            valid[i] = not self._in_dropout
        return valid

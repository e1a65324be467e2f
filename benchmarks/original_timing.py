"""The original package's estimate timing without ROS: the peer of ``benchmarks/publish_latency.py``.

The 2016 package's node graph, re-created on threads: the mocap node publishes the latest NatNet
pose on a 25 Hz timer (its "subsampling"); the driver publishes its wheel speeds at its 10 Hz
tick; the EKF node updates when both streams have a newer stamp than its last update, at the
older of the two newest stamps (the other stream interpolated), and publishes its estimate.
Callbacks run one at a time, as on ROS's single-threaded spinner. The estimate goes out as
rollo's datagram (rollo.publish), its ``mocap_stamp_s`` the newest measurement the update used.

What is left out makes the peer faster than the original, never slower: ROS's transport (a
serialisation and a TCP hop per topic, twice here), rospy's own scheduling.

Run: ``python -m benchmarks.original_timing --mocap 127.0.0.1:PORT --publish 127.0.0.1:PORT
--duration S``. Loopback only (it refuses any other address); every loop ends with ``--duration``.
"""

from __future__ import annotations

import argparse
import math
import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from rollo.io.clock import WallClock  # noqa: E402
from rollo.io.link import is_loopback, parse_endpoint  # noqa: E402
from rollo.mocap.client import NatNetClient, NatNetSettings  # noqa: E402
from rollo.publish import Estimate, EstimateStatus, encode  # noqa: E402

PREPROCESSOR_HZ = 25.0
DRIVER_HZ = 10.0
#: The original's Q and R (q = r = 0.1), its wheel geometry.
Q = R = 0.1**2
WHEEL_RADIUS_M = 0.0076
AXLE_M = 0.0205


class OriginalGraph:
    """The three nodes' callbacks, serialised by one lock (the spinner)."""

    def __init__(self, address: tuple[str, int], clock: WallClock) -> None:
        self.address = address
        self.socket = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.seq = 0
        self.clock = clock
        self.spinner = threading.Lock()
        self.newest_pose: tuple[float, np.ndarray] | None = None  # the mocap node's subscription
        self.published_stamp: float | None = None
        self.mocap: list[tuple[float, np.ndarray]] = []  # what the EKF node got
        self.odometry: list[tuple[float, float, float]] = []
        self.x: np.ndarray | None = None
        self.P = np.eye(3)
        self.t: float | None = None

    # the mocap node ---------------------------------------------------------------------------

    def on_natnet(self, t_s: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> None:
        with self.spinner:
            for t, pose, ok in zip(t_s.tolist(), xyz, valid.tolist(), strict=True):
                if ok:
                    self.newest_pose = (t, pose.copy())

    def preprocessor_tick(self) -> None:
        with self.spinner:
            if self.newest_pose is None or self.newest_pose[0] == self.published_stamp:
                return
            self.published_stamp = self.newest_pose[0]
            self.mocap.append(self.newest_pose)
            self._ekf()

    # the driver ---------------------------------------------------------------------------------

    def driver_tick(self) -> None:
        with self.spinner:
            self.odometry.append((self.clock.now_s(), 0.0, 0.0))  # the robot at rest
            self._ekf()

    # the EKF node -------------------------------------------------------------------------------

    def _ekf(self) -> None:
        if not self.mocap or not self.odometry:
            return
        (t_z, z), (t_u, wl, wr) = self.mocap[-1], self.odometry[-1]
        if self.x is None:
            self.x, self.t = z.copy(), t_z
            self._publish(t_z, t_z)
            return
        assert self.t is not None
        if not (t_z > self.t and t_u > self.t):
            return
        t = min(t_z, t_u)
        dt = t - self.t
        s_l, s_r = dt * wl * WHEEL_RADIUS_M, dt * wr * WHEEL_RADIUS_M
        ds, dth = (s_l + s_r) / 2.0, (s_l - s_r) / AXLE_M
        heading = self.x[2] - dth / 2.0
        self.x = self.x + np.array([ds * math.cos(heading), ds * math.sin(heading), -dth])
        F = np.eye(3)  # noqa: N806 - the filter's own names
        F[0, 2], F[1, 2] = -ds * math.sin(heading), ds * math.cos(heading)
        self.P = F @ self.P @ F.T + Q * np.eye(3)
        S = self.P + R * np.eye(3)  # noqa: N806
        K = self.P @ np.linalg.inv(S)  # noqa: N806
        self.x = self.x + K @ (z - self.x)
        self.P = (np.eye(3) - K) @ self.P
        self.t = t
        self._publish(t, t_z)

    def _publish(self, t: float, mocap_stamp_s: float) -> None:
        assert self.x is not None
        P = (self.P + self.P.T) / 2.0  # noqa: N806
        x, y, theta = self.x.tolist()
        covariance = tuple(P.ravel().tolist())
        estimate = Estimate(self.seq, t, x, y, theta, covariance, EstimateStatus.TRACKING, mocap_stamp_s)
        self.seq += 1
        self.socket.sendto(encode(estimate), self.address)


def _timer(rate_hz: float, tick: threading.Event, until: float, work: object) -> None:
    period = 1.0 / rate_hz
    next_s = time.monotonic()
    while not tick.is_set() and time.monotonic() < until:
        next_s += period
        time.sleep(max(0.0, next_s - time.monotonic()))
        work()  # type: ignore[operator]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mocap", required=True, help="the NatNet server's command port, HOST:PORT (loopback)")
    parser.add_argument("--publish", required=True, help="where the estimates go, HOST:PORT (loopback)")
    parser.add_argument("--duration", type=float, required=True)
    args = parser.parse_args()
    mocap, out = parse_endpoint(args.mocap, 1510), parse_endpoint(args.publish, 9930)
    if not (is_loopback(mocap.host) and is_loopback(out.host)):
        raise SystemExit("the peer runs on loopback only")
    clock = WallClock()
    graph = OriginalGraph((out.host, out.port), clock)
    client = NatNetClient(NatNetSettings(mocap), clock.now_s, graph.on_natnet, lambda _t, text: print(text))
    client.connect()
    client.start()
    print("original timing: connected", flush=True)
    until = time.monotonic() + args.duration
    stop = threading.Event()
    timers = [
        threading.Thread(target=_timer, args=(PREPROCESSOR_HZ, stop, until, graph.preprocessor_tick), daemon=True),
        threading.Thread(target=_timer, args=(DRIVER_HZ, stop, until, graph.driver_tick), daemon=True),
    ]
    for timer in timers:
        timer.start()
    for timer in timers:
        timer.join()
    client.close()
    graph.socket.close()


if __name__ == "__main__":
    main()

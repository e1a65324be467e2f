"""The robot end of a run and the live filter on it: the robot or the built-in simulator, the
mocap (NatNet, or the simulator's own), and where their samples go."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from rollo.filter.live import LiveLocalizer, LivePreprocessor
from rollo.filter.model import Noise
from rollo.filter.types import FilterConfig, FilterResult, QMode
from rollo.io.clock import Clock, VirtualClock, WallClock, wall_time_s
from rollo.io.link import LOOPBACK_HOST, Endpoint, UdpLink, parse_endpoint
from rollo.mocap.client import MocapError, NatNetClient, NatNetSettings
from rollo.mocap.preprocess import DEFAULT_RATE_HZ
from rollo.numerics.trajectory import Trajectory
from rollo.publish.udp import EstimatePublisher
from rollo.robot.kinematics import OdometryParams
from rollo.robot.model import (
    ROBOT_PORT,
)
from rollo.robot.protocol import STOP
from rollo.robot.safety import stop_robot
from rollo.run import Report
from rollo.run.recording import Recorder
from rollo.sim.natnet_server import NatNetServer, NatNetServerConfig
from rollo.sim.robot import SimConfig, SimSamples, SimulatedRollo
from rollo.sim.server import DatagramServer, SimHarness

#: Simulated time let pass after the final stop, so the recording shows the robot at rest (s).
SETTLE_S = 0.5


#: The built-in simulator's noise model as the filter's (what ``rollo calibrate`` fits on a
#: default ``rollo square``: Q per √s of x/y 1.0 mm and θ 0.57°, 5.73° per √rad turned, for the
#: default 2 % wheel noise; R the mocap's own noise), scaled by the simulator's wheel noise.
SIM_Q_PER_WHEEL_NOISE = (0.05, 0.05, 0.5)  # (m, m, rad) per √s, per unit of relative wheel noise
SIM_Q_TURN_PER_WHEEL_NOISE = 5.0  # rad per √rad turned, per unit of relative wheel noise
#: The least noise the filter is given for a noise-free simulator (a zero variance is singular).
SIM_LEAST_Q = (1e-4, 1e-4, 1e-3)
SIM_LEAST_R = (1e-4, 1e-4, 1e-3)


def simulator_filter(config: FilterConfig, sim: SimConfig) -> FilterConfig:
    """``config`` with the noise of the simulator it runs against: a default run on the built-in
    simulator is then consistent (its NEES and NIS inside their bands), as a calibrated one is."""
    (qx, qy, qt), (lqx, lqy, lqt) = SIM_Q_PER_WHEEL_NOISE, SIM_LEAST_Q
    q = (max(lqx, qx * sim.wheel_noise), max(lqy, qy * sim.wheel_noise), max(lqt, qt * sim.wheel_noise))
    position_m, heading_rad = sim.mocap_position_noise_m, sim.mocap_heading_noise_rad
    lrx, lry, lrt = SIM_LEAST_R
    noise = Noise(q, (max(lrx, position_m), max(lry, position_m), max(lrt, heading_rad)))
    return replace(config, noise=noise, q_mode=QMode.TIME, q_turn=SIM_Q_TURN_PER_WHEEL_NOISE * sim.wheel_noise)


@dataclass(frozen=True, slots=True)
class LiveFilterSettings:
    """The live filter of a run and its preprocessor."""

    config: FilterConfig = field(default_factory=FilterConfig)
    mocap_rate_hz: float = DEFAULT_RATE_HZ
    mocap_yaw_offset_rad: float = 0.0
    #: Where the poses come from: None = the simulator's own (served over NatNet on loopback by a
    #: wall-clock simulator), or a NatNet server (``--mocap natnet://…``).
    mocap: NatNetSettings | None = None
    odometry: OdometryParams = field(default_factory=OdometryParams)  # fitted (rollo calibrate)
    #: The user chose the noise (``--q``, ``--r``, ``--params``); else a run on the built-in
    #: simulator takes the simulator's (:func:`simulator_filter`).
    noise_given: bool = False
    #: Where each estimate goes as a datagram (``--publish udp://…``; rollo.publish), if anywhere.
    publish: Endpoint | None = None

    def on_simulator(self, sim: SimConfig) -> LiveFilterSettings:
        """The settings of a run on the built-in simulator ``sim``."""
        return self if self.noise_given else replace(self, config=simulator_filter(self.config, sim))

    def localizer(self) -> LiveLocalizer:
        return LiveLocalizer(
            self.config,
            LivePreprocessor(self.mocap_rate_hz, yaw_offset_rad=self.mocap_yaw_offset_rad),
            self.odometry,
            threading.Lock(),  # mocap arrives on the NatNet client's or the simulator's thread
        )


def rows_out(rows: FilterResult | None, recorder: Recorder, publisher: EstimatePublisher | None) -> int:
    """The live filter's new rows: out to other programs first (they act on them), then recorded.
    Returns how many."""
    if rows is None or not len(rows):
        return 0
    if publisher is not None:
        publisher.rows(rows)
    recorder.filter_rows(rows)
    return len(rows)


def localize(
    localizer: LiveLocalizer | None,
    recorder: Recorder,
    samples: SimSamples,
    publisher: EstimatePublisher | None = None,
) -> None:
    """Feed simulator mocap to the live filter and record (and publish) the rows it produces."""
    if localizer is None or not len(samples.mocap):
        return
    localize_samples(
        localizer, recorder, samples.mocap.t_s, samples.mocap.pose, samples.mocap_valid, publisher=publisher
    )


#: The live filter wrote no estimate for this long while the run goes on: an event says so (s).
ESTIMATE_STALL_S = 1.0


class EstimateWatch:
    """Tells (once, as a WARN event) when the live filter stops writing estimates for whatever
    reason, and when it writes again."""

    def __init__(self, recorder: Recorder, report: Report, stall_s: float = ESTIMATE_STALL_S) -> None:
        self.recorder = recorder
        self.report = report
        self.stall_s = stall_s
        self._last_row_s: float | None = None
        self.stalled = False

    def rows(self, now_s: float, count: int) -> None:
        if not count:
            return
        if self.stalled:
            self.stalled = False
            self._tell(now_s, "filter: estimate back")
        self._last_row_s = now_s

    def check(self, now_s: float) -> None:
        last = self._last_row_s
        if not self.stalled and last is not None and now_s - last > self.stall_s:
            self.stalled = True
            self._tell(now_s, f"filter: no estimate for {now_s - last:.1f} s (mocap stamps or odometry not usable)")

    def _tell(self, now_s: float, text: str) -> None:
        self.report(text)
        self.recorder.event(now_s, text, "WARN")


def localize_samples(
    localizer: LiveLocalizer,
    recorder: Recorder,
    t_s: np.ndarray,
    xyz: np.ndarray,
    valid: np.ndarray,
    watch: EstimateWatch | None = None,
    now_s: float | None = None,
    publisher: EstimatePublisher | None = None,
) -> None:
    """Mocap samples (t, (n, 3) ground poses, valid) into the live filter; its rows published
    and recorded. ``now_s`` is the host time (default: the last sample's stamp)."""
    count = rows_out(localizer.mocap_samples(t_s, xyz, valid), recorder, publisher)
    last = float(t_s[-1])
    if watch is not None:
        watch.rows(last if now_s is None else now_s, count)
    localize_tick(localizer, recorder, last, watch, now_s, publisher)


def localize_tick(
    localizer: LiveLocalizer,
    recorder: Recorder,
    t_s: float,
    watch: EstimateWatch | None = None,
    now_s: float | None = None,
    publisher: EstimatePublisher | None = None,
) -> None:
    """Let time pass up to ``t_s``: prediction rows while mocap is silent, the dead-reckoning
    pose; ``watch`` checks on the host time ``now_s`` (default ``t_s``) that estimates come."""
    count = rows_out(localizer.advance(t_s), recorder, publisher)
    if watch is not None:
        now = t_s if now_s is None else now_s
        watch.rows(now, count)
        watch.check(now)
    dead_reckoning = localizer.dead_reckoning(t_s)
    if dead_reckoning is not None:
        recorder.dead_reckoning(dead_reckoning)


def sim_output(recorder: Recorder | None, natnet: NatNetServer | None) -> Callable[[SimSamples], None]:
    """Where a wall-clock simulator's samples go: the recording, and its Motive stand-in."""

    def on_samples(samples: SimSamples) -> None:
        if recorder is not None:
            recorder.sim_samples(samples)
        if natnet is not None:
            natnet.publish(samples)

    return on_samples


class NatNetFeed:
    """A NatNet client feeding a run: poses recorded and fused, stream events recorded and told."""

    def __init__(
        self,
        settings: NatNetSettings,
        clock: Clock,
        recorder: Recorder,
        localizer: LiveLocalizer,
        report: Report,
        on_poses: Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None = None,
        publisher: EstimatePublisher | None = None,
    ) -> None:
        self.recorder = recorder
        self.localizer = localizer
        self.publisher = publisher
        self.record_poses = True
        self.watch = EstimateWatch(recorder, report)

        def on_samples(t_s: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> None:
            # the filter first: its estimate goes out before the poses are recorded
            localize_samples(localizer, recorder, t_s, xyz, valid, self.watch, clock.now_s(), publisher)
            if self.record_poses:
                recorder.mocap(Trajectory(t_s, xyz), valid)
            if on_poses is not None:
                on_poses(t_s, xyz, valid)

        def on_report(t_s: float, text: str) -> None:
            report(text)
            recorder.event(t_s, text, "WARN")

        self.client = NatNetClient(settings, clock.now_s, on_samples, on_report, on_idle=self._idle)
        try:
            self.client.connect()
        except BaseException:
            self.client.close()
            raise

    def _idle(self, now_s: float) -> None:
        localize_tick(self.localizer, self.recorder, now_s, self.watch, publisher=self.publisher)

    def start(self) -> None:
        self.client.start()

    def close(self) -> None:
        self.client.close()


def finish_localizer(localizer: LiveLocalizer, recorder: Recorder) -> None:
    """At the end of a run: the last dead-reckoning poses, and what the filter said."""
    dead_reckoning = localizer.dead_reckoning()
    if dead_reckoning is not None:
        recorder.dead_reckoning(dead_reckoning)
    for event in localizer.filter.events:
        recorder.event(event.t_s, f"filter: {event.text}", "WARN")


def require_wall_clock(settings: LiveFilterSettings, clock: Clock) -> None:
    """A NatNet stream is on the wall clock: a virtual-clock run cannot read one."""
    if settings.mocap is not None and isinstance(clock, VirtualClock):
        raise MocapError("--mocap natnet://… needs a run on the wall clock: add --realtime (or --robot)")


def run_clock(robot: str | None, realtime: bool) -> Clock:
    """A driven run's clock: the built-in simulator's virtual one (a run of minutes in seconds)
    unless ``--realtime``; the wall clock for a real robot."""
    return VirtualClock(start_s=wall_time_s()) if robot is None and not realtime else WallClock()


class Reference:
    """What a run is scored against, collected as it comes (:class:`Target`'s ``reference``): the
    simulator's truth, or without a simulator the tracked mocap poses."""

    def __init__(self) -> None:
        self.parts: list[Trajectory] = []
        self.source = "simulator"

    def add(self, samples: SimSamples) -> None:
        self.parts.append(samples.truth)

    def add_mocap(self, t_s: np.ndarray, xyz: np.ndarray, valid: np.ndarray) -> None:
        """Tracked mocap poses as the reference (a run without a simulator)."""
        self.source = "mocap"
        self.parts.append(Trajectory(t_s[valid], xyz[valid]))

    def merged(self) -> Trajectory:
        return Trajectory.concatenate(self.parts) if self.parts else Trajectory.empty()


class Target:
    """The robot end of a run: a real robot (``--robot``) or the simulator behind a loopback
    port, and the mocap the live filter fuses: on the wall clock the simulator's, served as NatNet
    on loopback the way Motive serves it, or a NatNet server given with ``--mocap natnet://…``; on
    a virtual clock (the square test) the simulator's samples go to the filter directly.

    ``reference`` (a run that is scored) collects the simulator's truth, or the tracked poses of a
    run without a simulator."""

    def __init__(
        self,
        robot: str | None,
        sim: SimConfig,
        clock: Clock,
        recorder: Recorder,
        live_filter: LiveFilterSettings | None = None,
        report: Report | None = None,
        *,
        reference: Reference | None = None,
    ) -> None:
        self.server: DatagramServer | None = None
        self.harness: SimHarness | None = None
        self.natnet_server: NatNetServer | None = None
        self.feed: NatNetFeed | None = None
        self.localizer: LiveLocalizer | None = None
        self.publisher: EstimatePublisher | None = None
        self._link: UdpLink | None = None
        self._report = report or (lambda _: None)
        settings = live_filter or LiveFilterSettings()
        recorder.set_outage_timeout(settings.config.timeout_s)
        recorder.settings(
            {"filter_timeout_s": settings.config.timeout_s, "filter_mocap_rate_hz": settings.mocap_rate_hz}
        )
        mocap = settings.mocap
        virtual = isinstance(clock, VirtualClock)
        require_wall_clock(settings, clock)
        if robot is None and mocap is not None:
            # the simulator's own mocap and another's rigid body would be recorded as one robot
            raise MocapError(
                f"--mocap {mocap} tracks a robot of its own: give --robot HOST[:PORT], the robot it tracks"
                " (the built-in simulator has its own mocap; a run records one robot)"
            )
        try:
            if settings.publish is not None:
                self.publisher = EstimatePublisher(settings.publish)
            if robot is None:
                recorder.settings({"sim_mocap_rate_hz": sim.mocap_rate_hz})
                self.server = DatagramServer(Endpoint(LOOPBACK_HOST, 0))
                self._link = UdpLink(self.server.endpoint)
                if mocap is None and not virtual:
                    group = sim.natnet_multicast
                    config = NatNetServerConfig(multicast_group=group)
                    self.natnet_server = NatNetServer(Endpoint(LOOPBACK_HOST, 0), config, clock=clock.now_s)
                    mocap = NatNetSettings(self.natnet_server.endpoint, multicast_group=group)
                settings = settings.on_simulator(sim)
                self.localizer = settings.localizer()
                self.harness = SimHarness(
                    SimulatedRollo(sim, clock.now_s()),
                    self.server,
                    on_samples=self._sim_output(recorder, reference, direct=virtual),
                )
                if isinstance(clock, VirtualClock):
                    link = self._link
                    self.harness.attach(clock, lambda: link.sent)
                else:
                    self.harness.start(clock)
                if self.natnet_server is not None:
                    self.natnet_server.serve_from(self.harness)  # each frame's sample taken on time
                    self.natnet_server.start()
                self.description = f"simulator ({'virtual' if virtual else 'wall'} clock, {self.server.endpoint})"
            else:
                self._link = UdpLink(parse_endpoint(robot, ROBOT_PORT), explicit_robot=True)
                self.description = f"robot {self._link.endpoint}"
            if mocap is not None:
                self.localizer = self.localizer or settings.localizer()
                # without a simulator the mocap is the reference of a run's summary
                on_poses = reference.add_mocap if reference is not None and self.server is None else None
                self.feed = NatNetFeed(mocap, clock, recorder, self.localizer, self._report, on_poses, self.publisher)
                # the simulator's mocap is recorded with its truth already
                self.feed.record_poses = self.natnet_server is None
                self.feed.start()
                self.description += f"; mocap {self.feed.client.describe()}"
            if self.publisher is not None:
                self.description += f"; estimates to {self.publisher}"
        except BaseException:
            self.close(clock, recorder)
            raise

    def _sim_output(
        self, recorder: Recorder, reference: Reference | None, *, direct: bool
    ) -> Callable[[SimSamples], None]:
        """The simulator's samples: to the recording and its Motive stand-in, to ``reference``,
        and (``direct``: a virtual clock, which no NatNet stream can follow) into the filter."""
        served = sim_output(recorder, self.natnet_server)
        localizer, publisher = self.localizer, self.publisher

        def on_samples(samples: SimSamples) -> None:
            if reference is not None:
                reference.add(samples)
            served(samples)
            if direct:
                localize(localizer, recorder, samples, publisher)

        return on_samples

    @property
    def link(self) -> UdpLink:
        """The link to the robot (or the simulator's port), open until ``close``."""
        if self._link is None:
            raise RuntimeError("the target is closed")
        return self._link

    def close(self, clock: Clock, recorder: Recorder) -> None:
        """Everything but the recording, in order: the mocap, the simulator (its last datagrams
        taken), the filter's last words, the link; each part even if an earlier one fails. The
        caller has sent the stop already. Closing twice is a no-op."""
        feed, harness, natnet, localizer = self.feed, self.harness, self.natnet_server, self.localizer
        link, server, publisher = self._link, self.server, self.publisher
        self.feed, self.harness, self.natnet_server, self.localizer = None, None, None, None
        self._link, self.server, self.publisher = None, None, None
        with contextlib.ExitStack() as parts:  # callbacks run last-in first-out
            if server is not None:
                parts.callback(server.close)
            if link is not None:
                parts.callback(link.close)
            if localizer is not None:
                parts.callback(finish_localizer, localizer, recorder)
            if publisher is not None:  # after the last rows: the mocap's and the settling simulator's
                parts.callback(self._close_publisher, publisher)
            if natnet is not None:
                parts.callback(natnet.close)
            if harness is not None:
                parts.callback(_stop_harness, harness, clock)
            if feed is not None:
                parts.callback(feed.close)

    def _close_publisher(self, publisher: EstimatePublisher) -> None:
        publisher.close()
        lost = f", {publisher.dropped} dropped (not taken by the network)" if publisher.dropped else ""
        self._report(f"estimates: {publisher.sent} datagrams sent to {publisher}{lost}")


def _stop_harness(harness: SimHarness, clock: Clock) -> None:
    if isinstance(clock, VirtualClock):
        harness.settle(clock.now_s() + SETTLE_S)  # the recording ends with the robot at rest
    else:
        harness.stop(clock)


def stop_then_record(link: UdpLink, recorder: Recorder, clock: Clock, *, with_wheel_speeds: bool = True) -> int:
    """The stop burst back to back, recorded after: a broken recorder must not hold it up.
    Returns how many stops went out."""
    sent_s: list[float] = []

    def send(datagram: bytes) -> None:
        link.send(datagram)
        sent_s.append(clock.now_s())

    stop_robot(send)
    with contextlib.suppress(Exception):
        for t_s in sent_s:
            recorder.datagram(t_s, STOP, with_wheel_speeds=with_wheel_speeds)
    return len(sent_s)

"""``rollo sim``: the simulated Rollo as a service on a loopback port, with its NatNet stand-in."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from rollo.errors import Interrupted
from rollo.io.clock import WallClock
from rollo.io.files import check_output
from rollo.io.link import Endpoint
from rollo.io.tally import RejectTally
from rollo.record import paths
from rollo.robot.protocol import decode_datagram, describe, hex_string
from rollo.robot.safety import SignalGuard
from rollo.run import Report
from rollo.run.driving import RunEnd, shutdown
from rollo.run.recording import ViewerOptions, open_recorder
from rollo.run.target import sim_output
from rollo.sim.natnet_server import NatNetServer, NatNetServerConfig
from rollo.sim.robot import SimConfig, SimulatedRollo
from rollo.sim.server import DatagramServer, Received, SimHarness


@dataclass(frozen=True, slots=True)
class SimSettings:
    listen: Endpoint
    sim: SimConfig = field(default_factory=SimConfig)
    duration_s: float | None = None
    output: Path | None = None
    viewer: ViewerOptions = field(default_factory=ViewerOptions)
    natnet: Endpoint | None = None  # serve the mocap as NatNet (a Motive stand-in) on this command port
    natnet_version: tuple[int, int] = (3, 0)


def run_sim(settings: SimSettings, report: Report, on_ready: Callable[[Endpoint], None] | None = None) -> int:
    """Serve a simulated Rollo on the wall clock until the duration ends or a signal arrives.
    Returns the number of datagrams received."""
    output = check_output(settings.output) if settings.output is not None else None
    clock = WallClock()
    guard = SignalGuard()
    end = RunEnd("duration reached")
    served: list[bool] = []  # the recording is kept once the simulator is up
    # the guard and the shutdown stack come first: a signal that lands while the simulator comes up
    # finds everything opened already registered, to run last to first
    with guard, shutdown(guard) as closing:
        server = DatagramServer(settings.listen)
        closing.callback(server.close)
        recorder = open_recorder(output, paths.APP_SIM, settings.viewer, clock.now_s()) if output is not None else None
        if recorder is not None:
            # nothing was served: an older recording of that name stays
            closing.callback(lambda: recorder.end(kept=bool(served)))
            closing.callback(lambda: recorder.event(clock.now_s(), end.reason) if served else None)
        natnet = (
            None
            if settings.natnet is None
            else NatNetServer(
                settings.natnet,
                NatNetServerConfig(settings.natnet_version, multicast_group=settings.sim.natnet_multicast),
                clock.now_s,
            )
        )
        served.append(True)
        if natnet is not None:
            closing.callback(natnet.close)
        start_s = clock.now_s()
        robot = SimulatedRollo(settings.sim, start_s)

        ignored = RejectTally()

        def on_datagram(received: Received) -> None:
            offset = received.t_s - start_s
            if received.error is not None:
                # told once a second under a flood: the integration must keep its step
                line = ignored.add(received.t_s, f"ignored from {received.sender}: {received.error}")
                if line is not None:
                    report(f"+{offset:8.3f} s  {line}")
                    if recorder is not None:
                        recorder.event(received.t_s, line.replace("ignored from", "ignored datagram from", 1), "WARN")
                return
            decoded = decode_datagram(received.datagram)
            report(f"+{offset:8.3f} s  {hex_string(received.datagram)}  {describe(decoded)}  from {received.sender}")
            if recorder is not None:
                recorder.datagram(received.t_s, received.datagram)

        harness = SimHarness(robot, server, on_samples=sim_output(recorder, natnet), on_datagram=on_datagram)
        if natnet is not None:
            natnet.serve_from(harness)  # each frame's sample taken at its own time, as Motive's

        def tell_end() -> None:
            left = ignored.flush(clock.now_s())
            if left is not None:
                report(left)
            x, y, theta = robot.pose
            report(
                f"{end.reason}: {robot.datagrams} datagrams, {harness.ignored} ignored;"
                f" final pose x {x:.3f} m, y {y:.3f} m, θ {math.degrees(theta):.1f}°"
            )

        closing.callback(tell_end)
        closing.callback(harness.stop, clock)
        try:
            where = f"simulated Rollo listening on udp {server.endpoint}"
            report(where + (f", recording to {output}" if output else ""))
            if natnet is not None:
                natnet.start()
                report(
                    f"NatNet {'.'.join(map(str, settings.natnet_version))} (Motive stand-in) on udp"
                    f" {natnet.endpoint}, frames from port {natnet.data_port} {natnet.destination()}; rigid body"
                    f" {natnet.config.body_id} {natnet.config.body_name!r}, Y up"
                )
            if on_ready is not None:
                on_ready(server.endpoint)
            until = None if settings.duration_s is None else start_s + settings.duration_s
            harness.run(clock, until, critical=guard.critical)
        except Interrupted as exc:
            end.reason = f"interrupted by {exc.signal_name}"
        except Exception:
            end.reason = "stopped by the error below"
            raise
    return robot.datagrams

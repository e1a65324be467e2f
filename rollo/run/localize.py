"""``rollo localize``: the live filter in the path of the datagrams. Rollo datagrams from other
programs (``rollo teleop --robot``, ``rollo square --robot`` pointed at its port) are driven on to
the robot through the driver loop, and the wheel speeds they command are fused with the mocap
poses (the simulator's, or NatNet)."""

from __future__ import annotations

from collections.abc import Callable

from rollo.io.link import Endpoint
from rollo.record import paths
from rollo.run import Report
from rollo.run.driving import Accepts, ServiceSettings, serve_commands


def run_localize(settings: ServiceSettings, report: Report, on_ready: Callable[[Endpoint], None] | None = None) -> str:
    """Serve robot datagrams and localize; returns why it ended."""
    return serve_commands(settings, Accepts.DATAGRAM, paths.APP_LOCALIZE, report, on_ready)

"""``rollo drive``: the driver as a service. Velocity commands ("V W", "stop" or JSON) from other
programs on a loopback UDP port, driven at the driver's rate with its watchdog."""

from __future__ import annotations

from collections.abc import Callable

from rollo.io.link import Endpoint
from rollo.record import paths
from rollo.run import Report
from rollo.run.driving import Accepts, ServiceSettings, serve_commands


def run_drive(settings: ServiceSettings, report: Report, on_ready: Callable[[Endpoint], None] | None = None) -> str:
    """Serve velocity commands; returns why it ended."""
    return serve_commands(settings, Accepts.TWIST, paths.APP_DRIVE, report, on_ready)

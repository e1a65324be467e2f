"""``rollo localize``: the live filter in the path of the datagrams. Rollo datagrams from other
programs (``rollo teleop --robot``, ``rollo square --robot`` pointed at its port) are driven on to
the robot through the driver loop, and the wheel speeds they command are fused with the mocap
poses (the simulator's, or NatNet)."""

from __future__ import annotations

from collections.abc import Callable

from rollo.errors import RolloError
from rollo.io.link import Endpoint
from rollo.record import paths
from rollo.run import Report
from rollo.run.driving import Accepts, ServiceSettings, serve_commands


class LocalizeError(RolloError):
    """A localize that cannot localize what it drives."""


def check_localize(settings: ServiceSettings) -> None:
    """What :func:`run_localize` refuses before anything opens: a real robot with the built-in
    simulator's mocap, which tracks only the robot it simulates."""
    if settings.robot is not None and settings.live_filter.mocap is None:
        raise LocalizeError(
            "the built-in simulator's mocap cannot localize a robot it does not simulate: give --mocap natnet://HOST"
        )


def run_localize(settings: ServiceSettings, report: Report, on_ready: Callable[[Endpoint], None] | None = None) -> str:
    """Serve robot datagrams and localize; returns why it ended (LocalizeError: see
    :func:`check_localize`)."""
    check_localize(settings)
    return serve_commands(settings, Accepts.DATAGRAM, paths.APP_LOCALIZE, report, on_ready)

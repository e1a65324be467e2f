"""``rollo localize``: the filter on the live streams, in the path of the datagrams."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

from rollo.cli.drive import serve, service_options
from rollo.cli.main import summary

if TYPE_CHECKING:
    from rollo.run.driving import ServiceSettings

DEFAULT_LOCALIZE_PORT = 9920


@click.command(short_help=summary("localize"))
@service_options(
    "localize",
    DEFAULT_LOCALIZE_PORT,
    "Loopback UDP address that takes Rollo datagrams (point teleop or square --robot here).",
    "Pass the datagrams on to a real robot.",
)
def localize(service: ServiceSettings) -> None:
    """Run the filter on the live streams and record it.

    It takes Rollo datagrams from other programs on a loopback port (e.g. rollo teleop --robot
    127.0.0.1:9920), drives them on to the robot (the simulator by default) through the driver
    loop and its watchdog, and fuses the wheel speeds they command with the mocap poses.
    """
    from rollo.run.localize import LocalizeError, check_localize, run_localize

    try:
        check_localize(service)
    except LocalizeError as exc:
        raise click.UsageError(str(exc)) from None
    serve(run_localize, service)

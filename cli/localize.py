"""``rollo localize``: the filter on the live streams, in the path of the datagrams."""

from __future__ import annotations

from typing import Any

import click

from rollo.cli.common import (
    live_filter_options,
    output_option,
    sim_options,
    viewer_options,
)
from rollo.cli.drive import serve
from rollo.cli.drive_options import driver_options
from rollo.cli.options import positive_seconds
from rollo.link import LOOPBACK_HOST
from rollo.record import paths

DEFAULT_LOCALIZE_PORT = 9920


@click.command()
@click.option(
    "--listen",
    metavar="HOST:PORT",
    default=f"{LOOPBACK_HOST}:{DEFAULT_LOCALIZE_PORT}",
    show_default=True,
    help="Loopback UDP address that takes Rollo datagrams (point teleop or square --robot here).",
)
@click.option("--robot", metavar="HOST[:PORT]", default=None, help="Pass the datagrams on to a real robot.")
@driver_options
@click.option("--duration", type=float, default=None, callback=positive_seconds, help="Stop after this many seconds.")
@output_option
@viewer_options
@sim_options
@live_filter_options
def localize(**params: Any) -> None:
    """Run the filter on the live streams and record it.

    It takes Rollo datagrams from other programs on a loopback port (e.g. rollo teleop --robot
    127.0.0.1:9920), drives them on to the robot (the simulator by default) through the driver
    loop and its watchdog, and fuses the wheel speeds they command with the mocap poses.
    """
    if params["robot"] is not None and params["mocap_source"] == "sim":
        raise click.UsageError(
            "the built-in simulator's mocap cannot localize a robot it does not simulate: give --mocap natnet://HOST"
        )
    serve(params, DEFAULT_LOCALIZE_PORT, "datagram", paths.APP_LOCALIZE)

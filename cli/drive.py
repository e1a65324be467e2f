"""``rollo drive``: the driver as a service for other programs."""

from __future__ import annotations

from typing import Any

import click

from rollo.cli.common import (
    live_filter_options,
    live_filter_settings,
    output_option,
    sim_config,
    sim_options,
    viewer_options,
    viewer_settings,
)
from rollo.cli.drive_options import driver_config, driver_options
from rollo.cli.options import positive_seconds
from rollo.link import LOOPBACK_HOST, parse_endpoint
from rollo.live import DEFAULT_DRIVE_PORT, DriveSettings, run_drive
from rollo.record import paths
from rollo.record.recorder import default_output


@click.command()
@click.option(
    "--listen",
    metavar="HOST:PORT",
    default=f"{LOOPBACK_HOST}:{DEFAULT_DRIVE_PORT}",
    show_default=True,
    help="Loopback UDP address for velocity commands.",
)
@click.option("--robot", metavar="HOST[:PORT]", default=None, help="Drive a real robot. Without it: the simulator.")
@driver_options
@click.option("--duration", type=float, default=None, callback=positive_seconds, help="Stop after this many seconds.")
@output_option
@viewer_options
@sim_options
@live_filter_options
def drive(**params: Any) -> None:
    """Accept velocity commands on a loopback UDP port and drive Rollo with them.

    One command per datagram: text "V W" (linear, angular in [-1, 1], e.g. "0.3 0"), "stop", or
    JSON {"linear": V, "angular": W}. Malformed commands are rejected with a reason. The driver
    sends at --rate, a new command at once, and stops the robot when commands stop for --em s.
    """
    serve(params, DEFAULT_DRIVE_PORT, "twist", paths.APP_DRIVE)


def serve(params: dict[str, Any], default_port: int, accepts: str, application_id: str) -> None:
    """Run the driver service (drive, localize) with the parsed options."""
    settings = DriveSettings(
        listen=parse_endpoint(params["listen"], default_port),
        robot=params["robot"],
        driver_config=driver_config(params),
        sim=sim_config(params),
        output=params["output"] or default_output(application_id.removeprefix("rollo_")),
        duration_s=params["duration"],
        viewer=viewer_settings(params["view"], params["connect_url"]),
        live_filter=live_filter_settings(params),
        accepts=accepts,
        application_id=application_id,
    )
    reason = run_drive(settings, report=lambda line: click.echo(line, err=True))
    if reason.startswith("interrupted"):
        raise click.exceptions.Exit(130)

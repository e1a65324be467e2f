"""``rollo drive``: the driver as a service for other programs."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from rollo.cli.common import (
    live_filter_settings,
    run_options,
    sim_config,
    viewer_settings,
)
from rollo.cli.drive_options import driver_config, driver_options
from rollo.cli.options import F, new_output, positive_seconds
from rollo.files import default_output
from rollo.link import LOOPBACK_HOST, parse_endpoint
from rollo.record import paths
from rollo.run import Report
from rollo.run.drive import run_drive
from rollo.run.driving import DEFAULT_DRIVE_PORT, ServiceSettings


def service_options(default_port: int, listen_help: str, robot_help: str) -> Callable[[F], F]:
    """The options of a driver service (drive, localize): where it listens, the robot, the driver
    loop, how long."""

    def decorate(func: F) -> F:
        func = run_options(func)
        func = click.option(
            "--duration", type=float, default=None, callback=positive_seconds, help="Stop after this many seconds."
        )(func)
        func = driver_options(func)
        func = click.option(
            "--ready-file",
            type=click.Path(dir_okay=False, path_type=Path),
            default=None,
            help="Write the command port (HOST:PORT) to this file once commands are taken (as the ready line).",
        )(func)
        func = click.option("--robot", metavar="HOST[:PORT]", default=None, help=robot_help)(func)
        return click.option(
            "--listen", metavar="HOST:PORT", default=f"{LOOPBACK_HOST}:{default_port}", show_default=True,
            help=listen_help,
        )(func)  # fmt: skip

    return decorate


@click.command()
@service_options(
    DEFAULT_DRIVE_PORT,
    "Loopback UDP address for velocity commands.",
    "Drive a real robot. Without it: the simulator.",
)
def drive(**params: Any) -> None:
    """Accept velocity commands on a loopback UDP port and drive Rollo with them.

    One command per datagram: text "V W" (linear, angular in [-1, 1], e.g. "0.3 0"), "stop", or
    JSON {"linear": V, "angular": W}. Malformed commands are rejected with a reason. The driver
    sends at --rate, a new command at once, and stops the robot when commands stop for --em s.

    Programs should send only after the ready line ("rollo drive: commands on udp …", on stderr)
    or the --ready-file: commands that arrive while it starts are dropped (and counted).
    """
    serve(params, DEFAULT_DRIVE_PORT, run_drive, paths.APP_DRIVE)


def serve(
    params: dict[str, Any],
    default_port: int,
    run: Callable[[ServiceSettings, Report], str],
    application_id: str,
) -> None:
    """Run a driver service (drive, localize) with the parsed options."""
    settings = ServiceSettings(
        listen=parse_endpoint(params["listen"], default_port),
        robot=params["robot"],
        driver_config=driver_config(params),
        sim=sim_config(params),
        output=new_output(
            params["output"] or default_output(application_id.removeprefix("rollo_")), params["overwrite"]
        ),
        duration_s=params["duration"],
        viewer=viewer_settings(params["view"], params["connect_url"]),
        live_filter=live_filter_settings(params),
        # checked now: a port file that cannot be written is an error before anything runs
        ready_file=None if params["ready_file"] is None else new_output(params["ready_file"], True, suffix=None),
    )
    reason = run(settings, lambda line: click.echo(line, err=True))
    if reason.startswith("interrupted"):
        raise click.exceptions.Exit(130)

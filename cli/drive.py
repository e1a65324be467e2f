"""``rollo drive``: the driver as a service for other programs."""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import click

from rollo.cli.common import RunOptions, live_output, run_options
from rollo.cli.drive_options import driver_options
from rollo.cli.main import summary
from rollo.cli.options import F, collect, endpoint_syntax, new_output, positive_seconds
from rollo.io.link import LOOPBACK_HOST, parse_endpoint
from rollo.robot.command import DEFAULT_DRIVE_PORT
from rollo.robot.driver import DriverConfig

if TYPE_CHECKING:
    from rollo.run import Report
    from rollo.run.driving import ServiceSettings


def service_options(kind: str, default_port: int, listen_help: str, robot_help: str) -> Callable[[F], F]:
    """The options of a driver service (drive, localize): where it listens, the robot, the driver
    loop, how long; the command gets them as ``service: ServiceSettings``."""

    def decorate(func: F) -> F:
        build = functools.partial(service_settings, kind, default_port)
        func = collect("service", ("listen", "robot", "ready_file", "driver_config", "duration", "run"), build)(func)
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
        func = click.option(
            "--robot", metavar="HOST[:PORT]", default=None, callback=endpoint_syntax(), help=robot_help
        )(func)
        return click.option(
            "--listen", metavar="HOST:PORT", default=f"{LOOPBACK_HOST}:{default_port}", show_default=True,
            callback=endpoint_syntax(listening=True), help=listen_help,
        )(func)  # fmt: skip

    return decorate


def service_settings(
    kind: str,
    default_port: int,
    listen: str,
    robot: str | None,
    ready_file: Path | None,
    driver_config: DriverConfig,
    duration: float | None,
    run: RunOptions,
) -> ServiceSettings:
    """A driver service's settings from its options (``kind``: drive or localize)."""
    from rollo.run.driving import ServiceSettings

    return ServiceSettings(
        listen=parse_endpoint(listen, default_port, listening=True),
        robot=robot,
        driver_config=driver_config,
        sim=run.sim,
        output=run.output_path(kind),
        duration_s=duration,
        viewer=run.viewer,
        live_filter=run.live_filter,
        # checked now: a port file that cannot be written is an error before anything runs
        ready_file=None if ready_file is None else new_output(ready_file, True, suffix=None),
    )


def serve(run: Callable[[ServiceSettings, Report], str], settings: ServiceSettings) -> None:
    """Run a driver service (drive, localize); exit 130 when a signal ended it."""
    live_output()
    reason = run(settings, lambda line: click.echo(line, err=True))
    if reason.startswith("interrupted"):
        raise click.exceptions.Exit(130)


@click.command(short_help=summary("drive"))
@service_options(
    "drive",
    DEFAULT_DRIVE_PORT,
    "Loopback UDP address for velocity commands.",
    "Drive a real robot. Without it: the simulator.",
)
def drive(service: ServiceSettings) -> None:
    """Accept velocity commands on a loopback UDP port and drive Rollo with them.

    One command per datagram: text "V W" (linear, angular in [-1, 1], e.g. "0.3 0"), "stop", or
    JSON {"linear": V, "angular": W}. Malformed commands are rejected with a reason. The driver
    sends at --rate, a new command at once, and stops the robot when commands stop for --em s.

    Programs should send only after the ready line ("rollo drive: commands on udp …", on stderr)
    or the --ready-file: commands that arrive while it starts are dropped (and counted).
    """
    from rollo.run.drive import run_drive

    serve(run_drive, service)

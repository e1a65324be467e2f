"""``rollo teleop``: drive Rollo from the keyboard."""

from __future__ import annotations

import contextlib
import sys
from typing import TYPE_CHECKING

import click

from rollo.cli.common import RunOptions, live_output, run_options
from rollo.cli.drive_options import driver_options
from rollo.cli.main import summary
from rollo.cli.options import endpoint_syntax, positive_seconds
from rollo.io.terminal import TerminalError
from rollo.robot.driver import DriverConfig

if TYPE_CHECKING:
    pass


@click.command(short_help=summary("teleop"))
@click.option(
    "--robot",
    metavar="HOST[:PORT]",
    default=None,
    callback=endpoint_syntax(),
    help="Drive a real robot. Without it: the simulator.",
)
@click.option(
    "--driver",
    metavar="HOST:PORT",
    default=None,
    callback=endpoint_syntax(),
    help="Send the commands to a running `rollo drive` (loopback) instead of a driver in this process.",
)
@driver_options
@click.option(
    "--deadman",
    type=float,
    default=None,
    callback=positive_seconds,
    help="Ramp to stop when no key came for this many seconds (for key auto-repeat) [default: off].",
)
@run_options
def teleop(
    robot: str | None,
    driver: str | None,
    driver_config: DriverConfig,
    deadman: float | None,
    run: RunOptions,
) -> None:
    """Drive Rollo from the keyboard (keys act at once; no Enter).

    w/s speed ±0.1, a/d turn ±0.1 (or the arrow keys), q/e z/c both, x straight, f/F speed ±1,
    u i o / j k l / m , . presets, any other key stops, Ctrl-C quits. By default the simulator runs
    live on the wall clock and its true pose is recorded. Every way out sends the stop datagram.
    """
    from rollo.run.teleop import TeleopSettings, run_teleop

    if not sys.stdin.isatty():
        raise TerminalError("rollo teleop needs a terminal on stdin to read keys (not a pipe or a file)")
    settings = TeleopSettings(
        robot=robot,
        driver=driver,
        driver_config=driver_config,
        deadman_s=deadman,
        sim=run.sim,
        output=run.output_path("teleop"),
        viewer=run.viewer,
        live_filter=run.live_filter,
    )
    live_output()
    reason = run_teleop(settings, report=lambda line: click.echo(line, err=True), stdin_fd=sys.stdin.fileno())
    with contextlib.suppress(OSError):  # the terminal may be gone
        click.echo(f"teleop ended ({reason}): stop sent; recording {settings.output}")
    if reason.startswith("interrupted"):
        raise click.exceptions.Exit(130)

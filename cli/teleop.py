"""``rollo teleop``: drive Rollo from the keyboard."""

from __future__ import annotations

import contextlib
import sys
from typing import Any

import click

from rollo.cli.common import (
    live_filter_settings,
    run_options,
    sim_config,
    viewer_settings,
)
from rollo.cli.drive_options import driver_config, driver_options
from rollo.cli.options import new_output, positive_seconds
from rollo.files import default_output
from rollo.run.teleop import TeleopSettings, run_teleop
from rollo.terminal import TerminalError


@click.command()
@click.option("--robot", metavar="HOST[:PORT]", default=None, help="Drive a real robot. Without it: the simulator.")
@click.option(
    "--driver",
    metavar="HOST:PORT",
    default=None,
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
def teleop(**params: Any) -> None:
    """Drive Rollo from the keyboard (keys act at once; no Enter).

    w/s speed ±0.1, a/d turn ±0.1 (or the arrow keys), q/e z/c both, x straight, f/F speed ±1,
    u i o / j k l / m , . presets, any other key stops, Ctrl-C quits. By default the simulator runs
    live on the wall clock and its true pose is recorded. Every way out sends the stop datagram.
    """
    if not sys.stdin.isatty():
        raise TerminalError("rollo teleop needs a terminal on stdin to read keys (not a pipe or a file)")
    settings = TeleopSettings(
        robot=params["robot"],
        driver=params["driver"],
        driver_config=driver_config(params),
        deadman_s=params["deadman"],
        sim=sim_config(params),
        output=new_output(params["output"] or default_output("teleop"), params["overwrite"]),
        viewer=viewer_settings(params["view"], params["connect_url"]),
        live_filter=live_filter_settings(params),
    )
    reason = run_teleop(settings, report=lambda line: click.echo(line, err=True), stdin_fd=sys.stdin.fileno())
    with contextlib.suppress(OSError):  # the terminal may be gone
        click.echo(f"teleop ended ({reason}): stop sent; recording {settings.output}")
    if reason.startswith("interrupted"):
        raise click.exceptions.Exit(130)

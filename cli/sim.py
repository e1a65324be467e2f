"""``rollo sim``: the simulated Rollo as a UDP service for other programs."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from rollo.cli.common import live_output, output_option, sim_options, viewer_options
from rollo.cli.main import summary
from rollo.cli.options import endpoint_syntax, new_output, positive_seconds
from rollo.io.files import default_output
from rollo.io.link import LOOPBACK_HOST, parse_endpoint
from rollo.mocap.natnet import COMMAND_PORT
from rollo.sim.robot import SimConfig

if TYPE_CHECKING:
    from rollo.run.recording import ViewerOptions

DEFAULT_SIM_PORT = 9900
NATNET_VERSIONS = ("3.0", "3.1", "4.0", "4.1")


@click.command(short_help=summary("sim"))
@click.option(
    "--listen",
    metavar="HOST:PORT",
    default=f"{LOOPBACK_HOST}:{DEFAULT_SIM_PORT}",
    show_default=True,
    callback=endpoint_syntax(listening=True),
    help="UDP address to receive Rollo datagrams on.",
)
@click.option(
    "--duration",
    type=float,
    default=None,
    callback=positive_seconds,
    help="Stop after this many seconds [default: run until Ctrl-C].",
)
@click.option(
    "--natnet",
    metavar="HOST:PORT",
    default=None,
    callback=endpoint_syntax(),
    help="Also serve the mocap as NatNet on this loopback command port, as OptiTrack Motive does (e.g."
    " 127.0.0.1:1510; frames from the next port, to each client's address, or the --natnet-multicast"
    " group).",
)
@click.option(
    "--natnet-version",
    type=click.Choice(NATNET_VERSIONS),
    default="3.0",
    show_default=True,
    help="NatNet protocol version of the frames (3.0 is Motive 2.x; 4.1 adds section sizes).",
)
@output_option
@viewer_options
@sim_options
def sim(
    listen: str,
    duration: float | None,
    natnet: str | None,
    natnet_version: str,
    output: Path | None,
    overwrite: bool,
    viewer: ViewerOptions,
    sim: SimConfig,
) -> None:
    """Serve a simulated Rollo on a UDP port, on the wall clock.

    It speaks the robot's 3-byte protocol: point any program (or rollo square --robot HOST:PORT)
    at it. Each datagram is printed, and recorded with the true pose and mocap. With --natnet it
    is also a Motive stand-in: rollo localize --mocap natnet://HOST:PORT reads its mocap.
    """
    from rollo.run.sim import SimSettings, run_sim

    major, minor = (int(part) for part in natnet_version.split("."))
    settings = SimSettings(
        listen=parse_endpoint(listen, DEFAULT_SIM_PORT, listening=True),
        sim=sim,
        duration_s=duration,
        output=new_output(output or default_output("sim"), overwrite),
        viewer=viewer,
        natnet=parse_endpoint(natnet, COMMAND_PORT) if natnet is not None else None,
        natnet_version=(major, minor),
    )
    live_output()
    run_sim(settings, report=lambda line: click.echo(line, err=True))

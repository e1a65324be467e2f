"""``rollo sim``: the simulated Rollo as a UDP service for other programs."""

from __future__ import annotations

from typing import Any

import click

from rollo.cli.common import (
    output_option,
    sim_config,
    sim_options,
    viewer_options,
    viewer_settings,
)
from rollo.cli.options import new_output, positive_seconds
from rollo.files import default_output
from rollo.link import LOOPBACK_HOST, parse_endpoint
from rollo.mocap.natnet import COMMAND_PORT
from rollo.run.sim import SimSettings, run_sim

DEFAULT_SIM_PORT = 9900
NATNET_VERSIONS = ("3.0", "3.1", "4.0", "4.1")


@click.command()
@click.option(
    "--listen",
    metavar="HOST:PORT",
    default=f"{LOOPBACK_HOST}:{DEFAULT_SIM_PORT}",
    show_default=True,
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
    help="Also serve the mocap as NatNet on this loopback command port, as OptiTrack Motive does (e.g."
    " 127.0.0.1:1510; frames go to each client at the next port).",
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
def sim(**params: Any) -> None:
    """Serve a simulated Rollo on a UDP port, on the wall clock.

    It speaks the robot's 3-byte protocol: point any program (or rollo square --robot HOST:PORT)
    at it. Each datagram is printed, and recorded with the true pose and mocap. With --natnet it
    is also a Motive stand-in: rollo localize --mocap natnet://HOST:PORT reads its mocap.
    """
    natnet = parse_endpoint(params["natnet"], COMMAND_PORT) if params["natnet"] is not None else None
    major, minor = (int(part) for part in params["natnet_version"].split("."))
    settings = SimSettings(
        listen=parse_endpoint(params["listen"], DEFAULT_SIM_PORT),
        sim=sim_config(params),
        duration_s=params["duration"],
        output=new_output(params["output"] or default_output("sim"), params["overwrite"]),
        viewer=viewer_settings(params["view"], params["connect_url"]),
        natnet=natnet,
        natnet_version=(major, minor),
    )
    run_sim(settings, report=lambda line: click.echo(line, err=True))

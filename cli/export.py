"""``rollo export``: a run as a ROS bag."""

from __future__ import annotations

from pathlib import Path

import click

from rollo.cli.main import summary
from rollo.formats.rosbag import DEFAULT_ROS2_DISTRO, ROS2_METADATA_VERSIONS


@click.command(short_help=summary("export"))
@click.argument("run", metavar="RUN.rrd", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    required=True,
    help="The bag: run.bag (ROS 1), run.mcap (ROS 2, one MCAP file) or a folder name (ROS 2, sqlite3).",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing output.")
@click.option(
    "--ros2-distro",
    type=click.Choice(list(ROS2_METADATA_VERSIONS)),
    default=DEFAULT_ROS2_DISTRO,
    show_default=True,
    help="The oldest ROS 2 release that must open a ROS 2 bag (its metadata.yaml version and QoS form);"
    " a newer release reads it too.",
)
@click.pass_context
def export(ctx: click.Context, run: Path, output: Path, overwrite: bool, ros2_distro: str) -> None:
    """Write a run as a ROS bag: the estimate with its covariance, the mocap poses, the truth, the
    commands and the odometry as standard messages, for RViz, Foxglove and evo (evo_traj bag)."""
    from rollo.cli.common import StatusLine
    from rollo.io.claim import claim_output
    from rollo.run.export import export_run

    if output.suffix == ".bag" and ctx.get_parameter_source("ros2_distro") != click.core.ParameterSource.DEFAULT:
        raise click.UsageError("--ros2-distro is for a ROS 2 bag (a .mcap or a folder), not a ROS 1 .bag")
    claim_output(output)  # two rollos never write one output at once
    status = StatusLine()
    try:
        outcome = export_run(run, output, overwrite, status, ros2_distro)
    finally:
        status.end()
    topics = ", ".join(f"{topic} ({count})" for topic, count in outcome.messages.items())
    click.echo(f"{outcome.kind}: {outcome.output}: {topics}")

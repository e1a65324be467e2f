"""``rollo export``: a run as a ROS bag."""

from __future__ import annotations

from pathlib import Path

import click

from rollo.cli.main import summary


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
def export(run: Path, output: Path, overwrite: bool) -> None:
    """Write a run as a ROS bag: the estimate with its covariance, the mocap poses, the truth, the
    commands and the odometry as standard messages, for RViz, Foxglove and evo (evo_traj bag)."""
    from rollo.cli.common import StatusLine
    from rollo.io.claim import claim_output
    from rollo.run.export import export_run

    claim_output(output)  # two rollos never write one output at once
    status = StatusLine()
    try:
        outcome = export_run(run, output, overwrite, status)
    finally:
        status.end()
    topics = ", ".join(f"{topic} ({count})" for topic, count in outcome.messages.items())
    click.echo(f"{outcome.kind}: {outcome.output}: {topics}")

"""``rollo check``: is a recording sound?"""

from __future__ import annotations

from pathlib import Path

import click

from rollo.cli.main import summary


@click.command(short_help=summary("check"))
@click.argument("run", metavar="RUN.rrd", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--expect",
    "expectations",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="TOML file of expectations over the recording kind's defaults (streams, rates, gaps, NIS, stop burst).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("-v", "--verbose", is_flag=True, help="List every check, passes included.")
def check(run: Path, expectations: Path | None, as_json: bool, verbose: bool) -> None:
    """Check a recording's timelines and values: timestamps in order per entity, each stream's rate
    and longest gap, no NaN or infinite values, covariances positive definite, NIS against its χ²
    bound, and the stop burst at the end of a driving run. Exit code 1 when a check fails."""
    from rollo.run.check import check_recording, passed, report_json, report_text

    kind, results = check_recording(run, expectations)
    click.echo(report_json(run, kind, results) if as_json else report_text(run, kind, results, verbose))
    if not passed(results):
        raise click.exceptions.Exit(1)

"""``rollo check``: are recordings sound?"""

from __future__ import annotations

from pathlib import Path

import click

from rollo.cli.common import StatusLine
from rollo.cli.main import summary
from rollo.cli.options import workers, workers_options


@click.command(short_help=summary("check"))
@click.argument("runs", metavar="RUN.rrd|FOLDER|GLOB...", nargs=-1, required=True)
@click.option(
    "--expect",
    "expectations",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="TOML file of expectations over the recording kind's defaults (streams, rates, gaps, NIS, stop burst).",
)
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option("--csv", "as_csv", is_flag=True, help="Print one CSV row per recording (several recordings).")
@workers_options("check")
@click.option("-v", "--verbose", is_flag=True, help="List every check, passes included.")
def check(
    runs: tuple[str, ...],
    expectations: Path | None,
    as_json: bool,
    as_csv: bool,
    jobs: int | None,
    scheduler: str | None,
    cluster_timeout: float | None,
    verbose: bool,
) -> None:
    """Check recordings' timelines and values: timestamps in order per entity, each stream's rate
    and longest gap, no NaN or infinite values, covariances positive definite, NIS against its χ²
    bound, and the stop burst at the end of a driving run. Several recordings, folders (every .rrd
    below them) and globs give one row per recording and the totals. Exit code 1 when a check
    fails (in any recording)."""
    from rollo.run.check import (
        check_recording,
        check_run,
        passed,
        report_json,
        report_text,
        runs_csv,
        runs_json,
        runs_text,
    )
    from rollo.run.many import expand_runs, run_many

    if as_json and as_csv:
        raise click.UsageError("give --json or --csv, not both")
    processes, cluster = workers(jobs, scheduler, cluster_timeout)
    if len(runs) == 1 and Path(runs[0]).is_file() and not as_csv and cluster is None:
        run = Path(runs[0])  # one recording: its full report, and a bad file is an error
        kind, results = check_recording(run, expectations)
        click.echo(report_json(run, kind, results) if as_json else report_text(run, kind, results, verbose))
        if not passed(results):
            raise click.exceptions.Exit(1)
        return
    paths = expand_runs(runs)
    status = StatusLine()
    try:
        checked = run_many(
            check_run,
            [(path, expectations) for path in paths],
            processes,
            lambda done, total: status(f"checking {total} recordings | {done} done"),
            cluster,
        )
    finally:
        status.end()
    click.echo(runs_json(checked) if as_json else runs_csv(checked) if as_csv else runs_text(checked, verbose))
    if not all(run.passed for run in checked):
        raise click.exceptions.Exit(1)

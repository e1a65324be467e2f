"""``rollo calibrate``: fit the odometry model and tune the filter on a run with ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import click

from rollo.cli.common import StatusLine
from rollo.cli.main import summary
from rollo.cli.options import bounded, new_output, overwrite_option, workers, workers_options

if TYPE_CHECKING:
    from rollo.run.calibrate import Workers


@click.command(short_help=summary("calibrate"))
@click.argument("runs", metavar="RUN.rrd|FOLDER|GLOB...", nargs=-1, required=True)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="Parameter file to write (TOML).",
)
@click.option(
    "--truth",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Ground truth: a rollo recording with a truth, TUM or MRCLAM .dat [default: the recording's truth,"
    " else its mocap].",
)
@click.option(
    "--fraction",
    type=click.FloatRange(0.05, 1.0),
    callback=bounded(0.0, 1.0, "of the run"),  # FloatRange lets nan through
    default=1.0,
    show_default=True,
    help="Fit on this first fraction of the run (e.g. 0.5: fit on the first half, check on the second).",
)
@click.option(
    "--smooth",
    is_flag=True,
    help="Then refine Q for the smoother (rollo replay --smooth): the smoothed trajectory nearest the truth in"
    " the mocap's gaps, its NEES still consistent. Needs a truth.",
)
@workers_options("tune", "The noise grid", "the cores, at most 4: this process and one started per other core")
@overwrite_option
def calibrate(
    runs: tuple[str, ...],
    output: Path,
    truth: Path | None,
    fraction: float,
    smooth: bool,
    jobs: int | None,
    scheduler: str | None,
    cluster_timeout: float | None,
    overwrite: bool,
) -> None:
    """Fit Rollo's (or any unicycle's) odometry to a run with ground truth: forward-speed scale and
    the speed lost in curves, turn-rate scale and curve, command-to-motion lag and the mocap
    heading offset; then tune the filter's
    process and measurement noise per axis so that it is consistent on the run (NEES against the
    truth, or NIS without one). Prints the fit with its residuals and the consistency before and
    after; the file is taken by replay, localize, teleop, square and drive (--params FILE).
    Several recordings (folders, globs) of one robot are fitted together (pooled), and each run's
    residuals under the pooled fit are printed."""
    single = len(runs) == 1 and Path(runs[0]).is_file()
    from rollo.filter.params import write_params
    from rollo.run.calibrate import (
        MOST_DEFAULT_PROCESSES,
        CalibrationError,
        calibrate_recording,
        calibration_filter,
        check_calibration,
        started_workers,
    )
    from rollo.run.many import default_jobs, expand_runs

    try:
        check_calibration(1, output, None, False)  # the file's name before the runs are looked for
        paths = [Path(runs[0])] if single else expand_runs(runs)
        check_calibration(len(paths), output, truth, smooth)
    except CalibrationError as exc:
        raise click.UsageError(str(exc)) from None
    processes, cluster = workers(jobs, scheduler, cluster_timeout, default=min(default_jobs(), MOST_DEFAULT_PROCESSES))
    if not single:
        new_output(output, overwrite, suffix=None, inputs=tuple(paths))  # before any worker starts
        with started_workers(processes, cluster) as grid:
            _calibrate_pooled(paths, output, truth, fraction, grid)
        return
    run = Path(runs[0])
    new_output(output, overwrite, suffix=None, inputs=(run, *([truth] if truth is not None else [])))
    status = StatusLine()
    try:
        with started_workers(processes, cluster) as grid:
            result = calibrate_recording(
                run,
                truth,
                fraction,
                calibration_filter(),
                lambda done, total: status(f"tuning the noise ({total} filter runs) | {done} done"),
                smooth,
                grid,
            )
    finally:
        status.end()
    click.echo(result.report())
    how = f"fraction {fraction:g}{', --smooth' if smooth else ''}"
    write_params(output, result.params, f"rollo calibrate {run.name} ({how})\n{result.report()}")
    click.echo(f"parameters: {output} (use with --params {output})")


def _calibrate_pooled(runs: list[Path], output: Path, truth: Path | None, fraction: float, grid: Workers) -> None:
    from rollo.filter.params import write_params
    from rollo.run.calibrate import calibrate_pooled, calibration_filter, load_run

    base = calibration_filter()
    status = StatusLine()
    try:
        inputs = []
        for k, path in enumerate(runs, start=1):
            status(f"reading {len(runs)} recordings | {k} read")
            inputs.append(load_run(path, truth, fraction, base))
        result = calibrate_pooled(
            inputs,
            lambda done, total: status(
                f"tuning the noise ({total} filter runs × {len(runs)} recordings) | {done} done"
            ),
            grid,
        )
    finally:
        status.end()
    click.echo(result.report())
    names = ", ".join(path.name for path in runs)
    write_params(
        output, result.calibration.params, f"rollo calibrate {names} (fraction {fraction:g}, pooled)\n{result.report()}"
    )
    click.echo(f"parameters: {output} (use with --params {output})")

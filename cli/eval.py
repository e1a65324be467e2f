"""``rollo eval``: how good the estimate is, against ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Literal

import click

from rollo.cli.main import summary
from rollo.cli.options import (
    PER_AXIS,
    EnumChoice,
    mocap_rate_option,
    new_output,
    overwrite_option,
    params_option,
    serve_written_option,
    workers,
    workers_options,
)
from rollo.filter.model import DEFAULT_NOISE_STD
from rollo.metrics.association import Alignment
from rollo.metrics.pose_errors import DELTA_UNITS

if TYPE_CHECKING:
    from rollo.io.link import Endpoint
    from rollo.run.eval import EvalSettings
    from rollo.run.many import Cluster


@click.command("eval", short_help=summary("eval"))
@click.argument("runs", metavar="RUN.rrd|FOLDER|GLOB...", nargs=-1, required=True)
@click.option(
    "--truth",
    type=click.Path(exists=True, path_type=Path),
    default=None,
    help="Ground truth: a rollo recording with a truth (e.g. a separate rollo sim's), a ROS bag (with"
    " --truth-topic), TUM (t x y z qx qy qz qw) or MRCLAM RobotN_Groundtruth.dat [default: the recording's"
    " truth (simulator, MRCLAM Vicon), else its full-rate mocap].",
)
@click.option("--truth-topic", metavar="TOPIC", default=None, help="The pose topic of the --truth bag.")
@click.option("--align", "alignment", type=EnumChoice(Alignment), default=Alignment.NONE.value, show_default=True)
@click.option(
    "--offset-search",
    type=float,
    default=0.0,
    show_default=True,
    help="Search the estimate's time offset in ±S seconds (0: no search).",
)
@click.option(
    "--t-start", type=float, default=None, help="Score only rows from this many seconds after the run's start."
)
@click.option(
    "--t-end", type=float, default=None, help="Score only rows up to this many seconds after the run's start."
)
@click.option(
    "--rpe-delta",
    type=float,
    default=None,
    help="RPE pair distance in --rpe-unit (evo's --delta) [default: two RPEs, per 1 m of path and per 1 s].",
)
@click.option(
    "--rpe-unit",
    type=click.Choice([*DELTA_UNITS, "d", "r"]),
    default=None,
    help="Unit of --rpe-delta: m of path, s, f rows (evo's frames), deg or rad turned (evo's d, r) [default: m].",
)
@click.option(
    "--rpe-pairs",
    type=click.Choice(["estimate", "reference"]),
    default="estimate",
    show_default=True,
    help="Cut the RPE's pairs on this trajectory's path (evo: estimate; --pairs_from_reference: reference).",
)
@click.option(
    "--q",
    "filter_q",
    type=PER_AXIS,
    help=f"Process noise std of the outage-drift re-runs [--params', else {DEFAULT_NOISE_STD:g}].",
)
@click.option(
    "--r",
    "filter_r",
    type=PER_AXIS,
    help=f"Measurement noise std of the outage-drift re-runs [--params', else {DEFAULT_NOISE_STD:g}].",
)
@params_option("Fitted odometry and noise (rollo calibrate -o FILE) for the outage-drift re-runs; --q/--r still win.")
@mocap_rate_option("Preprocessor rate of the re-runs.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of the table.")
@click.option("--csv", "as_csv", is_flag=True, help="Print CSV instead of the table.")
@click.option(
    "--series",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the errors as series to this .rrd (same recording id as RUN: open both together)"
    " [default: RUN.eval.rrd beside it].",
)
@click.option("--no-series", is_flag=True, help="Do not write the series recording.")
@click.option(
    "--plot",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Also draw the evaluation to this .png, .pdf or .svg (trajectories, APE over time with its RMSE,"
    " median and mean, NEES in its band); needs matplotlib (pip install 'rollo[plot]').",
)
@workers_options("evaluate")
@overwrite_option
@serve_written_option
def eval_command(
    runs: tuple[str, ...],
    truth: Path | None,
    truth_topic: str | None,
    alignment: Alignment,
    offset_search: float,
    t_start: float | None,
    t_end: float | None,
    rpe_delta: float | None,
    rpe_unit: str | None,
    rpe_pairs: Literal["estimate", "reference"],
    filter_q: tuple[float, float, float] | None,
    filter_r: tuple[float, float, float] | None,
    params_file: Path | None,
    mocap_rate: float,
    as_json: bool,
    as_csv: bool,
    series: Path | None,
    no_series: bool,
    plot: Path | None,
    jobs: int | None,
    scheduler: str | None,
    cluster_timeout: float | None,
    overwrite: bool,
    serve_web: Endpoint | None,
) -> None:
    """APE and RPE of the estimate and of dead reckoning, NEES and NIS against their χ² bands, and
    the drift of the filter when mocap is withheld for 1–20 s. Several recordings, folders (every
    .rrd below them) and globs give one row per recording, their mean and the totals (each run's
    series beside it as RUN.eval.rrd); exit code 1 if one cannot be evaluated."""
    from rollo.blueprints import eval_blueprint_for
    from rollo.filter.params import filter_config, read_params
    from rollo.metrics.association import MetricsError
    from rollo.metrics.pose_errors import DEFAULT_RPE, RpeDelta
    from rollo.record.reader import read_recording
    from rollo.run.eval import EvalError, EvalSettings, evaluate, write_series
    from rollo.run.eval_plot import PlotError, check_plot_path, plot_format, write_plot

    if as_json and as_csv:
        raise click.UsageError("give --json or --csv, not both")
    if plot is not None:
        try:
            plot_format(plot)
        except PlotError as exc:  # a suffix it cannot write: a usage error
            raise click.UsageError(str(exc)) from None
    fitted = read_params(params_file) if params_file is not None else None
    try:
        rpe: tuple[RpeDelta, ...] = DEFAULT_RPE
        if rpe_delta is not None or rpe_unit is not None:  # one RPE, as evo's --delta/--delta_unit
            unit = {"d": "deg", "r": "rad"}.get(rpe_unit or "m", rpe_unit or "m")
            rpe = (RpeDelta(1.0 if rpe_delta is None else rpe_delta, unit),)
        settings = EvalSettings(
            truth=truth,
            truth_topic=truth_topic,
            alignment=alignment,
            max_offset_s=offset_search,
            rpe=rpe,
            rpe_pairs_from_reference=rpe_pairs == "reference",
            filter=filter_config(fitted, q=filter_q, r=filter_r),
            odometry_fit=fitted.odometry if fitted is not None else None,
            mocap_rate_hz=mocap_rate,
            t_start_s=t_start,
            t_end_s=t_end,
        )
    except (EvalError, MetricsError) as exc:  # the window's, the RPE's: a usage error
        raise click.UsageError(str(exc)) from None
    processes, cluster = workers(jobs, scheduler, cluster_timeout)
    if len(runs) != 1 or not Path(runs[0]).is_file() or cluster is not None:
        if plot is not None:
            raise click.UsageError("--plot draws one recording's evaluation: give one RUN.rrd")
        if serve_web is not None:
            raise click.UsageError("--serve-web serves one recording's evaluation: give one RUN.rrd")
        _eval_many(runs, settings, as_json, as_csv, series, no_series, processes, cluster)
        return
    run = Path(runs[0])
    output: Path | None = None
    if not no_series:  # before the work: a path that cannot be written fails at once, untouched
        # an explicit --series is the user's file; the default RUN.eval.rrd is eval's own, made
        # from RUN.rrd again at every run
        output = new_output(series or run.with_suffix(".eval.rrd"), overwrite or not series, inputs=(run,))
    if plot is not None:  # a file the user named: kept unless --overwrite; matplotlib there, before the work
        new_output(plot, overwrite, suffix=None, inputs=(run,))
        check_plot_path(plot)
    report = evaluate(run, settings)
    if as_json:
        click.echo(report.as_json())
    elif as_csv:
        click.echo(report.as_csv(), nl=False)
    else:
        click.echo(report.table())
    if plot is not None:
        write_plot(report, plot)
        click.echo(f"plot: {plot}", err=True)
    if output is not None:
        write_series(report, read_recording(run), output, eval_blueprint_for)
        click.echo(f"series: {output} (open with: rollo view {run} {output})", err=True)
    if serve_web is not None:
        from rollo.cli.common import serve_recordings

        serve_recordings(serve_web, [run] if output is None else [run, output])


def _eval_many(
    runs: tuple[str, ...],
    settings: EvalSettings,
    as_json: bool,
    as_csv: bool,
    series: Path | None,
    no_series: bool,
    processes: int,
    cluster: Cluster | None,
) -> None:
    from rollo.blueprints import eval_blueprint_for
    from rollo.cli.common import StatusLine
    from rollo.run.eval_many import eval_run, runs_csv, runs_json, runs_text
    from rollo.run.many import expand_runs, run_many

    if series is not None:
        raise click.UsageError("--series names one file: with several recordings each gets RUN.eval.rrd beside it")
    paths = expand_runs(runs)
    # eval's own RUN.eval.rrd beside each run, made again every time; checked before the work
    outputs = [None if no_series else new_output(p.with_suffix(".eval.rrd"), True, inputs=(p,)) for p in paths]
    status = StatusLine()
    try:
        done = run_many(
            eval_run,
            [(p, settings, o, eval_blueprint_for) for p, o in zip(paths, outputs, strict=True)],
            processes,
            lambda k, total: status(f"evaluating {total} recordings | {k} done"),
            cluster,
        )
    finally:
        status.end()
    click.echo(runs_json(done) if as_json else runs_csv(done) if as_csv else runs_text(done))
    if any(r.error is not None for r in done):
        raise click.exceptions.Exit(1)

"""``rollo eval``: how good the estimate is, against ground truth."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from rollo.blueprints import eval_blueprint_for
from rollo.cli.options import mocap_rate_option, new_output, overwrite_option, per_axis
from rollo.filter.model import Noise
from rollo.metrics.trajectory import ALIGNMENTS
from rollo.record.reader import read_recording
from rollo.run.eval import EvalSettings, evaluate, write_series


@click.command("eval")
@click.argument("run", metavar="RUN.rrd", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option(
    "--truth",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    help="Ground truth file: TUM (t x y z qx qy qz qw) or MRCLAM RobotN_Groundtruth.dat [default: the"
    " recording's truth (simulator, MRCLAM Vicon), else its full-rate mocap].",
)
@click.option("--align", "alignment", type=click.Choice(ALIGNMENTS), default="none", show_default=True)
@click.option(
    "--offset-search",
    type=float,
    default=0.0,
    show_default=True,
    help="Search the estimate's time offset in ±S seconds (0: no search).",
)
@click.option("--rpe-delta", type=float, default=1.0, show_default=True, help="RPE pair distance (m of path).")
@click.option("--rpe-delta-s", type=float, default=1.0, show_default=True, help="RPE pair interval (s).")
@click.option(
    "--rpe-pairs",
    type=click.Choice(["estimate", "reference"]),
    default="estimate",
    show_default=True,
    help="Cut the RPE's pairs on this trajectory's path (evo: estimate; --pairs_from_reference: reference).",
)
@click.option("--q", "filter_q", callback=per_axis, help="Process noise std of the outage-drift re-runs [0.1].")
@click.option("--r", "filter_r", callback=per_axis, help="Measurement noise std of the outage-drift re-runs [0.1].")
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
@overwrite_option
def eval_command(**params: Any) -> None:
    """APE and RPE of the estimate and of dead reckoning, NEES and NIS against their χ² bands, and
    the drift of the filter when mocap is withheld for 1–20 s."""
    if params["as_json"] and params["as_csv"]:
        raise click.UsageError("give --json or --csv, not both")
    if params["rpe_delta"] <= 0 or params["rpe_delta_s"] <= 0 or params["offset_search"] < 0:
        raise click.UsageError("--rpe-delta and --rpe-delta-s must be positive, --offset-search not negative")
    run: Path = params["run"]
    settings = EvalSettings(
        truth=params["truth"],
        alignment=params["alignment"],
        max_offset_s=params["offset_search"],
        rpe_delta_m=params["rpe_delta"],
        rpe_pairs_from_reference=params["rpe_pairs"] == "reference",
        rpe_delta_s=params["rpe_delta_s"],
        noise=Noise(params["filter_q"] or (0.1, 0.1, 0.1), params["filter_r"] or (0.1, 0.1, 0.1)),
        mocap_rate_hz=params["mocap_rate"],
    )
    output: Path | None = None
    if not params["no_series"]:  # before the work: a path that cannot be written fails at once, untouched
        # an explicit --series is the user's file; the default RUN.eval.rrd is eval's own, made
        # from RUN.rrd again at every run
        replace = params["overwrite"] or not params["series"]
        output = new_output(params["series"] or run.with_suffix(".eval.rrd"), replace, inputs=(run,))
    report = evaluate(run, settings)
    if params["as_json"]:
        click.echo(report.as_json())
    elif params["as_csv"]:
        click.echo(report.as_csv(), nl=False)
    else:
        click.echo(report.table())
    if output is not None:
        write_series(report, read_recording(run), output, eval_blueprint_for)
        click.echo(f"series: {output} (open with: rollo view {run} {output})", err=True)

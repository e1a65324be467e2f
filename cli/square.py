"""``rollo square``: the UMBmark-like square test of order N."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from rollo.cli.common import (
    StatusLine,
    end_status_line,
    live_filter_settings,
    run_options,
    sim_config,
    viewer_settings,
)
from rollo.cli.options import new_output
from rollo.errors import PlanError
from rollo.files import default_output
from rollo.run.square import SquareSettings, describe_outcome, run_square
from rollo.square import (
    DEFAULT_FORWARD_TIME_S,
    DEFAULT_TURN_TIME_S,
    MAX_ORDER,
    parse_speed,
    plan_duration_s,
    square_plan,
    step_time_problem,
)

#: The virtual clock simulates at 120 Hz in memory: a plan longer than this is a mistake (s).
MAX_VIRTUAL_PLAN_S = 4 * 3600.0


def step_seconds(ctx: click.Context, param: click.Parameter, value: float) -> float:
    problem = step_time_problem(value)
    if problem is not None:
        raise click.BadParameter(problem)
    return value


@click.command()
@click.option(
    "--order",
    "-n",
    type=click.IntRange(1, MAX_ORDER),
    default=1,
    show_default=True,
    help="Number of squares (turn direction alternates).",
)
@click.option(
    "--forward-time",
    type=float,
    default=DEFAULT_FORWARD_TIME_S,
    show_default=True,
    callback=step_seconds,
    help="Seconds of each straight leg.",
)
@click.option(
    "--turn-time",
    type=float,
    default=DEFAULT_TURN_TIME_S,
    show_default=True,
    callback=step_seconds,
    help="Seconds of each on-the-spot turn (the turn-around between squares takes twice this).",
)
@click.option(
    "--speed",
    default="12",
    show_default=True,
    help="Forward speed level in %, or a left/right pair like 12/19.",
)
@click.option(
    "--robot",
    metavar="HOST[:PORT]",
    default=None,
    help="Drive a real robot (port 900 by default). Without it: the simulator.",
)
@click.option("--realtime", is_flag=True, help="Run the simulator on the wall clock instead of the virtual clock.")
@run_options
def square(**params: Any) -> None:
    """Run the square test of order N and print a UMBmark-style summary.

    Forward for --forward-time, turn on the spot for --turn-time, four legs a square; every command
    is sent 3 times, the final stop 10 times. By default the built-in simulator runs on a virtual
    clock, so the test takes a few seconds. With --robot it runs on the wall clock and shows the
    leg and the time left. Ctrl-C stops the robot and keeps the recording.
    """
    try:
        speed = parse_speed(params["speed"])
    except PlanError as exc:
        raise click.BadParameter(str(exc), param_hint="'--speed'") from None
    if params["robot"] is None and not params["realtime"]:
        total_s = plan_duration_s(square_plan(params["order"], params["forward_time"], params["turn_time"], speed))
        if total_s > MAX_VIRTUAL_PLAN_S:
            raise click.UsageError(
                f"the plan holds {total_s / 3600:.1f} h of commands; the virtual-clock simulator runs at most"
                f" {MAX_VIRTUAL_PLAN_S / 3600:g} h (use fewer or shorter legs, or --realtime)"
            )
    output: Path = new_output(params["output"] or default_output("square"), params["overwrite"])
    settings = SquareSettings(
        order=params["order"],
        forward_time_s=params["forward_time"],
        turn_time_s=params["turn_time"],
        speed=speed,
        robot=params["robot"],
        realtime=params["realtime"] or params["robot"] is not None,
        sim=sim_config(params),
        output=output,
        viewer=viewer_settings(params["view"], params["connect_url"]),
        live_filter=live_filter_settings(params),
    )
    outcome = run_square(settings, report=lambda line: click.echo(line, err=True), status=StatusLine())
    end_status_line()
    for line in describe_outcome(outcome, settings.turn_time_s):
        click.echo(line)
    if outcome.interrupted is not None:
        raise click.exceptions.Exit(130)

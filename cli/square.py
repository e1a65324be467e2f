"""``rollo square``: the UMBmark-like square test of order N."""

from __future__ import annotations

import math
from typing import Any

import click

from rollo.cli.common import RunOptions, drive_and_tell, run_options
from rollo.cli.main import summary
from rollo.cli.options import endpoint_syntax
from rollo.errors import PlanError
from rollo.robot.square import (
    DEFAULT_FORWARD_TIME_S,
    DEFAULT_TURN_TIME_S,
    MAX_LEG_LENGTH_M,
    MAX_ORDER,
    MAX_TURN_ANGLE_DEG,
    parse_speed,
    step_time_problem,
)


def step_seconds(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
    problem = None if value is None else step_time_problem(value)
    if problem is not None:
        raise click.BadParameter(problem)
    return value


class SpeedLevels(click.ParamType[tuple[int, int]]):
    """A forward speed level in % (``12``) or a left/right pair (``12/19``), Rollo's levels only."""

    name = "LEVEL[/LEVEL]"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> tuple[int, int]:
        if isinstance(value, tuple):
            return value
        try:
            return parse_speed(str(value))
        except PlanError as exc:
            self.fail(str(exc), param, ctx)


@click.command(short_help=summary("square"))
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
    default=None,
    callback=step_seconds,
    help=f"Seconds of each straight leg [default: {DEFAULT_FORWARD_TIME_S:g}].",
)
@click.option(
    "--turn-time",
    type=float,
    default=None,
    callback=step_seconds,
    help="Seconds of each on-the-spot turn (the turn-around between squares takes twice this)"
    f" [default: {DEFAULT_TURN_TIME_S:g}].",
)
@click.option(
    "--speed",
    type=SpeedLevels(),
    default="12",
    show_default=True,
    help="Forward speed level in %, or a left/right pair like 12/19.",
)
@click.option(
    "--leg-length",
    type=click.FloatRange(0.0, MAX_LEG_LENGTH_M, min_open=True),
    default=None,
    metavar="M",
    help="Closed loop: drive each leg until the dead reckoning says M metres (steering among Rollo's"
    " commands) [default with --turn-angle: what --forward-time drives at --speed in the model].",
)
@click.option(
    "--turn-angle",
    type=click.FloatRange(0.0, MAX_TURN_ANGLE_DEG, min_open=True),
    default=None,
    metavar="DEG",
    help="Closed loop: turn until the dead reckoning says DEG degrees [default with --leg-length: 90].",
)
@click.option(
    "--robot",
    metavar="HOST[:PORT]",
    default=None,
    callback=endpoint_syntax(),
    help="Drive a real robot (port 900 by default). Without it: the simulator.",
)
@click.option("--realtime", is_flag=True, help="Run the simulator on the wall clock instead of the virtual clock.")
@run_options
def square(
    order: int,
    forward_time: float | None,
    turn_time: float | None,
    speed: tuple[int, int],
    leg_length: float | None,
    turn_angle: float | None,
    robot: str | None,
    realtime: bool,
    run: RunOptions,
) -> None:
    """Run the square test of order N and print a UMBmark-style summary.

    Forward for --forward-time, turn on the spot for --turn-time, four legs a square; every command
    is sent 3 times, the final stop 10 times. By default the built-in simulator runs on a virtual
    clock, so the test takes a few seconds. With --robot it runs on the wall clock and shows the
    leg and the time left. Ctrl-C stops the robot and keeps the recording.

    With --leg-length or --turn-angle the square is closed loop, as UMBmark means it: each leg
    ends when the model's dead reckoning (the wheel model, or the --params fit) has driven its
    length, steering among Rollo's commands to keep it straight, and each turn when it has turned
    its angle.
    """
    from rollo.run.square import SquareSettings, describe_outcome, run_square

    try:  # the settings check the plan (its steps, its length on the virtual clock): usage errors
        settings = SquareSettings(
            order=order,
            forward_time_s=forward_time,
            turn_time_s=turn_time,
            speed=speed,
            robot=robot,
            realtime=realtime,
            sim=run.sim,
            output=run.output_path("square"),
            viewer=run.viewer,
            live_filter=run.live_filter,
            leg_length_m=leg_length,
            turn_angle_rad=None if turn_angle is None else math.radians(turn_angle),
        )
    except PlanError as exc:
        raise click.UsageError(str(exc)) from None
    drive_and_tell(
        lambda report, status: run_square(settings, report=report, status=status),
        lambda outcome: describe_outcome(outcome, settings.turn_s, settings.closed_loop),
    )

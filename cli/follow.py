"""``rollo follow``: drive a path closed loop on the live filter's estimate."""

from __future__ import annotations

from pathlib import Path

import click

from rollo.cli.common import RunOptions, drive_and_tell, run_options
from rollo.cli.drive_options import driver_options
from rollo.cli.main import summary
from rollo.cli.options import endpoint_syntax
from rollo.cli.square import SpeedLevels
from rollo.errors import PlanError
from rollo.robot.driver import DriverConfig
from rollo.robot.square import MAX_LEG_LENGTH_M, MAX_ORDER


@click.command(short_help=summary("follow"))
@click.option(
    "--square",
    "square_leg",
    type=click.FloatRange(0.0, MAX_LEG_LENGTH_M, min_open=True),
    default=None,
    metavar="LEG_M",
    help="Follow a square of LEG_M metre legs from where the robot is, as rollo square drives it.",
)
@click.option(
    "--order",
    "-n",
    type=click.IntRange(1, MAX_ORDER),
    default=1,
    show_default=True,
    help="Number of squares with --square (odd ones turn left, even ones right, as rollo square).",
)
@click.option(
    "--waypoints",
    type=click.Path(exists=True, dir_okay=False, path_type=Path),
    default=None,
    metavar="FILE",
    help="Follow these waypoints: a CSV of x,y (m, the mocap's frame), or a TUM trajectory.",
)
@click.option(
    "--speed",
    type=SpeedLevels(),
    default="12",
    show_default=True,
    help="Forward speed level in % on the legs.",
)
@click.option(
    "--robot",
    metavar="HOST[:PORT]",
    default=None,
    callback=endpoint_syntax(),
    help="Drive a real robot (port 900 by default; it needs --mocap natnet://HOST). Without it: the simulator.",
)
@click.option("--realtime", is_flag=True, help="Run the simulator on the wall clock instead of the virtual clock.")
@driver_options
@run_options
def follow(
    square_leg: float | None,
    order: int,
    waypoints: Path | None,
    speed: tuple[int, int],
    robot: str | None,
    realtime: bool,
    driver_config: DriverConfig,
    run: RunOptions,
) -> None:
    """Drive a path closed loop on the live filter's fused estimate.

    The path is a square (--square LEG_M, --order N) from where the robot is when the filter has
    its first estimate, or waypoints from a file. At every driver tick the command is chosen among
    Rollo's discrete commands on the estimate brought to that moment, as the closed-loop square
    chooses it on dead reckoning, and driven through the driver loop and its watchdog. Through a
    mocap outage it follows the filter's prediction and says so. Every way out sends the stop
    burst. It prints the end's distance from the path's end and the largest distance from the
    path, against the simulator's truth (or the mocap).
    """
    from rollo.formats.waypoints import read_waypoints
    from rollo.run.follow import FollowSettings, describe_outcome, run_follow

    points = None
    if waypoints is not None:
        try:
            points = read_waypoints(waypoints)
        except (OSError, ValueError) as exc:
            raise click.UsageError(f"--waypoints {waypoints}: {exc}") from None
    try:
        settings = FollowSettings(
            square_leg_m=square_leg,
            waypoints=points,
            order=order,
            speed=speed,
            robot=robot,
            realtime=realtime,
            sim=run.sim,
            output=run.output_path("follow"),
            viewer=run.viewer,
            live_filter=run.live_filter,
            driver=driver_config,
        )
    except PlanError as exc:
        raise click.UsageError(str(exc)) from None
    drive_and_tell(lambda report, status: run_follow(settings, report=report, status=status), describe_outcome)

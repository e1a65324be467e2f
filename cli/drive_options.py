"""Options of the commands that run the driver loop (teleop, drive, localize): the command gets
``driver_config: DriverConfig``."""

from __future__ import annotations

import click

from rollo.cli.options import option_group
from rollo.robot.driver import DEFAULT_EM_S, DEFAULT_RATE_HZ, DriverConfig


def _driver_config(rate: float, em: float) -> DriverConfig:
    try:
        return DriverConfig(rate_hz=rate, em_s=em)
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None


driver_options = option_group(
    "driver_config",
    [
        click.option("--rate", type=float, default=DEFAULT_RATE_HZ, show_default=True, help="Driver tick rate (Hz)."),
        click.option(
            "--em",
            type=float,
            default=DEFAULT_EM_S,
            show_default=True,
            help="Emergency watchdog: stop (10 stop datagrams) when no command came for this many seconds;"
            " negative: stop and exit with an error.",
        ),
    ],
    _driver_config,
)

"""Options of the commands that run the driver loop (teleop, drive)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

import click

from rollo.driver import DEFAULT_EM_S, DEFAULT_RATE_HZ, DriverConfig

F = TypeVar("F", bound=Callable[..., Any])


def driver_options(func: F) -> F:
    func = click.option(
        "--em",
        type=float,
        default=DEFAULT_EM_S,
        show_default=True,
        help="Emergency watchdog: stop (10 stop datagrams) when no command came for this many seconds;"
        " negative: stop and exit with an error.",
    )(func)
    return click.option(
        "--rate", type=float, default=DEFAULT_RATE_HZ, show_default=True, help="Driver tick rate (Hz)."
    )(func)


def driver_config(params: dict[str, Any]) -> DriverConfig:
    try:
        return DriverConfig(rate_hz=params["rate"], em_s=params["em"])
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None

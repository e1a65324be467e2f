"""Small option parsers shared by the commands: no imports beyond click and the output-file
checks, so that a command that needs only these (``rollo replay``, ``eval``) does not load the
live-run machinery."""

from __future__ import annotations

import math
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import Any, TypeVar

import click

from rollo.files import check_output, refuse_input_as_output

F = TypeVar("F", bound=Callable[..., Any])
E = TypeVar("E", bound=StrEnum)


class EnumChoice(click.Choice):  # type: ignore[type-arg]  # click ≥ 8.2 is generic, 8.1 is not
    """A choice among a StrEnum's values (``--timing seed``); the parameter is the member. The
    ``extra`` words (e.g. ``auto``) stay strings."""

    def __init__(self, enum: type[StrEnum], *extra: str) -> None:
        super().__init__([*extra, *(member.value for member in enum)])
        self.enum = enum
        self.extra = extra

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        text = super().convert(value, param, ctx)
        return text if text in self.extra else self.enum(text)


def number_pair(text: str, option: str, form: str) -> tuple[float, float]:
    """``A,B`` as two floats, or a usage error naming the option and the form."""
    try:
        first, second = (float(part) for part in text.split(","))
    except ValueError:
        raise click.BadParameter(f"expected {form}, got {text!r}", param_hint=f"'{option}'") from None
    if not (math.isfinite(first) and math.isfinite(second)):
        raise click.BadParameter(f"expected finite numbers {form}, got {text!r}", param_hint=f"'{option}'")
    return first, second


def per_axis(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[float, float, float] | None:
    """``0.1`` or ``0.1,0.1,0.05`` (x, y, θ)."""
    if value is None:
        return None
    try:
        numbers = [float(v) for v in value.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected a number or three numbers x,y,theta, got {value!r}") from None
    if len(numbers) == 1:
        numbers *= 3
    if len(numbers) != 3 or not all(0 < n < math.inf for n in numbers):
        raise click.BadParameter(f"expected one or three positive numbers, got {value!r}")
    return (numbers[0], numbers[1], numbers[2])


def gate_probability(value: float) -> float | None:
    if not 0.0 < value <= 1.0:
        raise click.BadParameter(f"must be a probability in (0, 1], got {value:g}", param_hint="'--gate'")
    return None if value == 1.0 else value


def bounded(
    low: float, high: float, unit: str
) -> Callable[[click.Context, click.Parameter, float | None], float | None]:
    """A click callback that takes a finite number in (``low``, ``high``] (``unit`` in messages)."""

    def check(ctx: click.Context, param: click.Parameter, value: float | None) -> float | None:
        if value is not None and (not math.isfinite(value) or not low < value <= high):
            raise click.BadParameter(f"must be more than {low:g} and at most {high:g} {unit}, got {value:g}")
        return value

    return check


#: The highest preprocessor rate --mocap-rate takes (Hz): mocap systems stream at up to a few
#: hundred (the driver's --rate has its own ceiling, rollo.driver.MAX_RATE_HZ).
MAX_MOCAP_RATE_HZ = 1000.0
#: The longest duration a duration option takes (s): a week.
MAX_DURATION_S = 7 * 24 * 3600.0
positive_rate = bounded(0.0, MAX_MOCAP_RATE_HZ, "Hz")
positive_seconds = bounded(0.0, MAX_DURATION_S, "s")
#: A seed of numpy's generators.
SEED = click.IntRange(0, 2**32 - 1)


def mocap_rate_option(help_text: str, dest: str = "mocap_rate") -> Callable[[F], F]:
    """``--mocap-rate HZ``: the preprocessor's rate, positive, its default from the preprocessor
    (imported here, when a command that takes the option is built)."""
    from rollo.mocap.preprocess import DEFAULT_RATE_HZ

    return click.option(
        "--mocap-rate",
        dest,
        type=float,
        default=DEFAULT_RATE_HZ,
        show_default=True,
        callback=positive_rate,
        help=help_text,
    )


def overwrite_option(func: F) -> F:
    return click.option(
        "--overwrite",
        is_flag=True,
        help="Replace output files that exist (without it an existing file is kept and the run refused).",
    )(func)


def new_output(path: Path, overwrite: bool, *, suffix: str | None = ".rrd", inputs: tuple[Path, ...] = ()) -> Path:
    """An output the run may write: refused before anything runs if it is one of the ``inputs``,
    exists (no --overwrite) or cannot be written. Nothing is touched: outputs are written beside
    and renamed at the end."""
    refuse_input_as_output(path, *inputs)
    return check_output(path, overwrite=overwrite, suffix=suffix)

"""``rollo replay``: re-run the filter on recorded data."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from rollo.replay import FORMATS, INITS, TIMINGS, ReplaySettings, run_replay


def _per_axis(ctx: click.Context, param: click.Parameter, value: str | None) -> tuple[float, float, float] | None:
    """``0.1`` or ``0.1,0.1,0.05`` (x, y, θ)."""
    if value is None:
        return None
    try:
        numbers = [float(v) for v in value.split(",")]
    except ValueError:
        raise click.BadParameter(f"expected a number or three numbers x,y,theta, got {value!r}") from None
    if len(numbers) == 1:
        numbers *= 3
    if len(numbers) != 3 or not all(n > 0 for n in numbers):
        raise click.BadParameter(f"expected one or three positive numbers, got {value!r}")
    return (numbers[0], numbers[1], numbers[2])


def _phase(ctx: click.Context, param: click.Parameter, value: str) -> float | None:
    if value == "auto":
        return None
    try:
        phase = float(value)
    except ValueError:
        raise click.BadParameter(f"expected seconds or 'auto', got {value!r}") from None
    if not 0.0 <= phase < 1.0:
        raise click.BadParameter(f"expected a delay in [0, 1) s, got {phase:g}")
    return phase


@click.command()
@click.argument("input_path", metavar="INPUT", type=click.Path(exists=True, dir_okay=False, path_type=Path))
@click.option("--format", "input_format", type=click.Choice(FORMATS), default="rollo-ekf-run", show_default=True)
@click.option("--timing", type=click.Choice(TIMINGS), default="seed", show_default=True, help="Timing policy.")
@click.option(
    "--q",
    "q",
    callback=_per_axis,
    help="Process noise std, one value or x,y,theta [default: from the file name, else 0.1].",
)
@click.option("--r", "r", callback=_per_axis, help="Measurement noise std, one value or x,y,theta [default: as --q].")
@click.option(
    "--init",
    type=click.Choice(INITS),
    default="logged",
    show_default=True,
    help="logged: start at the first logged estimate with the steady-state covariance; first: the original's start.",
)
@click.option(
    "--loop-phase",
    default="auto",
    show_default=True,
    callback=_phase,
    help="Delay (s) of the original's filter loop after each wheel-speed stamp, or auto.",
)
@click.option(
    "--meas-offset", type=float, default=0.0, show_default=True, help="Shift of the measurement time base (s)."
)
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None, help="Recording to write (.rrd)."
)
@click.option(
    "--tum",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the estimate as a TUM trajectory.",
)
@click.option("--k-sigma", type=float, default=2.0, show_default=True, help="Size of the drawn covariance ellipse.")
def replay(**params: Any) -> None:
    """Re-run the filter on recorded data and compare it with the logged estimate.

    INPUT is one of the original's EKF runs (ekf_runs_280216/*.csv): wheel speeds are worked back
    from its odom series, q and r come from its name.
    """
    settings = ReplaySettings(
        input=params["input_path"],
        format=params["input_format"],
        timing=params["timing"],
        q=params["q"],
        r=params["r"],
        init=params["init"],
        loop_phase_s=params["loop_phase"],
        meas_offset_s=params["meas_offset"],
        output=params["output"],
        tum=params["tum"],
        k_sigma=params["k_sigma"],
    )
    outcome = run_replay(settings, report=click.echo)
    if outcome.output is not None:
        click.echo(f"recording: {outcome.output}")
    if outcome.tum is not None:
        click.echo(f"estimate (TUM): {outcome.tum}")

"""Small option parsers shared by the commands: no imports beyond click and the output-file
checks, so that a command that needs only these (``rollo replay``, ``eval``) does not load the
live-run machinery.

:func:`option_group` turns a group of options into one typed value (a ``SimConfig``, a
``DriverConfig``…) built by a typed function before the command runs: the command's own
parameters are typed, and every mode is checked once, by its ``ParamType``."""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import replace
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from rollo.io.files import check_output, refuse_input_as_output

if TYPE_CHECKING:
    from rollo.io.link import Endpoint
    from rollo.run.many import Cluster

T = TypeVar("T")
F = TypeVar("F", bound=Callable[..., Any])
E = TypeVar("E", bound=StrEnum)


class EnumChoice(click.Choice[str]):
    """A choice among a StrEnum's values (``--timing seed``); the parameter is the member. The
    ``extra`` words (e.g. ``auto``) stay strings."""

    def __init__(self, enum: type[StrEnum], *extra: str) -> None:
        super().__init__([*extra, *(member.value for member in enum)])
        self.enum = enum
        self.extra = extra

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        text = super().convert(value, param, ctx)
        return text if text in self.extra else self.enum(text)


Decorator = Callable[[Callable[..., Any]], Callable[..., Any]]


def collect(name: str, fields: Sequence[str], build: Callable[..., Any]) -> Callable[[F], F]:
    """Hand a command ``name=build(**values of fields)`` in place of those parameters (values that
    option groups built already, e.g. the ``RunOptions`` of every command that drives Rollo)."""

    def decorate(func: F) -> F:
        @functools.wraps(func)
        def command(**kwargs: Any) -> Any:
            kwargs[name] = build(**{field: kwargs.pop(field) for field in fields})
            return func(**kwargs)

        return command  # type: ignore[return-value]  # the same command, its parameters collected

    return decorate


def option_group(name: str, options: Sequence[Decorator], build: Callable[..., Any]) -> Callable[[F], F]:
    """Add ``options`` to a command and hand it ``name=build(**their values)`` in their place."""
    dests = [_dest(option) for option in options]

    def decorate(func: F) -> F:
        decorated: Callable[..., Any] = collect(name, dests, build)(func)
        for option in reversed(options):
            decorated = option(decorated)
        return decorated  # type: ignore[return-value]  # the same command, its group's options added

    return decorate


def _dest(option: Decorator) -> str:
    """The parameter name an option decorator gives the command."""

    def probe() -> None: ...

    params = getattr(option(probe), "__click_params__")  # noqa: B009 - click's own attribute
    name: str = params[-1].name
    return name


class NumberPair(click.ParamType[tuple[float, float]]):
    """``A,B`` as two finite floats; ``form`` names them in errors (``M,DEG``)."""

    name = "pair"

    def __init__(self, form: str) -> None:
        self.form = form

    def get_metavar(self, param: click.Parameter, ctx: click.Context | None = None) -> str:
        return self.form

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> tuple[float, float]:
        if isinstance(value, tuple):
            return value
        try:
            first, second = (float(part) for part in str(value).split(","))
        except ValueError:
            self.fail(f"expected {self.form}, got {value!r}", param, ctx)
        if not (math.isfinite(first) and math.isfinite(second)):
            self.fail(f"expected finite numbers {self.form}, got {value!r}", param, ctx)
        return first, second


class PerAxis(click.ParamType[tuple[float, float, float]]):
    """``0.1`` or ``0.1,0.1,0.05``: one positive value for x, y, θ, or one each."""

    name = "x[,y,theta]"

    def convert(
        self, value: Any, param: click.Parameter | None, ctx: click.Context | None
    ) -> tuple[float, float, float]:
        if isinstance(value, tuple):
            return value
        try:
            numbers = [float(v) for v in str(value).split(",")]
        except ValueError:
            self.fail(f"expected a number or three numbers x,y,theta, got {value!r}", param, ctx)
        if len(numbers) == 1:
            numbers *= 3
        from rollo.filter.model import MAX_NOISE_STD, usable_std

        if len(numbers) != 3 or not all(usable_std(n) for n in numbers):
            self.fail(f"expected one or three positive numbers at most {MAX_NOISE_STD:g}, got {value!r}", param, ctx)
        return (numbers[0], numbers[1], numbers[2])


PER_AXIS = PerAxis()


def display_available() -> bool:
    """True when a viewer window can be opened here."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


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


def endpoint_syntax(
    listening: bool = False,
) -> Callable[[click.Context, click.Parameter, str | None], str | None]:
    """A click callback that refuses a HOST[:PORT] that does not parse (a port of 70000, a
    missing ']') as a usage error, before anything runs; the command parses it again."""
    from rollo.errors import EndpointError
    from rollo.io.link import parse_endpoint

    def check(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
        if value is not None:
            try:
                parse_endpoint(value, 1, listening=listening)
            except EndpointError as exc:
                raise click.BadParameter(str(exc)) from None
        return value

    return check


def renamed_option(old: str, new: str, dest: str, type_: click.ParamType[Any]) -> Callable[[F], F]:
    """The old spelling ``old`` of an option now called ``new`` (``dest``), kept for one release:
    hidden from --help, it says on stderr that it was renamed, and its value is the new option's
    (see :func:`renamed_value`). Giving both is a usage error."""

    def callback(ctx: click.Context, param: click.Parameter, value: object) -> None:
        if value is None:
            return
        click.echo(f"{ctx.command_path}: {old} is now {new} (the old name goes in the next release)", err=True)
        ctx.meta.setdefault(_RENAMED, {})[dest] = (old, value)

    name = f"renamed_{dest}"  # its own parameter name: the new option may keep the old one's
    return click.option(old, name, type=type_, default=None, hidden=True, expose_value=False, callback=callback)


def renamed_value(ctx: click.Context, dest: str, new: str, value: T | None, default: T) -> T:
    """The value of a renamed option: the new spelling's, else the old one's, else ``default``."""
    old = ctx.meta.get(_RENAMED, {}).get(dest)
    if old is None:
        return default if value is None else value
    if value is not None:
        raise click.UsageError(f"give {new} or {old[0]}, not both ({old[0]} is its old name)")
    return old[1]  # type: ignore[no-any-return]


_RENAMED = "rollo.renamed"


def rrd_path(ctx: click.Context, param: click.Parameter, value: Path | None) -> Path | None:
    """A recording's path ends in .rrd: anything else is a usage error, before anything runs."""
    if value is not None and value.suffix != ".rrd":
        raise click.BadParameter(f"a recording ends in .rrd, not {str(value)!r}")
    return value


#: The highest preprocessor rate --mocap-rate takes (Hz): mocap systems stream at up to a few
#: hundred (the driver's --rate has its own ceiling, rollo.robot.driver.MAX_RATE_HZ).
MAX_MOCAP_RATE_HZ = 1000.0
#: The longest duration a duration option takes (s): a week.
MAX_DURATION_S = 7 * 24 * 3600.0
positive_rate = bounded(0.0, MAX_MOCAP_RATE_HZ, "Hz")
positive_seconds = bounded(0.0, MAX_DURATION_S, "s")
#: A seed of numpy's generators.
SEED = click.IntRange(0, 2**32 - 1)


def mocap_rate_option(help_text: str, dest: str = "mocap_rate", *, stated: bool = False) -> Callable[[F], F]:
    """``--mocap-rate HZ``: the preprocessor's rate, positive, its default from the preprocessor
    (imported here, when a command that takes the option is built); ``stated``: no default (None
    when not given: the help says what then)."""
    from rollo.mocap.preprocess import DEFAULT_RATE_HZ

    return click.option(
        "--mocap-rate",
        dest,
        type=float,
        default=None if stated else DEFAULT_RATE_HZ,
        show_default=not stated,
        callback=positive_rate,
        help=help_text,
    )


def workers_options(verb: str, what: str = "Several recordings", default: str = "the cores") -> Callable[[F], F]:
    """``--jobs N`` and ``--scheduler tcp://HOST:PORT`` of a command that takes many recordings
    (``verb``: "check", "evaluate"), as ``jobs`` and ``scheduler``; see :func:`workers`."""

    def add(func: F) -> F:
        func = click.option(
            "--cluster-timeout",
            type=float,
            default=None,
            metavar="SECONDS",
            help="With --scheduler: give up when the cluster has had no worker for this long [default: 60].",
        )(func)
        func = click.option(
            "--scheduler",
            metavar="tcp://HOST:PORT",
            default=None,
            help=f"{what}: {verb} on this Dask cluster (its workers must see the recordings at the same paths).",
        )(func)
        return click.option(
            "--jobs",
            "-j",
            type=click.IntRange(1, 256),
            default=None,
            help=f"{what}: {verb} on this many local processes [default: {default}].",
        )(func)

    return add


def workers(
    jobs: int | None, scheduler: str | None, cluster_timeout: float | None, default: int | None = None
) -> tuple[int, Cluster | None]:
    """The local processes (``default``, else the cores, when not given) and the Dask cluster
    to use (one or the other), checked; the cluster says on stderr what it waits for."""
    from rollo.run.many import DEFAULT_NO_WORKER_S, Cluster, SchedulerError, default_jobs

    if jobs is not None and scheduler is not None:
        raise click.UsageError("give --jobs or --scheduler, not both")
    if cluster_timeout is not None and scheduler is None:
        raise click.UsageError("--cluster-timeout needs --scheduler")
    if scheduler is None:
        return jobs or default or default_jobs(), None
    try:
        cluster = Cluster(scheduler, DEFAULT_NO_WORKER_S if cluster_timeout is None else cluster_timeout)
    except SchedulerError as exc:
        raise click.UsageError(str(exc)) from None
    return jobs or default or default_jobs(), replace(cluster, tell=lambda line: click.echo(line, err=True))


def params_option(help_text: str) -> Callable[[F], F]:
    """``--params FILE``: fitted odometry and noise (``rollo calibrate -o FILE``); the command's
    filter is :func:`rollo.filter.params.filter_config` of it and the user's other options."""
    return click.option(
        "--params",
        "params_file",
        type=click.Path(exists=True, dir_okay=False, path_type=Path),
        default=None,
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
    from rollo.io.claim import claim_output

    refuse_input_as_output(path, *inputs)
    checked = check_output(path, overwrite=overwrite, suffix=suffix)
    claim_output(checked)  # two rollos never write one output at once
    return checked


def _serve_web_address(ctx: click.Context, param: click.Parameter, value: str | None) -> Endpoint | None:
    """``--serve-web``'s address (a usage error when it is not one); off loopback, the warning
    that anyone on that network can watch, before anything is served."""
    if value is None:
        return None
    from rollo.errors import EndpointError
    from rollo.run.web_viewer import exposure_warning, parse_serve_web

    try:
        bind = parse_serve_web(value)
    except EndpointError as exc:
        raise click.BadParameter(str(exc)) from None
    warning = exposure_warning(bind)
    if warning is not None:
        click.echo(f"rollo: {warning}", err=True)
    return bind


def serve_web_option(help_text: str) -> Decorator:
    """``--serve-web [HOST:]PORT``, the command's parameter an :class:`Endpoint` (or None)."""
    return click.option("--serve-web", metavar="[HOST:]PORT", default=None, callback=_serve_web_address, help=help_text)


#: ``--serve-web`` of a command that writes its recording at once (replay, eval): what it wrote,
#: served to any browser once written.
serve_written_option = serve_web_option(
    "Then serve the recording written to any browser (Rerun's web viewer on PORT, the stream on PORT+1;"
    " 0: any free ports) with its blueprint, until Ctrl-C. Loopback unless HOST names another address."
)

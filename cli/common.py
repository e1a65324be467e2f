"""What the commands that drive Rollo share: the simulator, the viewer, the live filter and the
recording's name, each a group of options that becomes one typed value.

Only light modules are imported here; what a run needs (Rerun, the filter kernels) is imported
when the command runs, so ``--help`` and usage errors stay fast.
"""

from __future__ import annotations

import math
import socket
import sys
import threading
import urllib.parse
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeVar

import click

from rollo.cli.options import (
    PER_AXIS,
    SEED,
    EnumChoice,
    F,
    NumberPair,
    collect,
    display_available,
    gate_probability,
    mocap_rate_option,
    new_output,
    option_group,
    overwrite_option,
    params_option,
    renamed_option,
    renamed_value,
    rrd_path,
    serve_web_option,
)
from rollo.errors import RolloError
from rollo.filter.gate import DEFAULT_GATE_PROBABILITY
from rollo.filter.model import DEFAULT_NOISE_STD
from rollo.io.files import default_output
from rollo.mocap.client import SIM_SOURCE, UpAxis
from rollo.mocap.natnet import check_multicast_group
from rollo.robot.safety import raise_if_signalled
from rollo.sim.robot import (
    DEFAULT_MOCAP_HEADING_NOISE_DEG,
    DEFAULT_MOCAP_POSITION_NOISE_M,
    DEFAULT_MOCAP_RATE_HZ,
    DEFAULT_WHEEL_NOISE,
    SimConfig,
)

if TYPE_CHECKING:
    from rollo.io.link import Endpoint
    from rollo.run.recording import ViewerOptions
    from rollo.run.target import LiveFilterSettings
    from rollo.run.web_viewer import Served


def _sim_config(
    seed: int | None,
    radius_ratio: float,
    axle_length: float | None,
    wheel_noise: float,
    mocap_noise: float,
    mocap_heading_noise: float,
    mocap_dropout: float,
    mocap_latency: float,
    mocap_outage: tuple[float, float] | None,
    mocap_rate: float,
    natnet_multicast: str | None,
) -> SimConfig:
    """The simulated robot and its mocap; bad values are usage errors."""
    extra = {} if axle_length is None else {"axle_length_m": axle_length}
    seed = renamed_value(click.get_current_context(), "seed", "--sim-seed", seed, 0)  # or its old --seed
    try:
        return SimConfig(
            seed=seed,
            radius_ratio=radius_ratio,
            wheel_noise=wheel_noise,
            mocap_position_noise_m=mocap_noise,
            mocap_heading_noise_rad=math.radians(mocap_heading_noise),
            mocap_dropout=mocap_dropout,
            mocap_latency_s=mocap_latency,
            mocap_rate_hz=mocap_rate,
            mocap_outage=mocap_outage,
            natnet_multicast=None if natnet_multicast is None else check_multicast_group(natnet_multicast),
            **extra,
        )
    except ValueError as exc:
        raise click.UsageError(str(exc)) from None


#: Options that shape the simulated robot and its mocap: the command gets ``sim: SimConfig``.
_sim_group = option_group(
    "sim",
    [
        click.option("--sim-seed", "seed", type=SEED, default=None, help="Seed of the simulator's noise [default: 0]."),
        click.option(
            "--radius-ratio",
            type=float,
            default=1.0,
            show_default=True,
            help="Systematic error E_d: right/left wheel radius ratio of the simulated robot.",
        ),
        click.option(
            "--axle-length",
            type=float,
            default=None,
            help="Effective axle length of the simulated robot in metres [default: nominal 0.0205].",
        ),
        click.option(
            "--wheel-noise",
            type=float,
            default=DEFAULT_WHEEL_NOISE,
            show_default=True,
            help="Relative std of each wheel's speed, drawn every 1/120 s.",
        ),
        click.option(
            "--mocap-noise",
            type=float,
            default=DEFAULT_MOCAP_POSITION_NOISE_M,
            show_default=True,
            help="Mocap position noise std (m).",
        ),
        click.option(
            "--mocap-heading-noise",
            type=float,
            default=DEFAULT_MOCAP_HEADING_NOISE_DEG,
            show_default=True,
            help="Mocap heading noise std (degrees).",
        ),
        click.option(
            "--mocap-dropout",
            type=float,
            default=0.0,
            show_default=True,
            help="Fraction of mocap samples lost, in bursts of about 0.25 s.",
        ),
        click.option("--mocap-latency", type=float, default=0.0, show_default=True, help="Mocap delivery latency (s)."),
        click.option(
            "--mocap-outage",
            type=NumberPair("START,LENGTH"),
            default=None,
            help="Mocap untracked from START for LENGTH seconds after the simulator starts.",
        ),
        click.option(
            "--natnet-multicast",
            metavar="GROUP",
            default=None,
            help="The NatNet stand-in streams frames to this multicast group at its data port, as Motive's"
            " default (239.255.42.99), out of the loopback interface only [default: unicast].",
        ),
        click.option(
            "--sim-mocap-rate",
            "mocap_rate",
            type=float,
            default=DEFAULT_MOCAP_RATE_HZ,
            show_default=True,
            help="Rate of the simulated mocap (Hz); also the simulator's integration grid.",
        ),
    ],
    _sim_config,
)


def sim_options(func: F) -> F:
    """The simulator's options (:data:`_sim_group`) and ``--seed``, the old name of ``--sim-seed``."""
    return renamed_option("--seed", "--sim-seed", "seed", SEED)(_sim_group(func))


def _viewer(view: bool, connect_url: str | None, serve_web: Endpoint | None) -> ViewerOptions:
    from rollo.blueprints import blueprint_for
    from rollo.run.recording import ViewerOptions

    if view and not display_available():
        raise click.UsageError(
            "--view needs a display (DISPLAY or WAYLAND_DISPLAY); use --serve-web PORT, --connect URL or rollo view"
        )
    if connect_url is not None and serve_web is not None:
        raise click.UsageError("--connect and --serve-web both name the viewer's stream: give one")
    if connect_url is not None:
        check_viewer(connect_url)
    if serve_web is None:
        return ViewerOptions(spawn=view, connect_url=connect_url, blueprint=blueprint_for)
    from rollo.blueprints import BLUEPRINTS, rbl_file

    # a viewer that opens the page after the run started gets the stream but not the blueprint
    # the run sent at its start: the server holds each kind's (a .rbl applies to its own kind)
    shipped = tuple(rbl for application_id in BLUEPRINTS if (rbl := rbl_file(application_id)).is_file())
    return ViewerOptions(
        spawn=view, blueprint=blueprint_for, serve_web=serve_web, serve_blueprints=shipped, told=_tell_web
    )


def _tell_web(line: str) -> None:
    click.echo(f"rollo: {line}", err=True)


def serve_recordings(bind: Endpoint, recordings: Sequence[Path]) -> Served:
    """Serve written recordings, with their blueprint as ``rollo view`` opens them, at ``bind``
    for this command; its URL printed."""
    from rollo.cli.view import viewer_files
    from rollo.run.web_viewer import start_serving

    served = start_serving(bind, viewer_files(list(recordings)))
    _tell_web(f"web viewer at {served.url}")
    return served


#: Where the recording is shown besides its file, and its layout: ``viewer: ViewerOptions``.
viewer_options = option_group(
    "viewer",
    [
        click.option("--view", is_flag=True, help="Also spawn a Rerun viewer and stream to it live (needs a display)."),
        click.option(
            "--connect",
            "connect_url",
            metavar="URL",
            default=None,
            help="Also stream live to a running viewer, e.g. rerun+http://127.0.0.1:9876/proxy.",
        ),
        serve_web_option(
            "Also serve Rerun's web viewer on PORT (the stream on PORT+1; 0: any free ports) and stream the"
            " run to it live: open the printed URL in any browser. Loopback unless HOST names another address;"
            " after a run ends it serves until Ctrl-C."
        ),
    ],
    _viewer,
)

#: How long a viewer named with --connect has to answer (s).
VIEWER_CONNECT_TIMEOUT_S = 2.0


def check_viewer(url: str) -> None:
    """A viewer that is not there is a one-line error now, not a run that hangs at its end."""
    parsed = urllib.parse.urlsplit(url.replace("rerun+", "", 1))
    if parsed.scheme not in ("http", "https") or parsed.hostname is None:
        raise click.BadParameter(f"expected rerun+http://HOST:PORT/proxy, got {url!r}", param_hint="'--connect'")
    try:
        port = parsed.port or (443 if parsed.scheme == "https" else 80)
    except ValueError:
        raise click.BadParameter(f"bad port in {url!r}", param_hint="'--connect'") from None
    try:
        socket.create_connection((parsed.hostname, port), timeout=VIEWER_CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise RolloError(f"no viewer at {url}: {exc.strerror or exc}") from None


def output_option(func: F) -> F:
    """``-o/--output PATH`` (None: the command's default name) and ``--overwrite``."""
    func = overwrite_option(func)
    return click.option(
        "-o",
        "--output",
        type=click.Path(dir_okay=False, path_type=Path),
        default=None,
        callback=rrd_path,
        help="Recording to write (.rrd; a .rbl blueprint goes beside it) [default: rollo-<command>-<time>.rrd].",
    )(func)


def live_output() -> None:
    """A command that drives prints from the loop that runs the driver's tick: from now on its
    output is queued for a thread of its own (:mod:`rollo.io.console`), so a stopped terminal or an
    unread pipe can never hold the robot on its last command."""
    from rollo.io import console

    console.install()


class StatusLine:
    """One status line redrawn in place on a terminal; elsewhere (a log, a pipe) a line is
    printed only when the part before the first " | " changes (for the square test: the step),
    and :meth:`end` prints the last one, so a log ends on the final count."""

    def __init__(self) -> None:
        self._last_topic: str | None = None
        self._last_text: str | None = None  # the newest status
        self._printed: str | None = None  # the newest printed off a terminal

    def __call__(self, text: str) -> None:
        if threading.current_thread() is threading.main_thread():
            # a Ctrl-C whose Interrupted Python dropped (it landed in a __del__) ends a long
            # command at its next step, not after it (rollo.robot.safety latches it)
            raise_if_signalled()
        self._last_text = text
        if sys.stderr.isatty():
            sys.stderr.write("\r\x1b[2K" + text)
            sys.stderr.flush()
            return
        topic = text.split(" | ", 1)[0]
        if topic != self._last_topic:
            self._last_topic = topic
            self._printed = text
            print(text, file=sys.stderr, flush=True)

    def end(self, *, final_count: bool = True) -> None:
        """The line cleared on a terminal; elsewhere the newest status, if it was not printed
        (``final_count``: a count's last value; a square's time left is not worth a line)."""
        if sys.stderr.isatty():
            sys.stderr.write("\r\x1b[2K")
            sys.stderr.flush()
        elif final_count and self._last_text is not None and self._last_text != self._printed:
            self._printed = self._last_text
            print(self._last_text, file=sys.stderr, flush=True)


class _DrivenOutcome(Protocol):
    @property
    def interrupted(self) -> str | None: ...


Outcome = TypeVar("Outcome", bound=_DrivenOutcome)


def drive_and_tell(
    run: Callable[[Callable[[str], None], StatusLine], Outcome], lines: Callable[[Outcome], Iterable[str]]
) -> None:
    """A command that drives: its output queued (:func:`live_output`), ``run(report, status)``
    with the status line ended whatever happens, then the outcome's ``lines`` on stdout; exit
    code 130 after an interruption (the recording is kept)."""
    live_output()
    status = StatusLine()
    try:
        outcome = run(lambda line: click.echo(line, err=True), status)
    finally:
        status.end(final_count=False)
    for line in lines(outcome):
        click.echo(line)
    if outcome.interrupted is not None:
        raise click.exceptions.Exit(130)


def _live_filter(
    filter_q: tuple[float, float, float] | None,
    filter_r: tuple[float, float, float] | None,
    gate: float,
    filter_mocap_rate: float,
    mocap_yaw_offset: float,
    params_file: Path | None,
    mocap_source: str,
    rigid_body: str | None,
    mocap_multicast: str | None,
    mocap_interface: str | None,
    up_axis: UpAxis | None,
    publish: str | None,
) -> LiveFilterSettings:
    from rollo.filter.params import Params, filter_config, read_params
    from rollo.run.target import LiveFilterSettings

    fitted = read_params(params_file) if params_file is not None else Params()
    from rollo.errors import EndpointError
    from rollo.mocap.client import MocapError, mocap_settings
    from rollo.publish.udp import parse_publish_url

    try:
        mocap = mocap_settings(
            mocap_source,
            rigid_body=rigid_body,
            multicast_group=mocap_multicast,
            interface=mocap_interface,
            up_axis=up_axis,
        )
        published = None if publish is None else parse_publish_url(publish)
    except (MocapError, EndpointError) as exc:
        raise click.UsageError(str(exc)) from None
    return LiveFilterSettings(
        filter_config(fitted, q=filter_q, r=filter_r, gate_probability=gate_probability(gate)),
        filter_mocap_rate,
        math.radians(mocap_yaw_offset) + fitted.odometry.heading_offset_rad,
        mocap,
        fitted.odometry,
        noise_given=filter_q is not None or filter_r is not None or params_file is not None,
        publish=published,
    )


#: Options of the live filter (square, teleop, drive, localize): ``live_filter: LiveFilterSettings``.
live_filter_options = option_group(
    "live_filter",
    [
        click.option(
            "--q",
            "filter_q",
            type=PER_AXIS,
            help="Process noise std, one value or x,y,theta [default: --params', else on the built-in simulator"
            f" its own noise model's, else {DEFAULT_NOISE_STD:g}].",
        ),
        click.option(
            "--r",
            "filter_r",
            type=PER_AXIS,
            help="Measurement noise std, one value or x,y,theta [default: --params', else on the built-in"
            f" simulator its mocap noise, else {DEFAULT_NOISE_STD:g}].",
        ),
        click.option(
            "--gate",
            type=float,
            default=DEFAULT_GATE_PROBABILITY,
            show_default=True,
            help="χ² innovation gate as a probability; 1 turns it off.",
        ),
        mocap_rate_option("Preprocessor rate (Hz).", "filter_mocap_rate"),
        click.option(
            "--mocap-yaw-offset", type=float, default=0.0, show_default=True, help="Added to mocap headings (degrees)."
        ),
        params_option("Fitted odometry and noise parameters (rollo calibrate -o FILE); --q/--r still win."),
        click.option(
            "--mocap",
            "mocap_source",
            metavar="sim|natnet://HOST[:PORT]",
            default=SIM_SOURCE,
            show_default=True,
            help="Where the poses come from: the built-in simulator's mocap (served over NatNet on loopback), or"
            " OptiTrack Motive's NatNet stream (command port 1510 by default).",
        ),
        click.option(
            "--rigid-body",
            metavar="ID|NAME",
            default=None,
            help="The robot's rigid body in the NatNet stream [default: the only one there].",
        ),
        click.option(
            "--multicast",
            "mocap_multicast",
            metavar="GROUP",
            default=None,
            help="Join this multicast group for NatNet frames (e.g. 239.255.42.99) [default: unicast, no group].",
        ),
        click.option(
            "--interface",
            "mocap_interface",
            metavar="ADDR",
            default=None,
            help="Local address for NatNet [default: the one the route to the server uses].",
        ),
        click.option(
            "--up-axis",
            type=EnumChoice(UpAxis),
            default=None,
            help="Motive's up axis (Y is its default; the floor pose is then x, -z, yaw about Y) [default: y].",
        ),
        click.option(
            "--publish",
            metavar="udp://HOST:PORT",
            default=None,
            help="Send every estimate as a datagram to HOST:PORT (docs/publish.md); udp://:PORT is loopback."
            " Nothing leaves the machine unless HOST names another [default: not sent].",
        ),
    ],
    _live_filter,
)


@dataclass(frozen=True, slots=True)
class RunOptions:
    """What every command that drives Rollo takes besides its own options."""

    output: Path | None  # None: the command's default name
    overwrite: bool
    viewer: ViewerOptions
    sim: SimConfig
    live_filter: LiveFilterSettings

    def output_path(self, kind: str) -> Path:
        """The recording to write, checked now (``rollo-KIND-TIME.rrd`` unless ``-o``)."""
        return new_output(self.output or default_output(kind), self.overwrite)


def run_options(func: F) -> F:
    """The recording (``-o``, ``--overwrite``), the viewer, the simulator and the live filter, as
    one ``run: RunOptions``."""
    func = collect("run", ("output", "overwrite", "viewer", "sim", "live_filter"), RunOptions)(func)
    for option in (live_filter_options, sim_options, viewer_options, output_option):
        func = option(func)
    return func

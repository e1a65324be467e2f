"""``rollo replay``: re-run the filter on recorded data."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import click

from rollo.cli.main import summary
from rollo.cli.options import (
    PER_AXIS,
    SEED,
    EnumChoice,
    NumberPair,
    gate_probability,
    mocap_rate_option,
    new_output,
    overwrite_option,
    params_option,
    renamed_option,
    renamed_value,
    rrd_path,
    serve_written_option,
)
from rollo.filter.gate import DEFAULT_GATE_PROBABILITY
from rollo.filter.types import Init, QMode, Timing
from rollo.formats.inputs import BagTopics, InputFormat, detect_format
from rollo.formats.mrclam import ROBOT_IDS
from rollo.mocap.preprocess import DEFAULT_SAMPLESIZE, PreprocessMode

if TYPE_CHECKING:
    import rerun.blueprint as rrb

    from rollo.io.link import Endpoint


def _frames(value: str | None) -> tuple[str, str] | None:
    """``--tf PARENT:CHILD`` as the two frame ids."""
    if value is None:
        return None
    parent, _, child = value.partition(":")
    if not parent or not child:
        raise click.BadParameter(f"expected PARENT:CHILD, got {value!r}", param_hint="--tf")
    return parent.lstrip("/"), child.lstrip("/")


def _blueprint(
    application_id: str, framing: tuple[float, float, float] | None, drawn: frozenset[str] | None
) -> rrb.Blueprint | None:
    """The recording's layout; Rerun imported only now (after the replay forked its filter)."""
    from rollo.blueprints import blueprint_for

    return blueprint_for(application_id, framing, drawn)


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


@click.command(short_help=summary("replay"))
@click.argument("input_path", metavar="INPUT", type=click.Path(exists=True, path_type=Path))
@click.option("--list", "list_topics", is_flag=True, help="rosbag: print the bag's topics and types, and stop.")
@click.option(
    "--control",
    metavar="TOPIC",
    default=None,
    help="rosbag: the control, Twist or TwistStamped command velocities or Odometry's twist.",
)
@click.option(
    "--pose",
    metavar="TOPIC",
    default=None,
    help="rosbag: the measurements, PoseStamped, PoseWithCovarianceStamped (its covariance is R), Odometry or"
    " TFMessage (with --tf).",
)
@click.option("--truth", metavar="TOPIC", default=None, help="rosbag: the truth to compare with (a pose topic).")
@click.option(
    "--tf",
    "tf_frames",
    metavar="PARENT:CHILD",
    default=None,
    help="rosbag: the transform of a TFMessage topic to read (e.g. odom:base_link).",
)
@click.option(
    "--format",
    "input_format",
    type=EnumChoice(InputFormat, "auto"),
    default="auto",
    show_default=True,
    help="The input's format; auto: from its content (a folder is MRCLAM).",
)
@click.option(
    "--timing",
    type=EnumChoice(Timing),
    default=Timing.ORDERED.value,
    show_default=True,
    help="ordered: each measurement at its own stamp, with the fixes; seed: the original's policy, as it was.",
)
@click.option(
    "--q",
    "q",
    type=PER_AXIS,
    help="Process noise std, one value or x,y,theta [default: the --params file's, else from the file name, else 0.1].",
)
@click.option(
    "--r",
    "r",
    type=PER_AXIS,
    help="Measurement noise std, one value or x,y,theta [default: the --params file's, else from the file name,"
    " else 0.1].",
)
@click.option(
    "--init",
    type=EnumChoice(Init),
    default=None,
    help="logged: start at the first logged estimate with the steady-state covariance; first: at the first"
    " measurement, P0 = I [default: logged for rollo-ekf-run, else first].",
)
@click.option(
    "--loop-phase",
    default="auto",
    show_default=True,
    callback=_phase,
    help="Delay (s) of the original's filter loop after each wheel-speed stamp, or auto.",
)
@click.option("--meas-offset", type=float, default=None, help="Shift of the measurement time base (s) [default: 0].")
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    callback=rrd_path,
    help="Recording to write (.rrd).",
)
@click.option(
    "--tum",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the estimate as a TUM trajectory.",
)
@click.option("--k-sigma", type=float, default=2.0, show_default=True, help="Size of the drawn covariance ellipse.")
@click.option(
    "--smooth",
    is_flag=True,
    help="Also run a Rauch–Tung–Striebel smoother over the run (ordered timing): recorded beside the filter,"
    " scored by rollo eval, and what --tum writes.",
)
@click.option(
    "--gate",
    type=float,
    default=DEFAULT_GATE_PROBABILITY,
    show_default=True,
    help="χ² innovation gate as a probability (ordered timing); 1 turns it off.",
)
@click.option(
    "--q-mode",
    type=EnumChoice(QMode),
    default=None,
    help="Q per odometry step or per second [default: the --params file's, else step].",
)
@mocap_rate_option(
    "Mocap rate (Hz): rrd's preprocessor, mrclam's decimated Vicon, rosbag's pose topic decimated to it"
    " (each pose keeps its covariance) [default: 25; a bag's poses at their own rate].",
    stated=True,
)
@click.option(
    "--mocap-mode",
    type=EnumChoice(PreprocessMode),
    default=None,
    help=f"Preprocessor: latest sample or mean [default: {PreprocessMode.LATEST.value}].",
)
@click.option(
    "--samplesize",
    type=click.IntRange(min=1),
    default=None,
    help=f"Samples per mean (--mocap-mode mean) [default: {DEFAULT_SAMPLESIZE}].",
)
@click.option("--mocap-yaw-offset", type=float, default=None, help="Added to mocap headings (degrees) [default: 0].")
@click.option(
    "--command",
    default=None,
    help="rollo-mocap-log: the command held through the log, e.g. forward:12/19 [default: from the file name].",
)
@click.option(
    "--robot-id",
    type=click.IntRange(ROBOT_IDS[0], ROBOT_IDS[-1]),
    default=None,
    help=f"mrclam: which robot [default: {ROBOT_IDS[0]}].",
)
@click.option(
    "--vicon-noise",
    type=NumberPair("M,DEG"),
    default=None,
    help="mrclam: std of the noise added to the decimated Vicon poses (m, degrees) [default: 0,0].",
)
@renamed_option("--mocap-noise", "--vicon-noise", "vicon_noise", NumberPair("M,DEG"))
@click.option(
    "--vicon-outage",
    type=NumberPair("EVERY,LENGTH"),
    default=None,
    help="mrclam: withhold the Vicon poses for LENGTH s centred in every EVERY s from the first odometry sample.",
)
@renamed_option("--outage", "--vicon-outage", "vicon_outage", NumberPair("EVERY,LENGTH"))
@click.option("--vicon-seed", type=SEED, default=None, help="mrclam: seed of the Vicon poses' noise [default: 0].")
@renamed_option("--seed", "--vicon-seed", "vicon_seed", SEED)
@overwrite_option
@params_option("Fitted odometry and noise parameters (rollo calibrate -o FILE); --q/--r still win.")
@serve_written_option
def replay(
    input_path: Path,
    list_topics: bool,
    control: str | None,
    pose: str | None,
    truth: str | None,
    tf_frames: str | None,
    input_format: InputFormat | str,
    timing: Timing,
    q: tuple[float, float, float] | None,
    r: tuple[float, float, float] | None,
    init: Init | None,
    loop_phase: float | None,
    meas_offset: float | None,
    output: Path | None,
    tum: Path | None,
    k_sigma: float,
    smooth: bool,
    gate: float,
    q_mode: QMode | None,
    mocap_rate: float | None,
    mocap_mode: PreprocessMode | None,
    samplesize: int | None,
    mocap_yaw_offset: float | None,
    command: str | None,
    robot_id: int | None,
    vicon_noise: tuple[float, float] | None,
    vicon_outage: tuple[float, float] | None,
    vicon_seed: int | None,
    overwrite: bool,
    serve_web: Endpoint | None,
    params_file: Path | None,
) -> None:
    """Re-run the filter on recorded data and compare it with the logged estimate.

    INPUT is one of the original's EKF runs (ekf_runs_280216/*.csv; wheel speeds worked back from
    its odom series, q and r from its name), or a rollo recording (--format rrd: its modelled wheel
    speeds and mocap samples), or a mocap log of the original (--format rollo-mocap-log; the command
    from its name or --command), or a MRCLAM dataset folder (--format mrclam), or a ROS bag (--format
    rosbag: .bag, .mcap or a ROS 2 bag folder; --control, --pose and --truth name its topics, --list
    shows them). The estimate is compared with the logged one, or the truth.
    """
    input_format = detect_format(input_path) if input_format == "auto" else InputFormat(input_format)
    if list_topics and input_format != InputFormat.ROSBAG:  # an action, not a setting: the settings refuse the rest
        raise click.UsageError("--list applies to --format rosbag (it lists a bag's topics)")
    if list_topics:
        from rollo.formats.rosbag import list_topics as bag_topics

        for topic in bag_topics(input_path):
            click.echo(f"{topic.name}  {topic.msgtype}  {topic.count} messages")
        return
    ctx = click.get_current_context()  # the renamed options' old spellings, said and taken
    noise = renamed_value(ctx, "vicon_noise", "--vicon-noise", vicon_noise, None)
    outage = renamed_value(ctx, "vicon_outage", "--vicon-outage", vicon_outage, None)
    seed = renamed_value(ctx, "vicon_seed", "--vicon-seed", vicon_seed, None)
    from rollo.filter.params import read_params
    from rollo.run.replay import ReplayError, ReplaySettings, run_replay

    try:  # what the settings refuse (an option for another format, an outage that does not fit): usage
        settings = ReplaySettings(
            input=input_path,
            format=input_format,
            timing=timing,
            q=q,
            r=r,
            init=init,
            loop_phase_s=loop_phase,
            meas_offset_s=meas_offset,
            output=output,
            tum=tum,
            k_sigma=k_sigma,
            smooth=smooth,
            gate_probability=gate_probability(gate),
            q_mode=q_mode,
            mocap_rate_hz=mocap_rate,
            mocap_mode=mocap_mode,
            samplesize=samplesize,
            mocap_yaw_offset_rad=None if mocap_yaw_offset is None else math.radians(mocap_yaw_offset),
            command=command,
            robot_id=robot_id,
            mocap_noise=None if noise is None else (noise[0], math.radians(noise[1])),
            outage=outage,
            seed=seed,
            bag=BagTopics(control, pose, truth, _frames(tf_frames)),
            blueprint=_blueprint,
            params=read_params(params_file) if params_file is not None else None,
        )
    except ReplayError as exc:
        raise click.UsageError(str(exc)) from None
    inputs = (input_path,)  # the outputs checked (and claimed) once the settings stand
    for written, suffix in ((output, ".rrd"), (tum, None)):
        if written is not None:
            new_output(written, overwrite, suffix=suffix, inputs=inputs)
    outcome = run_replay(settings, report=click.echo)
    if outcome.output is not None:
        click.echo(f"recording: {outcome.output}")
    if outcome.tum is not None:
        click.echo(f"estimate (TUM): {outcome.tum}")
    if serve_web is not None and outcome.output is not None:
        from rollo.cli.common import serve_recordings

        serve_recordings(serve_web, [outcome.output])

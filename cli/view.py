"""``rollo view``: open a recording in the Rerun viewer with its blueprint."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import click

from rollo.cli.main import summary
from rollo.cli.options import display_available, serve_web_option
from rollo.errors import RecordingError
from rollo.io.files import blueprint_path
from rollo.io.link import LOOPBACK_HOST, Endpoint


def viewer_files(recordings: list[Path]) -> list[Path]:
    """The recordings and the right blueprint for them: the .rbl beside the last of them that has
    one (``RUN.eval.rbl`` adds the eval tab to the run's), else the shipped one of the first
    recording's kind (none for a recording that is not rollo's)."""
    from rollo.blueprints import BLUEPRINTS, rbl_file
    from rollo.record.reader import application_id_of

    beside = [blueprint_path(rrd) for rrd in recordings]
    written = [rbl for rbl in beside if rbl.is_file() and rbl.stat().st_size > 0]
    if written:
        return [*recordings, written[-1]]
    application_id = application_id_of(recordings[0])
    if application_id in BLUEPRINTS and rbl_file(application_id).is_file():
        return [*recordings, rbl_file(application_id)]
    return list(recordings)


def viewer_command(recordings: list[Path]) -> list[str]:
    """The ``rerun`` command line that opens the recordings with the right blueprint."""
    return ["rerun", *map(str, viewer_files(recordings))]


#: ``rollo view --web``'s address: Rerun's own web viewer port, on loopback.
DEFAULT_WEB = Endpoint(LOOPBACK_HOST, 9090)


@click.command(short_help=summary("view"))
@click.option(
    "--web",
    is_flag=True,
    help=f"Serve them to any browser instead (Rerun's web viewer, at {DEFAULT_WEB}): open the printed URL.",
)
@serve_web_option(
    "As --web, at this address (the stream on PORT+1; 0: any free ports); loopback unless HOST names another."
)
@click.argument("recordings", nargs=-1, required=True, type=click.Path(exists=True, dir_okay=False, path_type=Path))
def view(recordings: tuple[Path, ...], web: bool, serve_web: Endpoint | None) -> None:
    """Open RECORDINGS (.rrd) in the Rerun viewer with their blueprint, e.g. a run and its eval
    series: rollo view RUN.rrd RUN.eval.rrd.

    Without a display it prints the command to run where there is one. With --web (or
    --serve-web ADDRESS) it serves them to a browser instead, needing no display, until Ctrl-C.
    """
    if web or serve_web is not None:
        from rollo.cli.common import serve_recordings

        serve_recordings(serve_web or DEFAULT_WEB, list(recordings))
        return
    command = viewer_command(list(recordings))
    if not display_available():
        click.echo(
            f"no display here (DISPLAY and WAYLAND_DISPLAY are unset); on a machine with one run: {' '.join(command)}",
            err=True,
        )
        sys.exit(1)
    executable = shutil.which("rerun")
    if executable is None:
        raise RecordingError("the rerun viewer is not on PATH (it comes with rerun-sdk)")
    try:
        subprocess.Popen([executable, *command[1:]], start_new_session=True)
    except OSError as exc:
        raise RecordingError(f"cannot start the viewer {executable}: {exc.strerror or exc}") from None
    click.echo(f"viewer started: {' '.join(command)}")

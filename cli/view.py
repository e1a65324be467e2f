"""``rollo view``: open a recording in the Rerun viewer with its blueprint."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import click

from rollo.blueprints import BLUEPRINTS, rbl_file
from rollo.errors import RecordingError
from rollo.record.reader import application_id_of
from rollo.record.recorder import blueprint_path, display_available


def viewer_command(rrd: Path) -> list[str]:
    """The ``rerun`` command line that opens ``rrd`` with the right blueprint."""
    beside = blueprint_path(rrd)
    if beside.is_file() and beside.stat().st_size > 0:
        return ["rerun", str(rrd), str(beside)]
    application_id = application_id_of(rrd)
    if application_id in BLUEPRINTS and rbl_file(application_id).is_file():
        return ["rerun", str(rrd), str(rbl_file(application_id))]
    return ["rerun", str(rrd)]


@click.command()
@click.argument("recording", type=click.Path(exists=True, dir_okay=False, path_type=Path))
def view(recording: Path) -> None:
    """Open RECORDING (.rrd) in the Rerun viewer with its blueprint.

    Without a display it prints the command to run where there is one.
    """
    command = viewer_command(recording)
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

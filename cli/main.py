"""The ``rollo`` command: a click group whose errors are one line and a non-zero exit code."""

from __future__ import annotations

import importlib
import os
import sys
from dataclasses import dataclass
from typing import Any

import click

from rollo import __version__
from rollo.errors import Interrupted, RolloError
from rollo.filter import jit
from rollo.io import console
from rollo.process import freeze_for_exit, keep_freed_memory, without_unused_packages
from rollo.robot.safety import install_process_handlers, raise_if_signalled


@dataclass(frozen=True, slots=True)
class CommandEntry:
    module: str
    function: str
    summary: str  # the command's line in ``rollo --help`` (and its own short help)


#: Each command's module, function and one-line summary. A command is imported only when it
#: runs or its own help is asked for: ``rollo --help`` lists them from here, importing none.
COMMANDS = {
    "square": CommandEntry("rollo.cli.square", "square", "Run the square test (UMBmark) and print its summary."),
    "sim": CommandEntry("rollo.cli.sim", "sim", "Serve a simulated Rollo on a UDP port, on the wall clock."),
    "view": CommandEntry("rollo.cli.view", "view", "Open recordings in the Rerun viewer with their blueprints."),
    "teleop": CommandEntry("rollo.cli.teleop", "teleop", "Drive Rollo from the keyboard."),
    "drive": CommandEntry("rollo.cli.drive", "drive", "Drive Rollo with velocity commands from other programs."),
    "localize": CommandEntry("rollo.cli.localize", "localize", "Run the filter on the live streams and record it."),
    "follow": CommandEntry("rollo.cli.follow", "follow", "Drive a path closed loop on the live filter's estimate."),
    "replay": CommandEntry("rollo.cli.replay", "replay", "Re-run the filter on recorded data and score it."),
    "eval": CommandEntry("rollo.cli.eval", "eval_command", "APE, RPE, NEES and outage drift of a run."),
    "check": CommandEntry("rollo.cli.check", "check", "Check a recording's timelines, rates and values."),
    "calibrate": CommandEntry("rollo.cli.calibrate", "calibrate", "Fit the odometry and the noise to a run."),
    "export": CommandEntry("rollo.cli.export", "export", "Write a run as a ROS bag (ROS 1, ROS 2, MCAP)."),
}


def summary(name: str) -> str:
    """A command's one-line summary (its short help)."""
    return COMMANDS[name].summary


EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


class RolloGroup(click.Group):
    """Click group that reports every failure on one line (``ROLLO_DEBUG=1`` for a traceback)
    and imports a command only when it is used."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in COMMANDS:
            return None
        entry = COMMANDS[cmd_name]
        command = getattr(importlib.import_module(entry.module), entry.function)
        raise_if_signalled()  # one that an import swallowed
        assert isinstance(command, click.Command)
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """The command list from :data:`COMMANDS`: help imports no command."""
        with formatter.section("Commands"):
            formatter.write_dl([(name, entry.summary) for name, entry in COMMANDS.items()])

    def main(self, *args: Any, **kwargs: Any) -> Any:
        kwargs["standalone_mode"] = False
        # every line names the command, runtime errors as usage errors: "rollo square: error: …"
        given = kwargs.get("args") or (args[0] if args else None) or sys.argv[1:]
        command_name = next((a for a in given if not a.startswith("-")), None)
        prog = f"rollo {command_name}" if command_name in COMMANDS else "rollo"
        try:
            try:
                result = super().main(*args, **kwargs)
                # a signal whose Interrupted Python dropped (it landed in a __del__: latched, see
                # rollo.robot.safety) interrupted the command all the same: not an exit code 0
                raise_if_signalled()
                web = sys.modules.get("rollo.run.web_viewer")  # imported by --serve-web, view --web
                # the run is over (not ended by a signal: an exit code): its viewers may come now
                if not result and web is not None and web.serving():
                    web.serve_until_interrupted(lambda line: click.echo(f"{prog}: {line}", err=True))
            finally:
                claims = sys.modules.get("rollo.io.claim")  # imported by the commands that write
                if claims is not None:
                    claims.release_claims()  # the command is over: its outputs written or left as they were
                web = sys.modules.get("rollo.run.web_viewer")
                if web is not None:
                    web.stop_serving()
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)
        except click.exceptions.NoArgsIsHelpError as exc:  # bare `rollo` (or a group): its help, not an error
            click.echo(exc.ctx.get_help() if exc.ctx is not None else exc.format_message())
            sys.exit(0)
        except click.exceptions.Abort:
            click.echo(f"{prog}: aborted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except click.UsageError as exc:
            command = exc.ctx.command_path if exc.ctx is not None else prog
            click.echo(f"{command}: error: {exc.format_message()} (see --help)", err=True)
            sys.exit(EXIT_USAGE)
        except click.ClickException as exc:
            click.echo(f"{prog}: error: {exc.format_message()}", err=True)
            sys.exit(exc.exit_code)
        except Interrupted as exc:
            click.echo(f"{prog}: {exc}", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except KeyboardInterrupt:
            click.echo(f"{prog}: interrupted", err=True)
            sys.exit(EXIT_INTERRUPTED)
        except RolloError as exc:
            click.echo(f"{prog}: error: {exc}", err=True)
            sys.exit(EXIT_ERROR)
        except Exception as exc:
            wrapped = _wrapped_interrupt(exc)
            if wrapped is not None:  # a signal that Python wrapped (landing in a class's creation)
                click.echo(f"{prog}: {wrapped if isinstance(wrapped, Interrupted) else 'interrupted'}", err=True)
                sys.exit(EXIT_INTERRUPTED)
            if os.environ.get("ROLLO_DEBUG"):
                raise
            click.echo(
                f"{prog}: internal error: {type(exc).__name__}: {exc} (ROLLO_DEBUG=1 shows a traceback)",
                err=True,
            )
            sys.exit(EXIT_ERROR)
        if isinstance(result, int) and result:
            sys.exit(result)
        return result


def _wrapped_interrupt(exc: BaseException) -> BaseException | None:
    """The interrupt behind an error Python raised for it: a signal handled while a class is made
    ends as "RuntimeError: Error calling __set_name__ …" (Python 3.11), the interrupt its cause."""
    cause = exc.__cause__
    while cause is not None:
        if isinstance(cause, (Interrupted, KeyboardInterrupt)):
            return cause
        cause = cause.__cause__
    return None


@click.group(cls=RolloGroup, context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(__version__, prog_name="rollo")
def cli() -> None:
    """Drive, localize and record Rollo, a small two-wheeled robot.

    Every command targets the built-in simulator unless --robot HOST[:PORT] names a real robot.
    Runs are recorded to Rerun (.rrd, with a .rbl blueprint beside it); open them with rollo view.
    """


def main() -> None:
    # SIGINT, SIGTERM and SIGHUP end rollo in every phase (an exception: whatever was opened is
    # closed, a recording is kept or discarded); the driving loops take over with a SignalGuard
    # that also stops the robot.
    install_process_handlers()
    keep_freed_memory()
    without_unused_packages()  # pandas and scipy, which pyarrow and numba import if there (rollo.process.imports)
    # the first filter run after install compiles for seconds: it says so (rollo.filter.jit)
    jit.notice = lambda text: click.echo(f"rollo: {text}", err=True)
    # Rerun warns on stderr for every file written without its footer, which is what a live run
    # writes on purpose (rollo.record.sink); its other warnings stay. Before Rerun is imported.
    os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd::file_sink=error")
    try:
        cli.main(prog_name="rollo")
    finally:
        # a driving command's output, queued: a bounded time to get out (rollo.io.console)
        console.drain()
        freeze_for_exit()  # everything is closed by now

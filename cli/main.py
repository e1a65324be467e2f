"""The ``rollo`` command: a click group whose errors are one line and a non-zero exit code."""

from __future__ import annotations

import gc
import importlib
import os
import sys
from typing import Any

import click

from rollo import __version__
from rollo.errors import Interrupted, RolloError
from rollo.safety import install_process_handlers, raise_if_signalled

#: Each command's module and function, imported when the command runs (or --help lists them):
#: ``rollo replay`` does not pay for the imports of ``rollo eval``.
COMMANDS = {
    "square": ("rollo.cli.square", "square"),
    "sim": ("rollo.cli.sim", "sim"),
    "view": ("rollo.cli.view", "view"),
    "teleop": ("rollo.cli.teleop", "teleop"),
    "drive": ("rollo.cli.drive", "drive"),
    "localize": ("rollo.cli.localize", "localize"),
    "replay": ("rollo.cli.replay", "replay"),
    "eval": ("rollo.cli.eval", "eval_command"),
    "check": ("rollo.cli.check", "check"),
    "calibrate": ("rollo.cli.calibrate", "calibrate"),
}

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
        module, name = COMMANDS[cmd_name]
        command = getattr(importlib.import_module(module), name)
        raise_if_signalled()  # one that an import swallowed
        assert isinstance(command, click.Command)
        return command

    def main(self, *args: Any, **kwargs: Any) -> Any:
        kwargs["standalone_mode"] = False
        # every line names the command, runtime errors as usage errors: "rollo square: error: …"
        given = kwargs.get("args") or (args[0] if args else None) or sys.argv[1:]
        command_name = next((a for a in given if not a.startswith("-")), None)
        prog = f"rollo {command_name}" if command_name in COMMANDS else "rollo"
        try:
            result = super().main(*args, **kwargs)
        except click.exceptions.Exit as exc:
            sys.exit(exc.exit_code)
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
    try:
        cli.main(prog_name="rollo")
    finally:
        # Everything is closed by now. Frozen objects are skipped by the collections of interpreter
        # shutdown, which would otherwise walk every object the imports made (rerun, numba): ~0.2 s.
        gc.freeze()

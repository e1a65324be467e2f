"""The README and docs/commands.md are true (issue 26, item 6): every shell block they show runs
as it is, in an empty folder, on the built-in simulator and the shared datasets; every ``rollo
COMMAND --option`` they name (in a block, a synopsis or the text) is an option of that command.

A block's line ending in ``&`` is a service: it is started, and the next line waits (bounded)
for its first line of output, the ready line every service prints once it listens; at the end
of the block each service still running gets SIGINT (Ctrl-C, as a user ends it) and must exit 0
or 130. What cannot run here is skipped with its reason: the install (CI installs the wheel and
runs the README's test command itself), the test suite, the viewer (a display), teleop (a
keyboard; tests/cli/test_teleop_pty.py types through a pty and tmux), a tool that is not installed.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import click
import pytest

from rollo.cli.main import COMMANDS, cli
from tests.conftest import DATASETS, ROOT

DOCS = (ROOT / "README.md", ROOT / "docs" / "commands.md")
#: A block's foreground line, and a service's wait for its ready line (s): bounds, not timings.
LINE_TIMEOUT_S = 240.0
READY_TIMEOUT_S = 60.0
STOP_TIMEOUT_S = 30.0


@dataclass(frozen=True, slots=True)
class Block:
    path: Path
    line: int
    commands: tuple[str, ...]

    @property
    def name(self) -> str:
        return f"{self.path.name}:{self.line}"


def shell_blocks(path: Path) -> list[Block]:
    """The ```sh blocks of a Markdown file: their commands, continuation lines joined, comments
    and blank lines left out."""
    blocks: list[Block] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    k = 0
    while k < len(lines):
        if lines[k].strip() != "```sh":
            k += 1
            continue
        start, k = k + 1, k + 1
        commands: list[str] = []
        pending = ""
        while lines[k].strip() != "```":
            text = lines[k].rstrip()
            if text.endswith("\\"):
                pending += text[:-1]
            else:
                command = (pending + text).strip()
                pending = ""
                if command and not command.startswith("#"):
                    commands.append(command)
            k += 1
        blocks.append(Block(path, start, tuple(commands)))
    return blocks


BLOCKS = [block for path in DOCS for block in shell_blocks(path)]
INSTALL = re.compile(r"^pip install [^&]+&& ")


def why_not(command: str, path: str) -> str | None:
    """Why a command is not run here (None: it is); ``path`` is where its tools are looked for."""
    if command.startswith("pip install"):
        return "the install: CI installs rollo from its wheel and from the source tree"
    if command == "pytest" or command.startswith("pytest "):
        return "the test suite: this is it"
    if command.startswith("rollo view"):
        return "the viewer needs a display"
    if command.startswith("rollo teleop"):
        return "teleop needs a keyboard (tests/cli/test_teleop_pty.py types through a pty and tmux)"
    tool = command.split(maxsplit=1)[0]
    if shutil.which(tool, path=path) is None:
        assert tool != "rollo", f"rollo is not on {path}"  # the thing under test: never a skip
        return f"{tool} is not installed"
    return None


def _environment() -> dict[str, str]:
    env = dict(os.environ)
    env["ROLLO_DATASETS"] = str(DATASETS)
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"  # this rollo, this evo
    env.pop("DISPLAY", None)
    env.pop("WAYLAND_DISPLAY", None)
    return env


def _wait_ready(service: subprocess.Popen[bytes], log: Path, command: str) -> None:
    """Until the service printed its first line (it listens then), or it ended."""
    deadline = time.monotonic() + READY_TIMEOUT_S
    while b"\n" not in log.read_bytes():
        if service.poll() is not None:
            pytest.fail(f"{command!r} ended ({service.returncode}) before it was ready:\n{log.read_text()}")
        if time.monotonic() > deadline:
            pytest.fail(f"{command!r} printed no ready line in {READY_TIMEOUT_S:g} s")
        time.sleep(0.02)


def _stop(service: subprocess.Popen[bytes], log: Path, command: str) -> None:
    if service.poll() is None:
        os.killpg(service.pid, signal.SIGINT)  # Ctrl-C, to the service's process group
    try:
        code = service.wait(timeout=STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(service.pid, signal.SIGKILL)
        service.wait()
        pytest.fail(f"{command!r} did not end {STOP_TIMEOUT_S:g} s after Ctrl-C")
    assert code in (0, 130), f"{command!r} exited {code}:\n{log.read_text()}"


@pytest.mark.slow
@pytest.mark.parametrize("block", BLOCKS, ids=[b.name for b in BLOCKS])
def test_every_shell_block_in_the_docs_runs(block: Block, tmp_path: Path) -> None:
    if any("$ROLLO_DATASETS" in c for c in block.commands) and not DATASETS.is_dir():
        pytest.skip(f"the shared datasets are not at {DATASETS} (set ROLLO_DATASETS)")
    env = _environment()
    services: list[tuple[subprocess.Popen[bytes], Path, str]] = []
    skipped: list[str] = []
    ran = 0
    try:
        for written in block.commands:
            command = INSTALL.sub("", written)  # `pip install . && rollo …`: the install is CI's
            reason = why_not(command, env["PATH"])
            if reason is not None:
                skipped.append(f"{command!r}: {reason}")
                continue
            ran += 1
            if command.endswith("&"):
                log = tmp_path / f".service-{len(services)}.log"
                with log.open("wb") as out:
                    service = subprocess.Popen(
                        ["bash", "-c", command[:-1]],
                        cwd=tmp_path,
                        env=env,
                        stdin=subprocess.DEVNULL,
                        stdout=out,
                        stderr=subprocess.STDOUT,
                        start_new_session=True,
                    )
                services.append((service, log, command))
                _wait_ready(service, log, command)
                continue
            done = subprocess.run(
                ["bash", "-e", "-o", "pipefail", "-c", command],
                cwd=tmp_path,
                env=env,
                stdin=subprocess.DEVNULL,
                capture_output=True,
                text=True,
                timeout=LINE_TIMEOUT_S,
                check=False,
            )
            assert done.returncode == 0, f"{command!r} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    finally:
        for service, log, command in services:
            _stop(service, log, command)
    if not ran:
        pytest.skip("; ".join(skipped))


def test_the_docs_show_the_examples_they_promise() -> None:
    """The blocks are found: the README's two, and an example of every command but teleop's."""
    readme = [b for b in BLOCKS if b.path.name == "README.md"]
    assert [b.commands for b in readme] == [
        ("pip install . && rollo square --order 2 -o square.rrd --overwrite",),
        ("pip install -e '.[test]' && pytest",),
    ]
    shown = {c.split()[1] for b in BLOCKS if b.path.name == "commands.md" for c in b.commands if c.startswith("rollo ")}
    assert shown == set(COMMANDS) - {"teleop"}


#: ``rollo COMMAND`` and the options after it, in a code span or a code block's line.
_MENTION = re.compile(r"rollo (" + "|".join(COMMANDS) + r")\b([^`\n]*)")


def _options(command: click.Command) -> set[str]:
    ctx = click.Context(command)
    names = {"--help"}
    for param in command.get_params(ctx):
        names.update(o for o in (*param.opts, *param.secondary_opts) if o.startswith("--"))
    return names


def test_every_option_the_docs_name_is_an_option_of_its_command() -> None:
    wrong: list[str] = []
    seen = 0
    for path in sorted({*DOCS, *(ROOT / "docs").glob("*.md")}):
        text = path.read_text(encoding="utf-8")
        for mention in _MENTION.finditer(text):
            name, rest = mention.group(1), mention.group(2)
            command = cli.get_command(click.Context(cli), name)
            assert command is not None
            known = _options(command)
            for option in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", rest):
                seen += 1
                if option not in known:
                    line = text.count("\n", 0, mention.start()) + 1
                    wrong.append(f"{path.relative_to(ROOT)}:{line}: rollo {name} has no {option}")
    assert not wrong, "\n".join(wrong)
    assert seen > 100  # the check sees the docs' options (a pattern that matched nothing would pass)

"""Exit codes as docs/commands.md promises them (issue 26, item 5): 2 for a usage error, found
while the options are parsed (before anything runs or is written), 1 for a run that failed, and
bare ``rollo`` is its help, not an error."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import invoke_rollo


def test_bare_rollo_prints_its_help_and_succeeds() -> None:
    done = invoke_rollo([])
    assert done.returncode == 0 and done.stderr == ""
    assert done.stdout.startswith("Usage: rollo [OPTIONS] COMMAND [ARGS]...")
    assert "square     Run the square test (UMBmark)" in done.stdout and "error" not in done.stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["square", "--robot", "127.0.0.1:70000"],
            "Invalid value for '--robot': bad port '70000' in '127.0.0.1:70000'",
        ),
        (["square", "-o", "x.txt"], "Invalid value for '-o' / '--output': a recording ends in .rrd, not 'x.txt'"),
        (["teleop", "--driver", "127.0.0.1:x"], "Invalid value for '--driver': bad port 'x'"),
        (["drive", "--robot", "[::1"], "Invalid value for '--robot': bad address '[::1': missing ']'"),
        (["localize", "--listen", ":9"], "Invalid value for '--listen': bad address ':9': no host"),
        (["sim", "--natnet", "127.0.0.1:0"], "Invalid value for '--natnet': bad port '0'"),
        (["replay", "run.rrd", "-o", "x.csv"], "a recording ends in .rrd, not 'x.csv'"),
    ],
)
def test_a_usage_error_is_exit_2_in_one_line_and_writes_nothing(tmp_path: Path, args: list[str], message: str) -> None:
    done = invoke_rollo(args, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1, done.stderr
    assert (
        lines[0].startswith(f"rollo {args[0]}: error: ") and message in lines[0] and lines[0].endswith("(see --help)")
    )
    assert list(tmp_path.iterdir()) == []


def test_a_failed_run_is_exit_1(tmp_path: Path) -> None:
    (tmp_path / "notes.rrd").write_text("not a recording\n")
    done = invoke_rollo(["eval", str(tmp_path / "notes.rrd"), "--no-series"])
    assert done.returncode == 1 and done.stderr.startswith("rollo eval: error: ")

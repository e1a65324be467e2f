"""``--serve-web`` without a browser (issue 29, item 3; tests/web draws it in one): a command
that writes its recording at once serves it afterwards until Ctrl-C, on loopback, the server
gone with the command; bad addresses and two viewer streams are one-line usage errors."""

from __future__ import annotations

import re
import signal
import urllib.request
from pathlib import Path

import pytest

from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import TCP_LISTEN, inet_sockets_of, invoke_rollo, start_rollo


def _servers(pid: int) -> list[int]:
    """The Rerun binaries among a process's children (others, such as a finished reader's fork,
    may be gone by the time they are looked at)."""
    found = []
    for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
        try:
            if Path(f"/proc/{child}/exe").resolve(strict=True).name == "rerun":
                found.append(int(child))
        except OSError:
            continue
    return found


@pytest.mark.slow
def test_eval_serves_the_run_and_its_series_until_ctrl_c_on_loopback(tmp_path: Path) -> None:
    run = tmp_path / "sq.rrd"
    assert invoke_rollo(["square", "--forward-time", "2", "--turn-time", "2", "-o", str(run)]).returncode == 0
    process = start_rollo(["eval", str(run), "--serve-web", "0"])
    try:
        line = wait_for_line(process.stderr, r"rollo: web viewer at http://", 120.0)
        url = re.search(r"(http://\S+)", line)
        assert url is not None
        wait_for_line(process.stderr, r"serving http://\S+ until Ctrl-C", 60.0)
        with urllib.request.urlopen(url.group(1), timeout=30) as page:
            assert page.status == 200 and b"rerun" in page.read().lower()
        (server,) = _servers(process.pid)
        listening = inet_sockets_of(server, "tcp", TCP_LISTEN)
        assert len(listening) == 2 and {address for address, _ in listening} == {"127.0.0.1"}
        assert str(listening[0][1]) in url.group(1) and str(listening[1][1]) in url.group(1)
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 0
    assert not Path(f"/proc/{server}").exists() or "zombie" in Path(f"/proc/{server}/status").read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--serve-web", "0", "--connect", "rerun+http://127.0.0.1:9/proxy"], "--connect and --serve-web both"),
        (["--serve-web", "127.0.0.1:99999"], "bad port '99999'"),
        (["--serve-web", "127.0.0.1:65535"], "the stream takes the port after it"),
        (["--serve-web", ""], "empty address"),
    ],
)
def test_a_bad_serve_web_is_a_one_line_usage_error(args: list[str], message: str, tmp_path: Path) -> None:
    result = invoke_rollo(["square", *args, "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 2
    assert message in result.stderr.strip().splitlines()[-1]
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.slow
def test_a_live_run_ended_by_ctrl_c_ends_with_its_server(tmp_path: Path) -> None:
    """Ctrl-C is the end of a live service: it stops the robot, and the command, server and all
    (it served until Ctrl-C once already); a run that completes serves on until the next."""
    output = tmp_path / "loc.rrd"
    process = start_rollo(["localize", "--listen", "127.0.0.1:0", "--serve-web", "0", "-o", str(output)])
    try:
        wait_for_line(process.stderr, r"rollo localize: commands on udp", 120.0)
        (server,) = _servers(process.pid)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130, err
    assert "until Ctrl-C" not in err
    assert not Path(f"/proc/{server}").exists() or "zombie" in Path(f"/proc/{server}/status").read_text()

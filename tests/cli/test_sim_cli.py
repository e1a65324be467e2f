"""``rollo sim`` as a UDP service, ``rollo square`` against it, and ``rollo view``."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from rollo.errors import RecordingError
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.robot.kinematics import WHEEL_RADIUS_M
from rollo.robot.model import forward_wheel_speeds
from rollo.robot.protocol import STOP
from tests.conftest import LISTEN_ANY, free_udp_port, invoke_rollo, port_in, run_rollo, start_rollo
from tests.test_square import expected_wire

FORWARD_19 = bytes.fromhex("7C 56 25")


def _rows_so_far(path: Path, entity: str) -> int:
    """Rows of ``entity`` in a recording still being written (0 while it cannot be read)."""
    try:
        return read_recording(path, [entity]).rows(entity) if path.exists() else 0
    except RecordingError:
        return 0


def wait_for_line(stream: object, pattern: str, timeout_s: float) -> str:
    """Read lines from a process pipe until one matches (bounded by time)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = stream.readline()  # type: ignore[attr-defined]
        if re.search(pattern, line):
            return str(line)
        if not line:
            time.sleep(0.01)
    raise AssertionError(f"no line matching {pattern!r} within {timeout_s} s")


@pytest.mark.wallclock
@pytest.mark.slow
def test_sim_service_moves_ignores_garbage_and_records(tmp_path: Path) -> None:
    output = tmp_path / "sim.rrd"
    process = start_rollo(["sim", "--listen", LISTEN_ANY, "--duration", "2.5", "--wheel-noise", "0", "-o", str(output)])
    try:
        port = port_in(wait_for_line(process.stderr, "listening on udp 127.0.0.1", 20.0))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(FORWARD_19, ("127.0.0.1", port))
            time.sleep(1.0)
            tx.sendto(STOP, ("127.0.0.1", port))
            tx.sendto(b"\x7c\x56", ("127.0.0.1", port))
        _, err = process.communicate(timeout=20.0)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert "7C 56 25  forward 19/19 %" in err
    assert "ignored from 127.0.0.1" in err and "3 bytes, got 2" in err
    assert "duration reached: 2 datagrams, 1 ignored" in err
    recording = read_recording(output)
    assert recording.application_id == paths.APP_SIM
    assert recording.rows(paths.DATAGRAM) == 2  # the malformed one is an event, not a datagram
    x = recording.column(paths.TRUTH_POSE, "positions")
    travelled = float(np.ptp([row[0][0] for row in x]))
    expected = 1.0 * forward_wheel_speeds(19, 19).left_rad_s * WHEEL_RADIUS_M  # ~1 s at 19 %
    assert travelled == pytest.approx(expected, rel=0.1)
    texts = [row[0] for row in recording.column(paths.EVENTS, "text")]
    assert any("ignored datagram" in t for t in texts)


@pytest.mark.slow
def test_square_against_the_sim_service_over_ipv6(tmp_path: Path) -> None:
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_DGRAM) as probe:
            probe.bind(("::1", 0))
            port = probe.getsockname()[1]
    except OSError as exc:
        pytest.skip(f"no IPv6 loopback: {exc}")
    process = start_rollo(["sim", "--listen", f"[::1]:{port}", "--duration", "300", "-o", str(tmp_path / "s.rrd")])
    try:
        wait_for_line(process.stderr, r"listening on udp \[::1\]", 20.0)
        result = run_rollo(
            [
                "square",
                "--robot",
                f"[::1]:{port}",
                "--forward-time",
                "0.2",
                "--turn-time",
                "0.1",
                "-o",
                str(tmp_path / "q.rrd"),
            ]
        )
        assert result.returncode == 0, result.stderr
        process.terminate()
        _, err = process.communicate(timeout=20.0)
    finally:
        process.kill()
    # 8 commands × 3, the 0.2 s legs once more at their tick, and the stop × 10
    wire = expected_wire(1, held_s=(0.2, 0.1))
    assert len(wire) == 38
    assert f"interrupted by SIGTERM: {len(wire)} datagrams, 0 ignored" in err
    assert err.count("7B 50 10  stop  from") == 10  # a stop's level bytes mean nothing: not "6/6 %"


@pytest.mark.wallclock
@pytest.mark.slow
def test_realtime_simulated_square(tmp_path: Path) -> None:
    started = time.monotonic()
    result = run_rollo(
        ["square", "--realtime", "--forward-time", "0.25", "--turn-time", "0.1", "-o", str(tmp_path / "rt.rrd")]
    )
    elapsed = time.monotonic() - started
    assert result.returncode == 0, result.stderr
    assert elapsed > 1.4  # 4 × 0.35 s on the wall clock
    assert "wall clock" in result.stderr
    recording = read_recording(tmp_path / "rt.rrd")
    # on the wall clock each command is sent again at every tick while it holds (issue 26)
    assert [row[0] for row in recording.column(paths.DATAGRAM, "hex")] == [
        d.hex(" ").upper() for d in expected_wire(1, held_s=(0.25, 0.1))
    ]
    assert recording.rows(paths.TRUTH_POSE) > 120
    assert "UMBmark summary (ground truth: simulator)" in result.stdout


@pytest.mark.slow
def test_view_without_display_says_how(tmp_path: Path) -> None:
    output = tmp_path / "v.rrd"
    assert invoke_rollo(["square", "--forward-time", "1", "--turn-time", "1", "-o", str(output)]).returncode == 0
    result = run_rollo(["view", str(output)])
    assert result.returncode == 1
    assert result.stderr.strip() == (
        "no display here (DISPLAY and WAYLAND_DISPLAY are unset); on a machine with one run: "
        f"rerun {output} {output.with_suffix('.rbl')}"
    )


def test_view_missing_file_is_one_line() -> None:
    result = invoke_rollo(["view", "/nonexistent/run.rrd"])
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_connect_streams_live_to_a_running_viewer_server(tmp_path: Path) -> None:
    # The rerun CLI's --save mode hosts the gRPC proxy on loopback and writes what arrives.
    port = free_udp_port()  # the same number is free for TCP often enough; retried below if not
    received = tmp_path / "received.rrd"
    server = subprocess.Popen(
        [
            str(Path(sys.executable).with_name("rerun")),
            "--bind",
            "127.0.0.1",
            "--port",
            str(port),
            "--save",
            str(received),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        wait_for_line(server.stderr, "Listening for gRPC connections", 30.0)
        result = run_rollo(
            [
                "square",
                "--forward-time",
                "1",
                "--turn-time",
                "1",
                "--connect",
                f"rerun+http://127.0.0.1:{port}/proxy",
                "-o",
                str(tmp_path / "local.rrd"),
            ]
        )
        assert result.returncode == 0, result.stderr
        local_rows = read_recording(tmp_path / "local.rrd").rows(paths.DATAGRAM)
        deadline = time.monotonic() + 30.0  # the server writes what it gets as it gets it
        while _rows_so_far(received, paths.DATAGRAM) < local_rows and time.monotonic() < deadline:
            time.sleep(0.05)
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20.0)
        except subprocess.TimeoutExpired:  # its own shutdown may not come on a loaded machine: the rows are in
            server.kill()
    finally:
        server.kill()
    streamed = read_recording(received)
    local = read_recording(tmp_path / "local.rrd")
    assert streamed.application_id == paths.APP_SQUARE
    assert streamed.recording_id == local.recording_id
    assert streamed.rows(paths.DATAGRAM) == local.rows(paths.DATAGRAM) == 34


def test_view_flag_without_display_is_one_line(tmp_path: Path) -> None:
    result = invoke_rollo(["square", "--view", "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "rollo square: error: --view needs a display (DISPLAY or WAYLAND_DISPLAY); use --serve-web PORT,"
        " --connect URL or rollo view (see --help)"
    ]


@pytest.mark.slow
def test_viewer_command_prefers_the_blueprint_beside_then_the_shipped_one(tmp_path: Path) -> None:
    from rollo.blueprints import rbl_file
    from rollo.cli.view import viewer_command

    output = tmp_path / "b.rrd"
    assert invoke_rollo(["square", "--forward-time", "1", "--turn-time", "1", "-o", str(output)]).returncode == 0
    assert viewer_command([output]) == ["rerun", str(output), str(output.with_suffix(".rbl"))]
    # with its eval series: both recordings, and the eval blueprint (the run's views and an eval tab)
    assert invoke_rollo(["eval", str(output)]).returncode == 0
    series = output.with_suffix(".eval.rrd")
    assert viewer_command([output, series]) == ["rerun", str(output), str(series), str(series.with_suffix(".rbl"))]
    assert read_recording(series).application_id == paths.APP_SQUARE
    output.with_suffix(".rbl").unlink()
    assert viewer_command([output]) == ["rerun", str(output), str(rbl_file(paths.APP_SQUARE))]


@pytest.mark.slow
def test_view_with_a_display_starts_the_viewer_with_the_blueprint(tmp_path: Path) -> None:
    # A stand-in `rerun` on PATH records how it was started (no window is opened in tests).
    output = tmp_path / "shown.rrd"
    assert invoke_rollo(["square", "--forward-time", "1", "--turn-time", "1", "-o", str(output)]).returncode == 0
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    seen = tmp_path / "argv.txt"
    fake = bin_dir / "rerun"
    fake.write_text(f'#!/bin/sh\necho "$@" > {seen}\n')
    fake.chmod(0o755)
    import os

    env = {**os.environ, "DISPLAY": ":99", "PATH": f"{bin_dir}:{os.environ['PATH']}"}
    result = subprocess.run(
        [sys.executable, "-m", "rollo", "view", str(output)],
        capture_output=True,
        text=True,
        env=env,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == f"viewer started: rerun {output} {output.with_suffix('.rbl')}"
    deadline = time.monotonic() + 10.0
    while not seen.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert seen.read_text().split() == [str(output), str(output.with_suffix(".rbl"))]

"""``rollo localize``: datagrams in, driven on to the simulator, the live filter recorded."""

from __future__ import annotations

import math
import signal
import socket
import time
from pathlib import Path

import numpy as np
import pytest

from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.robot.protocol import STOP, hex_string
from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import LISTEN_ANY, invoke_rollo, port_in, run_rollo, start_rollo


@pytest.mark.slow
def test_localize_filters_what_it_drives(tmp_path: Path) -> None:
    output = tmp_path / "loc.rrd"
    process = start_rollo(["localize", "--listen", LISTEN_ANY, "--wheel-noise", "0", "-o", str(output)])
    try:
        port = port_in(wait_for_line(process.stderr, "rollo localize: commands on udp", 30.0))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for _ in range(20):  # 2 s forward at 19 %, at 10 Hz like a driver
                tx.sendto(bytes.fromhex("7C 56 25"), ("127.0.0.1", port))
                time.sleep(0.1)
            tx.sendto(b"\x7c\x56", ("127.0.0.1", port))
            tx.sendto(bytes.fromhex("7B 50 10"), ("127.0.0.1", port))
            time.sleep(0.5)
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=20)
    finally:
        process.kill()
    assert process.returncode == 130
    assert "datagram 7C 56 25 (forward 19/19 %)" in err
    assert "rejected datagram from 127.0.0.1" in err
    recording = read_recording(output)
    assert recording.application_id == paths.APP_LOCALIZE
    rows = recording.estimate_rows()
    t_est, est = rows.t_s, rows.pose
    assert len(t_est) > 25 * 2
    t_true, true = recording.times_s(paths.TRUTH_POSE), recording.vectors(paths.TRUTH_POSE, "positions")
    error = np.hypot(est[:, 0] - np.interp(t_est, t_true, true[:, 0]), est[:, 1] - np.interp(t_est, t_true, true[:, 1]))
    assert error.mean() < 0.003
    assert true[-1, 0] > 0.2  # it drove about 2 s × 0.127 m/s


@pytest.mark.slow
def test_localize_needs_real_mocap_for_a_real_robot(tmp_path: Path) -> None:
    result = invoke_rollo(["localize", "--robot", "127.0.0.1:9", "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot localize a robot it does not simulate" in lines[0]


def _end_pose(recording_path: Path) -> np.ndarray:
    recording = read_recording(recording_path)
    xy = recording.vectors(paths.TRUTH_POSE, "positions")[-1, :2]
    return np.array([xy[0], xy[1], recording.scalars(paths.TRUTH_POSE)[-1]])


@pytest.mark.slow
def test_the_square_through_localize_drives_the_square_it_drives_alone(tmp_path: Path) -> None:
    """Issue 26, item 1: with ``rollo localize`` (its driver and watchdog) in the path, a square
    whose legs hold longer than the watchdog drove a spiral: the square sent its command only at
    each leg's start, and the watchdog stopped the robot in every leg. It now repeats its command
    at the tick: the same square as on its own, and no emergency stop."""
    through = tmp_path / "through.rrd"
    # legs longer than the watchdog (1 s here, 3 s by default: the same rule, a shorter run)
    plan = ["--order", "1", "--forward-time", "1.4", "--turn-time", "0.6"]
    localize = ["localize", "--listen", LISTEN_ANY, "--em", "1.0", "--wheel-noise", "0", "-o", str(through)]
    process = start_rollo(localize)
    try:
        port = port_in(wait_for_line(process.stderr, "rollo localize: commands on udp", 30.0))
        driven = run_rollo(["square", *plan, "--robot", f"127.0.0.1:{port}", "-o", str(tmp_path / "sq.rrd")])
        assert driven.returncode == 0, driven.stderr
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
    finally:
        process.kill()
    # no emergency stop while the square drives (one before its first command, while the square
    # starts on a loaded machine, is the watchdog doing its job on a silent driver)
    lines = err.splitlines()
    first = next(k for k, line in enumerate(lines) if line.startswith("datagram "))
    assert not [line for line in lines[first:] if "emergency" in line.lower()], err
    recording = read_recording(through)
    # driving starts at the square's first command, not at localize's first tick (it sends the
    # stop at every tick while it waits for one)
    hexes = [row[0] for row in recording.column(paths.DATAGRAM, "hex")]
    first_command = next(k for k, hex_text in enumerate(hexes) if hex_text != hex_string(STOP))
    driving_from = recording.times_s(paths.DATAGRAM)[first_command]
    if recording.rows(paths.EMERGENCY):
        stopped = recording.times_s(paths.EMERGENCY)[recording.scalars(paths.EMERGENCY) == 1.0]
        assert not np.any(stopped > driving_from + 0.05), stopped - driving_from
    alone = tmp_path / "alone.rrd"
    assert invoke_rollo(["square", *plan, "--wheel-noise", "0", "-o", str(alone)]).returncode == 0
    end_through, end_alone = _end_pose(through), _end_pose(alone)
    print(f"ends: through localize {end_through}, alone {end_alone}")
    # the wall clock's jitter only: 10 ms of a 0.1 m/s leg is 1 mm, of a 0.27 rad/s turn 0.15°
    assert np.hypot(*(end_through[:2] - end_alone[:2])) < 0.02
    assert abs(math.remainder(end_through[2] - end_alone[2], math.tau)) < math.radians(2.0)

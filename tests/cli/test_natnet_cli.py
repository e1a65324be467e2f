"""End to end on loopback: ``rollo sim`` serving the robot protocol and NatNet, ``rollo localize``
reading both, the estimate against the simulator's truth. Every socket is on 127.0.0.1."""

from __future__ import annotations

import signal
import socket
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.run.check import CheckResult, check_recording, report_text
from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import LISTEN_ANY, free_udp_port, invoke_rollo, port_in, run_rollo, start_rollo

#: The sim's mocap outage (s after its start): late enough that localize, started after the sim,
#: has been filtering for seconds on a loaded machine; it drives until 2 s after the outage.
OUTAGE_START_S, OUTAGE_S = 8.0, 1.5


def untuned_only(checks: list[CheckResult]) -> bool:
    """Every check passes but the NIS band: a run on ``--robot`` keeps the filter's default
    q = r = 0.1, mistuned for the simulator's sub-millimetre mocap (check says so and names the
    fix; what these tests check is the NatNet path)."""
    failed = [c for c in checks if c.status == "fail"]
    return [c.name for c in failed] == ["nis band"] and "rollo calibrate" in failed[0].detail


def free_port_pair() -> int:
    """A UDP port whose next port is free too (NatNet: command port, data port = +1)."""
    for _ in range(50):
        port = free_udp_port()
        with (
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as a,
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as b,
        ):
            try:
                a.bind(("127.0.0.1", port))
                b.bind(("127.0.0.1", port + 1))
            except OSError:
                continue
        return port
    raise RuntimeError("no free pair of UDP ports")


def start_motive_stand_in(tmp_path: Path) -> tuple[subprocess.Popen[str], int]:
    """``rollo sim --natnet`` on loopback for 60 s at most, once it serves: (process, command port)."""
    natnet_port = free_port_pair()
    sim = start_rollo(
        ["sim", "--listen", LISTEN_ANY, "--natnet", f"127.0.0.1:{natnet_port}",
         "--duration", "60", "-o", str(tmp_path / "sim.rrd")]
    )  # fmt: skip
    try:
        wait_for_line(sim.stderr, "Motive stand-in", 30.0)
    except BaseException:
        sim.kill()
        sim.communicate(timeout=20)
        raise
    return sim, natnet_port


@pytest.mark.wallclock
@pytest.mark.slow
def test_localize_over_natnet_tracks_the_simulator_through_an_outage(tmp_path: Path) -> None:
    natnet_port = free_port_pair()
    sim_out, loc_out = tmp_path / "sim.rrd", tmp_path / "loc.rrd"
    sim = start_rollo(
        ["sim", "--listen", LISTEN_ANY, "--natnet", f"127.0.0.1:{natnet_port}", "--wheel-noise", "0",
         "--mocap-outage", f"{OUTAGE_START_S},{OUTAGE_S}", "--duration", "30", "-o", str(sim_out)]
    )  # fmt: skip
    localize = None
    try:
        robot_port = port_in(wait_for_line(sim.stderr, "listening on udp", 30.0))
        sim_started = time.monotonic()
        wait_for_line(sim.stderr, "Motive stand-in", 30.0)
        localize = start_rollo(
            ["localize", "--listen", LISTEN_ANY, "--robot", f"127.0.0.1:{robot_port}",
             "--mocap", f"natnet://127.0.0.1:{natnet_port}", "-o", str(loc_out)]
        )  # fmt: skip
        line = wait_for_line(localize.stderr, "rollo localize: commands on udp", 30.0)
        listen_port = port_in(line)
        assert f"mocap natnet://127.0.0.1:{natnet_port} (Motive 2.1, NatNet 3.0, unicast" in line
        assert "rigid body 1 'Rollo'" in line
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            end = sim_started + OUTAGE_START_S + OUTAGE_S + 2.0
            while time.monotonic() < end:  # forward, left wheel faster: a gentle arc
                tx.sendto(bytes.fromhex("7C 5F 1B"), ("127.0.0.1", listen_port))
                time.sleep(0.1)
            tx.sendto(bytes.fromhex("7B 50 10"), ("127.0.0.1", listen_port))
            time.sleep(0.3)
        localize.send_signal(signal.SIGINT)
        _, loc_err = localize.communicate(timeout=20)
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=20)
    finally:
        for process in (sim, localize):
            if process is not None:
                process.kill()
    assert localize.returncode == 130, loc_err
    assert "mocap: stream lost (no frame" not in loc_err  # untracked frames still come: a dropout, not a loss

    truth = read_recording(sim_out)
    t_true, true = truth.times_s(paths.TRUTH_POSE), truth.vectors(paths.TRUTH_POSE, "positions")
    start_s = float(t_true[0])
    outage = (start_s + OUTAGE_START_S, start_s + OUTAGE_START_S + OUTAGE_S)
    rec = read_recording(loc_out)
    assert rec.application_id == paths.APP_LOCALIZE
    _, checks = check_recording(loc_out)
    assert untuned_only(checks), report_text(loc_out, "localize", checks)

    # the mocap that came over NatNet: 120 Hz, a gap where the simulator was untracked, no zeros
    t_mocap, mocap = rec.times_s(paths.MOCAP_POSE), rec.vectors(paths.MOCAP_POSE, "positions")
    inside = (t_mocap >= outage[0]) & (t_mocap < outage[1])
    assert not inside.any()
    assert not np.any(np.all(mocap[:, :2] == 0.0, axis=1))
    steady = t_mocap[(t_mocap > start_s + 1.0) & (t_mocap < outage[0])]
    assert abs(np.median(np.diff(steady)) - 1 / 120) < 1e-3

    # the estimate tracks the truth, before and after the outage
    rows = rec.estimate_rows()
    t_est, est = rows.t_s, rows.pose
    error = np.hypot(est[:, 0] - np.interp(t_est, t_true, true[:, 0]), est[:, 1] - np.interp(t_est, t_true, true[:, 1]))
    measured = (t_est < outage[0]) | (t_est > outage[1] + 0.5)
    assert true[-1, 0] > 0.4  # it drove
    assert error[measured].mean() < 0.005

    # one outage, one span on the map: where it began and where the mocap came back (it was a
    # mark per live piece, every 0.4 s: issue 27, item 5)
    (began,) = rec.times_s(paths.OUTAGE_BEGAN)
    (ended,) = rec.times_s(paths.OUTAGE_ENDED)
    assert outage[0] < began < outage[0] + 1.0 and outage[1] <= ended < outage[1] + 1.0

    # during the outage the filter predicts on odometry: rows keep coming, the covariance grows
    during = (t_est > outage[0] + 0.6) & (t_est < outage[1])
    assert during.sum() >= 5
    t_band = rec.times_s(paths.state_entity("x_m"))
    x_rows = rec.scalar_rows(paths.state_entity("x_m"), 3)  # estimate, +2σ, −2σ
    sigma = (x_rows[:, 1] - x_rows[:, 0]) / 2.0
    before = sigma[(t_band > outage[0] - 0.5) & (t_band < outage[0])]
    late = sigma[(t_band > outage[1] - 0.3) & (t_band < outage[1])]
    after = sigma[(t_band > outage[1] + 1.0) & (t_band < outage[1] + 1.5)]
    assert late.min() > 1.5 * before.max()
    assert after.max() < late.min()  # and shrinks back once mocap returns


@pytest.mark.slow
def test_localize_with_no_natnet_server_fails_in_one_line(tmp_path: Path) -> None:
    old = tmp_path / "x.rrd"
    old.write_bytes(b"yesterday's run")
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        port = silent.getsockname()[1]
        result = run_rollo(
            ["localize", "--listen", LISTEN_ANY, "--robot", f"127.0.0.1:{free_udp_port()}",
             "--mocap", f"natnet://127.0.0.1:{port}", "--duration", "5", "-o", str(old), "--overwrite"]
        )  # fmt: skip
    assert result.returncode == 1
    assert old.read_bytes() == b"yesterday's run"  # a run that recorded nothing replaces nothing
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.rrd"]
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0] == (
        f"rollo localize: error: no answer from natnet://127.0.0.1:{port} within 3 s (is Motive streaming there,"
        " and is its command port right?)"
    )


def test_natnet_mocap_without_its_robot_is_refused(tmp_path: Path) -> None:
    # issue 23, item 12: the built-in simulator's mocap and the NatNet rigid body were recorded
    # in one entity, and eval scored the real body against the simulator's truth
    for command in (["localize", "--listen", LISTEN_ANY], ["drive", "--listen", LISTEN_ANY], ["square", "--realtime"]):
        result = invoke_rollo([*command, "--mocap", "natnet://127.0.0.1:1510", "-o", str(tmp_path / "x.rrd")])
        assert result.returncode == 1, result.stderr
        assert result.stderr.strip().splitlines()[-1] == (
            f"rollo {command[0]}: error: --mocap natnet://127.0.0.1:1510 tracks a robot of its own: give --robot"
            " HOST[:PORT], the robot it tracks (the built-in simulator has its own mocap; a run records one robot)"
        )
        assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing recorded, nothing sent


@pytest.mark.slow
def test_natnet_options_need_a_natnet_source(tmp_path: Path) -> None:
    result = invoke_rollo(["localize", "--rigid-body", "Rollo", "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 2
    assert result.stderr.strip().splitlines() == [
        "rollo localize: error: --rigid-body needs --mocap natnet://HOST[:PORT] (see --help)"
    ]
    result = invoke_rollo(["localize", "--up-axis", "y", "--interface", "127.0.0.1", "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 2  # given at the default is given
    assert "--interface, --up-axis need --mocap natnet://HOST[:PORT]" in result.stderr
    result = invoke_rollo(
        ["localize", "--mocap", "natnet://127.0.0.1", "--multicast", "10.0.0.1", "-o", str(tmp_path / "y.rrd")]
    )
    assert result.returncode == 2  # a bad value: a usage error, before anything starts
    assert "10.0.0.1 is not a multicast group" in result.stderr


@pytest.mark.slow
def test_square_on_a_robot_with_natnet_mocap_is_scored_and_filtered(tmp_path: Path) -> None:
    natnet_port = free_port_pair()
    sim_out, square_out = tmp_path / "sim.rrd", tmp_path / "square.rrd"
    sim = start_rollo(
        ["sim", "--listen", LISTEN_ANY, "--natnet", f"127.0.0.1:{natnet_port}",
         "--natnet-version", "4.1", "--duration", "30", "-o", str(sim_out)]
    )  # fmt: skip
    try:
        robot_port = port_in(wait_for_line(sim.stderr, "listening on udp", 30.0))
        wait_for_line(sim.stderr, "Motive stand-in", 30.0)
        result = run_rollo(
            ["square", "--robot", f"127.0.0.1:{robot_port}", "--mocap", f"natnet://127.0.0.1:{natnet_port}",
             "--forward-time", "0.5", "--turn-time", "0.5", "-o", str(square_out)]
        )  # fmt: skip
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=20)
    finally:
        sim.kill()
    assert result.returncode == 0, result.stderr
    assert "UMBmark summary (ground truth: mocap)" in result.stdout
    assert "NatNet 4.1, unicast" in result.stderr
    truth = read_recording(sim_out)
    t_true, true = truth.times_s(paths.TRUTH_POSE), truth.vectors(paths.TRUTH_POSE, "positions")
    rec = read_recording(square_out)
    _, checks = check_recording(square_out)
    assert untuned_only(checks), report_text(square_out, "square", checks)
    rows = rec.estimate_rows()
    t_est, est = rows.t_s, rows.pose
    assert len(t_est) > 25 * 3
    error = np.hypot(est[:, 0] - np.interp(t_est, t_true, true[:, 0]), est[:, 1] - np.interp(t_est, t_true, true[:, 1]))
    assert error.mean() < 0.005


@pytest.mark.slow
def test_a_rigid_body_not_in_the_stream_fails_in_one_line(tmp_path: Path) -> None:
    natnet_port = free_port_pair()
    sim_args = ["sim", "--listen", LISTEN_ANY, "--natnet", f"127.0.0.1:{natnet_port}"]
    sim = start_rollo([*sim_args, "--duration", "30", "-o", str(tmp_path / "sim.rrd")])
    try:
        wait_for_line(sim.stderr, "Motive stand-in", 30.0)
        for wanted, shown in (("Quad", "'Quad'"), ("7", "7")):
            result = run_rollo(
                ["localize", "--listen", LISTEN_ANY, "--robot", f"127.0.0.1:{free_udp_port()}",
                 "--mocap", f"natnet://127.0.0.1:{natnet_port}", "--rigid-body", wanted, "--duration", "5",
                 "-o", str(tmp_path / f"{wanted}.rrd")]
            )  # fmt: skip
            assert result.returncode == 1
            assert result.stderr.strip().splitlines() == [
                f"rollo localize: error: rigid body {shown} is not in the stream (it has: 1 'Rollo')"
            ]
    finally:
        sim.send_signal(signal.SIGINT)
        sim.communicate(timeout=20)
        sim.kill()

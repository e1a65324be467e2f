"""Nothing lost, nothing stalls (issue 11), through the real command: old recordings survive
failed runs, a full disk stops the run and keeps what was written, a forged NatNet frame cannot
stop the filter, bad numbers are one-line usage errors."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from rollo.mocap.natnet import Frame, RigidBody, encode_frame
from rollo.record import paths
from rollo.record.reader import read_recording
from tests.cli.test_drive_cli import start_drive
from tests.cli.test_natnet_cli import start_motive_stand_in
from tests.cli.test_sim_cli import wait_for_line
from tests.conftest import (
    DATASETS,
    LISTEN_ANY,
    Receiver,
    invoke_rollo,
    port_in,
    rollo_command,
    run_rollo,
    start_rollo,
    udp_ports_of,
    udp_sockets_of,
)

OLD = b"yesterday's run"
EKF_RUN = DATASETS / "rollo_2016" / "ekf_runs_280216" / "05fL19R12-EKF-q-1-0-r10wrttime.csv"
SHORT = ["--forward-time", "1", "--turn-time", "1"]


def old_file(tmp_path: Path, name: str = "run.rrd") -> Path:
    path = tmp_path / name
    path.write_bytes(OLD)
    return path


def only(tmp_path: Path, *names: str) -> None:
    """No partial or stray file is left beside the outputs."""
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(names)


@pytest.mark.slow
def test_an_existing_recording_is_refused_without_overwrite(tmp_path: Path) -> None:
    run = old_file(tmp_path)
    result = invoke_rollo(["square", *SHORT, "-o", str(run)])
    assert result.returncode == 1
    assert (
        result.stderr.strip() == f"rollo square: error: '{run}' exists: give --overwrite to replace it, or another name"
    )
    assert run.read_bytes() == OLD
    result = invoke_rollo(["square", *SHORT, "-o", str(run), "--overwrite"])
    assert result.returncode == 0, result.stderr
    assert read_recording(run).rows(paths.DATAGRAM) == 34
    only(tmp_path, "run.rrd", "run.rbl")


@pytest.mark.parametrize(
    ("args", "name"),
    [
        (["replay", str(EKF_RUN), "-o"], "out.rrd"),
        (["replay", str(EKF_RUN), "--tum"], "out.tum"),
        (["calibrate", str(EKF_RUN), "-o"], "out.toml"),
    ],
)
def test_every_output_is_refused_when_it_exists(tmp_path: Path, args: list[str], name: str) -> None:
    output = old_file(tmp_path, name)
    result = invoke_rollo([*args, str(output)])
    assert result.returncode == 1
    assert result.stderr.strip() == (
        f"rollo {args[0]}: error: '{output}' exists: give --overwrite to replace it, or another name"
    )
    assert output.read_bytes() == OLD


@pytest.mark.slow
def test_an_explicit_eval_series_is_refused_the_default_one_replaced(tmp_path: Path) -> None:
    run = tmp_path / "run.rrd"
    assert invoke_rollo(["square", *SHORT, "-o", str(run)]).returncode == 0
    series = old_file(tmp_path, "s.rrd")
    result = invoke_rollo(["eval", str(run), "--series", str(series)])
    assert result.returncode == 1 and "exists: give --overwrite" in result.stderr
    assert series.read_bytes() == OLD
    default = old_file(tmp_path, "run.eval.rrd")  # eval's own, made again from run.rrd
    assert invoke_rollo(["eval", str(run)]).returncode == 0
    assert read_recording(default).application_id == paths.APP_SQUARE


@pytest.mark.parametrize(
    "case",
    ["busy port", "bad host", "bad replay input"],
)
def test_a_failing_run_leaves_the_old_recording(tmp_path: Path, case: str) -> None:
    run = old_file(tmp_path)
    if case == "busy port":
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
            busy.bind(("127.0.0.1", 0))
            port = busy.getsockname()[1]
            result = invoke_rollo(["drive", "--listen", f"127.0.0.1:{port}", "-o", str(run), "--overwrite"])
    elif case == "bad host":
        result = invoke_rollo(["square", "--robot", "no-such-host.invalid", "-o", str(run), "--overwrite"])
    else:
        bad = tmp_path / "bad.csv"
        bad.write_text("series,t_rel_s,x_m,y_m,theta_rad\nmeas,zero,1,2,3\n")
        result = invoke_rollo(["replay", str(bad), "--format", "rollo-ekf-run", "-o", str(run), "--overwrite"])
        bad.unlink()
    assert result.returncode == 1, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr
    assert run.read_bytes() == OLD
    only(tmp_path, "run.rrd")


def test_a_failing_run_leaves_no_file(tmp_path: Path) -> None:
    result = invoke_rollo(["square", "--robot", "no-such-host.invalid", "-o", str(tmp_path / "new.rrd")])
    assert result.returncode == 1
    only(tmp_path)


@pytest.mark.slow
def test_sigterm_mid_run_keeps_a_valid_recording(tmp_path: Path) -> None:
    run = old_file(tmp_path)
    process = start_rollo(["square", "--realtime", *SHORT, "-o", str(run), "--overwrite"])
    wait_for_line(process.stderr, "square test of order 1", 30.0)
    time.sleep(1.0)
    process.send_signal(signal.SIGTERM)
    process.communicate(timeout=20)
    assert process.returncode == 130
    recording = read_recording(run)
    assert recording.rows(paths.DATAGRAM) >= 10  # what went out, and the stop burst
    only(tmp_path, "run.rrd", "run.rbl")


@pytest.mark.wallclock
@pytest.mark.slow
def test_a_full_disk_stops_the_run_and_keeps_what_was_written(small_disk: Path) -> None:
    run = small_disk / "run.rrd"
    started = time.monotonic()
    result = run_rollo(["square", "--order", "2", "-o", str(run)])
    took = time.monotonic() - started
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert lines[-1].startswith(f"rollo square: error: cannot write '{run}': No space left on device; the ")
    assert "KiB recorded before it are kept" in lines[-1]
    assert "Traceback" not in result.stderr and "File-writer" not in result.stderr
    recording = read_recording(run)  # what was written before the failure reads back
    times = recording.times_s(paths.TRUTH_POSE)
    print(f"disk full: exit after {took:.1f} s; readable up to +{times[-1] - times[0]:.1f} s of the run")
    assert times[-1] - times[0] > 5.0
    assert took < 30.0
    checked = run_rollo(["check", str(run)])
    assert checked.returncode in (0, 1) and "Traceback" not in checked.stderr, checked.stderr


def test_the_run_origin_is_written_before_any_row(tmp_path: Path) -> None:
    # a file cut short keeps its stamps: the origin they are read from is on disk before any row
    # (Rerun holds static chunks back until a flush; the full-disk test above lost it once)
    from rerun.chunk import RrdReader

    run = tmp_path / "run.rrd"
    assert invoke_rollo(["square", "--order", "1", *SHORT, "-o", str(run)]).returncode == 0
    chunks = [(str(c.entity_path), c.is_static) for c in RrdReader(str(run)).stream()]
    first_row = next(i for i, (_, static) in enumerate(chunks) if not static)
    assert (f"/__properties/{paths.SETTINGS_PROPERTY}", True) in chunks[:first_row], chunks[: first_row + 1]


@pytest.mark.slow
def test_a_full_disk_never_replaces_an_older_recording_with_a_cut_one(small_disk: Path) -> None:
    # issue 23, item 5: an --overwrite run that fills the disk leaves the older recording as it
    # was; the new run's whole messages are kept beside it, under a name that says what they are
    run = small_disk / "run.rrd"
    older = bytes(range(256)) * 2048  # half a MiB of an older recording
    run.write_bytes(older)
    result = run_rollo(["square", "--order", "2", "-o", str(run), "--overwrite"])
    assert result.returncode == 1
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith(f"rollo square: error: cannot write '{run}': No space left on device; ")
    assert f"'{run}' is kept as it was" in last, last
    assert "Traceback" not in result.stderr
    assert run.read_bytes() == older
    assert sorted(p.name for p in small_disk.iterdir()) == ["run.incomplete.rrd", "run.rrd"]
    cut = read_recording(small_disk / "run.incomplete.rrd")  # whole messages: it reads back
    assert cut.rows(paths.TRUTH_POSE) > 0


@pytest.mark.slow
def test_a_full_disk_keeps_an_older_eval_series(small_disk: Path, tmp_path: Path) -> None:
    run = tmp_path / "run.rrd"
    assert invoke_rollo(["square", *SHORT, "-o", str(run)]).returncode == 0
    (small_disk / "fill").write_bytes(bytes(2040 * 1024))  # a few KiB left: less than a series
    series = small_disk / "s.rrd"
    series.write_bytes(OLD)
    result = run_rollo(["eval", str(run), "--series", str(series), "--overwrite"])
    assert result.returncode == 1
    assert (
        result.stderr.strip().splitlines()[-1] == f"rollo eval: error: cannot write {series}: No space left on device"
    )
    assert series.read_bytes() == OLD
    assert sorted(p.name for p in small_disk.iterdir()) == ["fill", "s.rrd"]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["square", "--sim-seed", "-5"], "Invalid value for '--sim-seed': -5 is not in the range"),
        (["square", "--order", "1000000", "--forward-time", "0.0001"], "Invalid value for '--order'"),
        (["square", "--forward-time", "0.0001"], "Invalid value for '--forward-time': must be 0.1..3600 s"),
        (["square", "--mocap-noise", "nan"], "every number must be finite"),
        (["square", "--mocap-outage", "inf,10"], "expected finite numbers START,LENGTH"),
        (["drive", "--rate", "1e9"], "--rate must be in (0, 100] Hz, got 1e+09"),
        (["sim", "--sim-mocap-rate", "1e9"], "mocap rate (1..1000 Hz)"),
        (["replay", str(EKF_RUN), "--vicon-seed", "-1"], "Invalid value for '--vicon-seed': -1 is not in the range"),
        (["replay", str(EKF_RUN), "--vicon-noise", "nan,1"], "expected finite numbers M,DEG, got 'nan,1'"),
        (["replay", str(EKF_RUN), "--vicon-outage", "inf,10"], "expected finite numbers EVERY,LENGTH"),
        (["replay", str(EKF_RUN), "--mocap-rate", "1e9"], "must be more than 0 and at most 1000 Hz"),
        (["calibrate", str(EKF_RUN), "--fraction", "nan"], "Invalid value for '--fraction'"),
    ],
)
def test_bad_numbers_are_one_line_usage_errors(tmp_path: Path, args: list[str], message: str) -> None:
    run = old_file(tmp_path)
    result = invoke_rollo([*args, "-o", str(run), "--overwrite"])
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"rollo {args[0]}: error: ") and message in lines[0], lines
    assert run.read_bytes() == OLD


@pytest.mark.wallclock
def test_an_unreachable_viewer_is_one_line(tmp_path: Path) -> None:
    started = time.monotonic()
    result = invoke_rollo(["square", "--connect", "rerun+http://127.0.0.1:1/proxy", "-o", str(tmp_path / "x.rrd")])
    assert time.monotonic() - started < 15.0
    assert result.returncode == 1
    assert (
        result.stderr.strip() == "rollo square: error: no viewer at rerun+http://127.0.0.1:1/proxy: Connection refused"
    )
    only(tmp_path)


def test_the_simulator_listens_on_loopback_only(tmp_path: Path) -> None:
    result = invoke_rollo(["sim", "--listen", "0.0.0.0:9", "--duration", "1", "-o", str(tmp_path / "x.rrd")])
    assert result.returncode == 1
    assert result.stderr.strip() == "rollo sim: error: the simulator listens on loopback only, not 0.0.0.0:9"


@pytest.mark.wallclock
def test_ready_file_says_the_port_once_commands_are_taken(receiver: Receiver, tmp_path: Path) -> None:
    ready = tmp_path / "ready"
    process, port = start_drive(receiver, tmp_path, "--ready-file", str(ready))
    try:
        deadline = time.monotonic() + 30.0
        while not ready.exists() and time.monotonic() < deadline:
            time.sleep(0.02)
        assert ready.read_text() == f"127.0.0.1:{port}\n" and port > 0  # the ready line's port
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            sent = time.monotonic()
            tx.sendto(b"0.3 0", ("127.0.0.1", port))
        arrival = receiver.wait_for(bytes.fromhex("7C 56 25"), timeout_s=2.0, after_s=sent)
        assert arrival is not None and arrival.t_s - sent < 0.1  # the first command counts, at once
    finally:
        process.send_signal(signal.SIGTERM)
        process.communicate(timeout=20)


@pytest.mark.wallclock
@pytest.mark.slow
def test_one_forged_natnet_frame_cannot_stop_the_filter(receiver: Receiver, tmp_path: Path) -> None:
    sim, natnet_port = start_motive_stand_in(tmp_path)
    run = tmp_path / "localize.rrd"
    try:
        localize = start_rollo(
            [
                "localize",
                "--listen",
                LISTEN_ANY,
                "--robot",
                f"127.0.0.1:{receiver.port}",
                "--mocap",
                f"natnet://127.0.0.1:{natnet_port}",
                "-o",
                str(run),
            ]
        )
        try:
            commands = port_in(wait_for_line(localize.stderr, "rollo localize: commands on udp", 30.0))
            time.sleep(1.0)
            # a frame number the stream has not had (one it had is dropped as a duplicate, unread)
            forged = Frame(10**6, (RigidBody(1, (5.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True),), 0.0, 10**10,
                           10**10, 10**10, 0)  # fmt: skip
            forged_at = time.time()
            # from the server's host to where Motive sends unicast frames: the client's own socket
            # (and the robot link's, which ignores it)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                for port in udp_ports_of(localize.pid) - {commands}:
                    tx.sendto(encode_frame(forged, (3, 0)), ("127.0.0.1", port))
            time.sleep(2.0)
        finally:
            localize.send_signal(signal.SIGTERM)
            _, err = localize.communicate(timeout=20)
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.communicate(timeout=20)
    assert "rejected" in err and "jumped" in err, err
    recording = read_recording(run)
    after = recording.estimate_rows().t_s > forged_at + 0.5
    print(f"forged frame: {int(after.sum())} estimate rows after it")
    assert after.sum() > 20  # 25 Hz for 1.5 s: the filter goes on


@pytest.mark.slow
def test_an_output_another_rollo_is_writing_is_refused(tmp_path: Path) -> None:
    # issue 23, item 6: two runs with the same -o both exited 0 and could mix their outputs
    from rollo.io.claim import claim_output

    run = tmp_path / "run.rrd"
    claim_output(run)  # this process writes it now
    result = run_rollo(["square", *SHORT, "-o", str(run)])
    assert result.returncode == 1
    assert result.stderr.strip() == (
        f"rollo square: error: '{run}' is being written by another rollo now: wait for it to end, or give another name"
    )
    (tmp_path / "link.rrd").symlink_to(run)  # another name of the same output
    result = run_rollo(["square", *SHORT, "-o", str(tmp_path / "link.rrd"), "--overwrite"])
    assert result.returncode == 1 and "is being written by another rollo now" in result.stderr
    tum = tmp_path / "est.tum"
    claim_output(tum)
    result = run_rollo(["replay", str(EKF_RUN), "-o", str(tmp_path / "other.rrd"), "--tum", str(tum)])
    assert result.returncode == 1 and f"'{tum}' is being written by another rollo now" in result.stderr
    only(tmp_path, "link.rrd")


@pytest.mark.slow
def test_a_long_file_name_is_written_and_a_non_utf8_one_read_back(tmp_path: Path) -> None:
    # issue 23, item 6: a valid 250-byte name was refused (the partial file's suffix made it too
    # long); a name that is not UTF-8 was written by replay, and check could not read it
    long_name = "r" * 246 + ".rrd"
    assert len(long_name.encode()) == 250
    result = invoke_rollo(["square", *SHORT, "-o", str(tmp_path / long_name)])
    assert result.returncode == 0, result.stderr
    assert run_rollo(["check", str(tmp_path / long_name)]).returncode == 0
    odd = os.fsdecode(b"lauf-\xe9t\xe9.rrd")  # Latin-1 bytes: not UTF-8
    for args in (["square", *SHORT, "-o", str(tmp_path / odd)], ["check", str(tmp_path / odd)]):
        done = subprocess.run(rollo_command(*args), capture_output=True, timeout=120, cwd=tmp_path, check=False)
        assert done.returncode == 0, done.stderr  # the name printed as its bytes are
        assert b"Traceback" not in done.stderr


@pytest.mark.slow
def test_a_drive_ended_by_a_full_disk_says_so_and_stops_the_robot(receiver: Receiver, small_disk: Path) -> None:
    # issue 23, item 14: a drive ended by a full disk printed "drive end (duration reached)"
    (small_disk / "fill").write_bytes(bytes(1700 * 1024))  # ~300 KiB left: full within seconds
    process, port = start_drive(receiver, small_disk, "--duration", "60")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            for k in range(600):  # at most a minute: the 2 MiB disk fills within seconds
                if process.poll() is not None:
                    break
                tx.sendto(b"0.3 0.1" if k % 20 < 10 else b"0.3 -0.1", ("127.0.0.1", port))
                time.sleep(0.1)
        _, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate(timeout=20)
    assert process.returncode == 1, err
    lines = err.strip().splitlines()
    assert lines[-2].startswith("drive end (stopped by the error below): "), lines[-3:]
    assert lines[-1].startswith(f"rollo drive: error: cannot write '{small_disk / 'drive.rrd'}': No space left")
    receiver.collect(count=10_000, timeout_s=0.3)
    assert [a.data for a in receiver.arrivals][-10:] == [bytes.fromhex("7B 50 10")] * 10


def test_no_socket_of_a_live_run_listens_on_every_interface(receiver: Receiver, tmp_path: Path) -> None:
    # issue 23, item 14: the send socket was bound to 0.0.0.0 by its first sendto
    process = start_rollo(
        ["drive", "--listen", LISTEN_ANY, "--robot", f"127.0.0.1:{receiver.port}", "-o", str(tmp_path / "d.rrd")]
    )
    try:
        port = port_in(wait_for_line(process.stderr, "rollo drive: commands on udp", 30.0))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(b"0.3 0", ("127.0.0.1", port))
        assert receiver.wait_for(bytes.fromhex("7C 56 25"), timeout_s=5.0) is not None  # the link has sent
        addresses = [address for address, _ in udp_sockets_of(process.pid)]
    finally:
        process.send_signal(signal.SIGINT)
        process.communicate(timeout=20)
    assert addresses and all(a == "127.0.0.1" for a in addresses), addresses

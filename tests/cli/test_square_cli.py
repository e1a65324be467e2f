"""``rollo square`` end to end: real UDP on loopback, real .rrd read back with rerun.chunk."""

from __future__ import annotations

import itertools
import math
import re
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from rollo.record import paths
from rollo.record.reader import read_recording
from tests.conftest import Receiver, invoke_rollo, run_rollo, start_rollo
from tests.test_square import expected_wire

STOP = bytes.fromhex("7B 50 10")


def test_order_2_on_the_wire_with_timing(receiver: Receiver, tmp_path: Path) -> None:
    forward_s, turn_s = 0.3, 0.2
    process = start_rollo(
        [
            "square",
            "--order",
            "2",
            "--robot",
            f"127.0.0.1:{receiver.port}",
            "--forward-time",
            str(forward_s),
            "--turn-time",
            str(turn_s),
            "-o",
            str(tmp_path / "wire.rrd"),
        ]
    )
    try:
        arrivals = receiver.collect(count=61, timeout_s=30.0)
        out, err = process.communicate(timeout=30.0)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert [a.data for a in arrivals] == expected_wire(2)
    # Group starts: every command is a group of 3 (the stop of 10); the gap between groups is the
    # held duration of the earlier group.
    starts = [arrivals[i].t_s for i in range(0, 52, 3)]  # 17 groups of 3, then the stop burst
    held = [forward_s, turn_s] * 4 + [2 * turn_s] + [forward_s, turn_s] * 4
    gaps = [b - a for a, b in itertools.pairwise(starts)]
    assert gaps == pytest.approx(held, abs=0.04)
    # within a group, 10 ms apart
    assert arrivals[1].t_s - arrivals[0].t_s == pytest.approx(0.01, abs=0.008)
    assert "no ground truth" in out
    assert "61 datagrams" in out
    # not a terminal: one progress line per step
    progress = [line for line in err.splitlines() if "s left of this step" in line]
    assert len(progress) == 17
    assert progress[0].startswith("square 1 (cw): leg 1 forward | ")
    assert progress[8].startswith("square 1: turn-around | ")
    recording = read_recording(tmp_path / "wire.rrd")
    assert recording.rows(paths.DATAGRAM) == 61


@pytest.fixture(scope="module")
def simulated_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, float]:
    folder = tmp_path_factory.mktemp("sim")
    started = time.monotonic()
    result = run_rollo(
        ["square", "--order", "2", "--radius-ratio", "1.01", "--seed", "5", "-o", str(folder / "run.rrd")],
        timeout_s=120.0,
    )
    elapsed = time.monotonic() - started
    assert result.returncode == 0, result.stderr
    return folder / "run.rrd", result.stdout, elapsed


def test_default_timings_finish_in_seconds_on_the_virtual_clock(
    simulated_run: tuple[Path, str, float],
) -> None:
    _, out, elapsed = simulated_run
    assert elapsed < 20.0  # 260 s of commands
    assert "UMBmark summary (ground truth: simulator)" in out
    assert re.search(r"E_max,syst = \d+\.\d mm", out)


def test_recording_holds_the_documented_streams(simulated_run: tuple[Path, str, float]) -> None:
    path, out, _ = simulated_run
    recording = read_recording(path)
    assert recording.application_id == paths.APP_SQUARE
    assert paths.APP_SQUARE in recording.blueprint_application_ids  # default blueprint embedded
    assert paths.entities_of(paths.SQUARE) <= set(recording.entity_paths())
    # one row per datagram sent, and the hex matches the bytes of the plan
    assert recording.rows(paths.DATAGRAM) == 61
    assert [row[0] for row in recording.column(paths.DATAGRAM, "hex")] == [d.hex(" ").upper() for d in expected_wire(2)]
    assert [row[0] for row in recording.column(paths.DATAGRAM, "left_pct")][:3] == [12, 12, 12]
    # the series: one row per datagram, drawn as steps (a command holds until the next)
    assert recording.rows(paths.COMMAND_LEFT_PCT) == 61
    assert recording.rows(paths.WHEEL_SPEED_RIGHT) == 61
    assert recording.scalars(paths.WHEEL_SPEED_LEFT)[:4].tolist() == pytest.approx([9.530818] * 3 + [0.4504605])
    assert recording.scalars(paths.COMMAND_RIGHT_PCT)[-1] == 6.0
    assert recording.static[paths.COMMAND_LEFT_PCT].column("SeriesLines:interpolation_mode").to_pylist() == [[2]]
    # timestamps never go backwards within an entity, in stored order
    assert len(recording.tables) >= 12
    for entity in recording.tables:
        times = recording.times_s(entity)
        assert (times[1:] >= times[:-1]).all(), entity
    # 120 Hz truth over 260 s of commands, the stop burst (9 × 10 ms) and 0.5 s of settling
    truth_rows = recording.rows(paths.TRUTH_POSE)
    assert truth_rows == math.floor((260.0 + 0.09 + 0.5) * 120) + 1
    assert recording.rows(paths.MOCAP_POSE) == truth_rows
    # the phases as a text log
    texts = [row[0] for row in recording.column(paths.EVENTS, "text")]
    assert any("square 1 (cw): leg 1 forward" in t for t in texts)
    assert any("square 1: turn-around" in t for t in texts)
    assert any(t.startswith("stop") for t in texts)
    # the summary, as text and numbers that match what was printed
    assert recording.rows(paths.SUMMARY) == 1
    assert "UMBmark summary" in recording.column(paths.SUMMARY, "text")[0][0]
    e_max = recording.column(paths.SUMMARY_CENTROIDS, "e_max_syst_m")[0][0]
    printed = float(re.search(r"E_max,syst = (\d+\.\d) mm", out).group(1))  # type: ignore[union-attr]
    assert e_max * 1e3 == pytest.approx(printed, abs=0.05)
    directions = recording.column(paths.SUMMARY_SQUARES, "direction")[0]
    assert directions == ["cw", "ccw"]
    assert path.with_suffix(".rbl").stat().st_size > 0
    # the live filter: an estimate at every 25 Hz measurement, tracking the truth
    t_est, est = recording.estimate_rows()
    assert len(t_est) == pytest.approx(260.5 * 25, abs=5)
    t_true, true = recording.times_s(paths.TRUTH_POSE), recording.vectors(paths.TRUTH_POSE, "origins")
    error = np.hypot(est[:, 0] - np.interp(t_est, t_true, true[:, 0]), est[:, 1] - np.interp(t_est, t_true, true[:, 1]))
    assert error.mean() < 0.002
    assert recording.rows(paths.DEAD_RECKONING_POSE) > 0


def test_same_seed_same_run(tmp_path: Path) -> None:
    outs = []
    for name in ("a", "b"):
        result = run_rollo(
            [
                "square",
                "--forward-time",
                "2",
                "--turn-time",
                "1",
                "--seed",
                "9",
                "-o",
                str(tmp_path / f"{name}.rrd"),
            ]
        )
        assert result.returncode == 0, result.stderr
        outs.append(result.stdout.splitlines()[:4])
    assert outs[0] == outs[1]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--order", "0"], "--order"),
        (["--forward-time", "-1"], "--forward-time"),
        (["--turn-time", "-0.5"], "--turn-time"),
        (["--speed", "13"], "--speed"),
        (["--robot", "no..such-host"], "cannot resolve host"),
        (["-o", "/nonexistent-folder/run.rrd"], "does not exist"),
        (["--radius-ratio", "0"], "radius ratio"),
    ],
)
def test_bad_input_is_one_line_and_non_zero(args: list[str], message: str, tmp_path: Path) -> None:
    if "-o" not in args:
        args = [*args, "-o", str(tmp_path / "bad.rrd")]
    result = run_rollo(["square", *args])
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert message in lines[0]
    assert "Traceback" not in result.stderr


def test_unwritable_output() -> None:
    # /proc takes no new files, not even from root.
    result = invoke_rollo(["square", "-o", "/proc/rollo-run.rrd"])
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("rollo square: error: cannot write '/proc/rollo-run.rrd'")


def test_output_into_a_file_path_that_is_a_folder(tmp_path: Path) -> None:
    (tmp_path / "x.rrd").mkdir()
    result = run_rollo(["square", "-o", str(tmp_path / "x.rrd")])
    assert result.returncode != 0
    folder = tmp_path / "x.rrd"
    assert result.stderr.strip().splitlines() == [
        f"rollo square: error: Invalid value for '-o' / '--output': File '{folder}' is a directory. (see --help)"
    ]


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM", "SIGHUP"])
def test_signal_stops_the_robot_and_keeps_the_recording(signame: str, receiver: Receiver, tmp_path: Path) -> None:
    output = tmp_path / "stopped.rrd"
    process = start_rollo(
        ["square", "--robot", f"127.0.0.1:{receiver.port}", "--forward-time", "20", "-o", str(output)]
    )
    try:
        receiver.collect(count=3, timeout_s=20.0)
        assert len(receiver.arrivals) == 3  # first command sent, now holding for 20 s
        process.send_signal(getattr(signal, signame))
        receiver.collect(count=13, timeout_s=10.0)
        out, err = process.communicate(timeout=20.0)
    finally:
        process.kill()
    assert [a.data for a in receiver.arrivals[3:]] == [STOP] * 10
    assert f"interrupted by {signame}: stop datagram sent 10 times, recording kept" in out
    assert process.returncode == 130
    assert "Traceback" not in err
    recording = read_recording(output)
    assert recording.rows(paths.DATAGRAM) == 13
    texts = [row[0] for row in recording.column(paths.EVENTS, "text")]
    assert any(f"stopped early ({signame})" in t for t in texts)
    assert not math.isnan(recording.times_s(paths.DATAGRAM)[-1])


def test_live_filter_options(tmp_path: Path) -> None:
    rows = {}
    for rate in ("25", "50"):
        out = tmp_path / f"f{rate}.rrd"
        result = run_rollo(
            [
                "square",
                "--forward-time",
                "2",
                "--turn-time",
                "2",
                "--q",
                "0.05",
                "--r",
                "0.01,0.01,0.02",
                "--mocap-rate",
                rate,
                "-o",
                str(out),
            ]
        )
        assert result.returncode == 0, result.stderr
        rows[rate] = read_recording(out).rows(paths.state_entity("x_m"))  # the filter's rows
    assert rows["25"] == pytest.approx((16.0 + 0.09 + 0.5) * 25, abs=3)  # commands, stop burst, settling
    assert rows["50"] == pytest.approx(2 * rows["25"], abs=3)
    for bad, hint in ((["--gate", "0"], "--gate"), (["--q", "-1"], "--q"), (["--r", "1,2"], "--r")):
        result = invoke_rollo(["square", *bad, "-o", str(tmp_path / "bad.rrd")])
        assert result.returncode == 2
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and hint in lines[0], result.stderr

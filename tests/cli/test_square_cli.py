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

from rollo.filter.params import read_params
from rollo.record import paths
from rollo.record.reader import read_recording
from tests.conftest import Receiver, invoke_rollo, run_rollo, start_rollo
from tests.test_square import expected_wire, ticks_after

STOP = bytes.fromhex("7B 50 10")


@pytest.mark.wallclock
@pytest.mark.slow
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
    wire = expected_wire(2, held_s=(forward_s, turn_s))
    try:
        arrivals = receiver.collect(count=len(wire), timeout_s=30.0)
        out, err = process.communicate(timeout=30.0)
    finally:
        process.kill()
    assert process.returncode == 0, err
    # each command 3 times, then again at every 0.1 s tick while it holds (issue 26: a driver or
    # watchdog in the path sees a live command); the stop 10 times
    assert [a.data for a in arrivals] == wire
    assert len(wire) == 61 + 8 * 2 + 8 * 1 + 3  # 2 more per 0.3 s leg, 1 per 0.2 s turn, 3 in the turn-around
    # the original's bytes: forward 7C 55 11, and the turns carry the 12 % bytes too
    assert [arrivals[i].data.hex(" ").upper() for i in (0, 5, len(wire) - 11, len(wire) - 1)] == [
        "7C 55 11",
        "7F 55 11",
        "7E 55 11",
        "7B 50 10",
    ]
    # Group starts: the gap between groups is the held duration of the earlier group; inside a
    # group the repeats 10 ms apart, then one a tick
    held = [forward_s, turn_s] * 4 + [2 * turn_s] + [forward_s, turn_s] * 4
    sizes = [3 + ticks_after(d) for d in held]
    starts = [arrivals[sum(sizes[:k])].t_s for k in range(len(held) + 1)]  # the stop burst's first last
    gaps = [b - a for a, b in itertools.pairwise(starts)]
    assert gaps == pytest.approx(held, abs=0.04)
    assert arrivals[1].t_s - arrivals[0].t_s == pytest.approx(0.01, abs=0.008)
    assert arrivals[3].t_s - arrivals[0].t_s == pytest.approx(0.1, abs=0.04)  # the first tick's
    assert "no ground truth" in out
    assert f"{len(wire)} datagrams" in out
    # not a terminal: one progress line per step
    progress = [line for line in err.splitlines() if "s left of this step" in line]
    assert len(progress) == 17
    assert progress[0].startswith("square 1 (cw): leg 1 forward | ")
    assert progress[8].startswith("square 1: turn-around | ")
    recording = read_recording(tmp_path / "wire.rrd")
    assert recording.rows(paths.DATAGRAM) == len(wire)


@pytest.fixture(scope="module")
def simulated_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str, float]:
    folder = tmp_path_factory.mktemp("sim")
    started = time.monotonic()
    result = invoke_rollo(
        ["square", "--order", "2", "--radius-ratio", "1.01", "--sim-seed", "5", "-o", str(folder / "run.rrd")]
    )
    elapsed = time.monotonic() - started
    assert result.returncode == 0, result.stderr
    return folder / "run.rrd", result.stdout, elapsed


@pytest.mark.wallclock
@pytest.mark.slow
def test_default_timings_finish_in_seconds_on_the_virtual_clock(
    simulated_run: tuple[Path, str, float],
) -> None:
    _, out, elapsed = simulated_run
    assert elapsed < 20.0  # 260 s of commands
    assert "UMBmark summary (ground truth: simulator)" in out
    assert re.search(r"E_max,syst = \d+\.\d mm", out)


@pytest.mark.slow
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
    assert recording.rows(paths.WHEEL_SPEEDS) == 61
    assert recording.scalar_rows(paths.WHEEL_SPEEDS, 2)[:4, 0].tolist() == pytest.approx([9.530818] * 3 + [0.4504605])
    assert recording.scalars(paths.COMMAND_RIGHT_PCT)[-1] == 6.0
    assert recording.static[paths.COMMAND_LEFT_PCT].column("SeriesLines:interpolation_mode").to_pylist() == [[2]]
    # timestamps never go backwards within an entity, in stored order (but the events: the
    # filter's notes are logged at the end, stamped when they held, as check knows)
    assert len(recording.tables) >= 12
    for entity in set(recording.tables) - {paths.EVENTS}:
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
    rows = recording.estimate_rows()
    t_est, est = rows.t_s, rows.pose
    assert len(t_est) == pytest.approx(260.5 * 25, abs=5)
    t_true, true = recording.times_s(paths.TRUTH_POSE), recording.vectors(paths.TRUTH_POSE, "positions")
    error = np.hypot(est[:, 0] - np.interp(t_est, t_true, true[:, 0]), est[:, 1] - np.interp(t_est, t_true, true[:, 1]))
    assert error.mean() < 0.002
    assert recording.rows(paths.DEAD_RECKONING_POSE) > 0


@pytest.mark.slow
def test_same_seed_same_run(tmp_path: Path) -> None:
    outs = []
    for name in ("a", "b"):
        result = invoke_rollo(
            [
                "square",
                "--forward-time",
                "2",
                "--turn-time",
                "1",
                "--sim-seed",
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
        (["--leg-length", "0"], "--leg-length"),
        (["--turn-angle", "400"], "--turn-angle"),
        (["--leg-length", "1", "--forward-time", "3"], "--forward-time times a leg, --leg-length ends it"),
        (["--turn-angle", "90", "--turn-time", "3"], "--turn-time times a leg, --turn-angle ends it"),
    ],
)
def test_bad_input_is_one_line_and_non_zero(args: list[str], message: str, tmp_path: Path) -> None:
    if "-o" not in args:
        args = [*args, "-o", str(tmp_path / "bad.rrd")]
    result = invoke_rollo(["square", *args])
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


@pytest.mark.slow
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


@pytest.mark.slow
def test_live_filter_options(tmp_path: Path) -> None:
    rows = {}
    for rate in ("25", "50"):
        out = tmp_path / f"f{rate}.rrd"
        result = invoke_rollo(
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


def _e_max_mm(stdout: str) -> float:
    found = re.findall(r"^E_max,syst = ([0-9.]+) mm$", stdout, re.MULTILINE)
    assert len(found) == 1, stdout
    return float(found[0])


@pytest.mark.slow
def test_the_umbmark_loop_closes_the_square(tmp_path: Path) -> None:
    """Borenstein & Feng's procedure on a Rollo with E_d 1.02 and a 22 mm axle: a closed-loop
    square of order 2 on the nominal model, calibrate on it, the same square on the fit."""
    robot = ["--radius-ratio", "1.02", "--axle-length", "0.022", "--sim-seed", "3"]
    square = ["square", "--order", "2", "--leg-length", "1.81", "--turn-angle", "90", *robot]
    before = invoke_rollo([*square, "-o", str(tmp_path / "before.rrd")])
    assert before.returncode == 0, before.stderr
    assert "closed loop on the dead reckoning of the nominal wheel model: legs of 1.81 m, turns of 90°" in before.stdout
    # seconds of wall time on the virtual clock: not silent (issue 26), one line a step off a terminal
    progress = [line for line in before.stderr.splitlines() if "s left of this step" in line]
    assert len(progress) == 17 and progress[0].startswith("square 1 (cw): leg 1 forward | "), before.stderr
    fitted = invoke_rollo(["calibrate", str(tmp_path / "before.rrd"), "-o", str(tmp_path / "p.toml")])
    assert fitted.returncode == 0, fitted.stderr
    ratio, axle_m = read_params(tmp_path / "p.toml").odometry.rollo_wheels()
    assert ratio == pytest.approx(1.02, abs=1e-3) and axle_m == pytest.approx(0.022, abs=1e-4)  # with wheel noise
    after = invoke_rollo([*square, "--params", str(tmp_path / "p.toml"), "-o", str(tmp_path / "after.rrd")])
    assert after.returncode == 0, after.stderr
    assert "closed loop on the dead reckoning of the fitted odometry (--params)" in after.stdout
    e_before, e_after = _e_max_mm(before.stdout), _e_max_mm(after.stdout)
    assert e_before > 5000.0  # the nominal model's straight 12/12 legs curve by 93° on this robot
    assert e_after * 10.0 <= e_before, (e_before, e_after)
    # the closed loop's commands are in the recording, and the events say how each leg ended
    recording = read_recording(tmp_path / "after.rrd")
    assert recording.rows(paths.DATAGRAM) > 1000
    assert any(
        "square 1 (cw): leg 1 forward (closed loop to 1.81 m on dead reckoning" in text
        for text in (row[0] for row in recording.column(paths.EVENTS, "text"))
    )


@pytest.mark.wallclock
@pytest.mark.slow
def test_closed_loop_on_the_wire(receiver: Receiver, tmp_path: Path) -> None:
    """A short closed-loop square on real UDP, wall clock: each leg ends when the model has driven
    5 cm (0.69 s at 12/12), each turn when it has turned 10° (0.65 s ccw), on the original's bytes."""
    process = start_rollo(
        [
            "square",
            "--robot",
            f"127.0.0.1:{receiver.port}",
            "--leg-length",
            "0.05",
            "--turn-angle",
            "10",
            "-o",
            str(tmp_path / "wire.rrd"),
        ]
    )
    try:
        out, err = process.communicate(timeout=30.0)
    finally:
        process.kill()
    assert process.returncode == 0, err
    arrivals = receiver.ending_with([STOP] * 10, timeout_s=5.0)
    data = [a.data for a in arrivals]
    assert data[-10:] == [STOP] * 10
    # a new command goes out 3 times 10 ms apart, then once a tick while it holds
    assert data[:4] == [bytes.fromhex("7C 55 11")] * 4
    assert arrivals[3].t_s - arrivals[0].t_s == pytest.approx(0.1, abs=0.03)
    changes = [i for i in range(1, len(data)) if data[i] != data[i - 1]]
    kinds = [data[i][0] for i in [0, *changes]]
    assert kinds == [0x7C, 0x7E] * 4 + [0x7B]  # nominal model: 12/12 is straight enough, no mix
    assert {data[i] for i in changes[:-1]} == {bytes.fromhex("7E 55 11"), bytes.fromhex("7C 55 11")}
    starts = [arrivals[0].t_s] + [arrivals[i].t_s for i in changes]
    held = np.diff(starts)
    assert held[0::2] == pytest.approx([0.05 / 0.0724] * 4, abs=0.04)  # legs
    assert held[1::2] == pytest.approx([math.radians(10) / 0.268] * 4, abs=0.04)  # turns (the first ±2 mrad)
    assert "no ground truth" in out  # a robot without mocap: no summary, so no closed-loop line either
    # the plan's length is the model's estimate: said to a tenth of a second
    assert re.search(r"square test of order 1 on .+, \d+\.\d s of commands$", err, re.MULTILINE), err

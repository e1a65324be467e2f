"""The regression against the original: its logged EKF estimates, reproduced through the CLI."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from rollo.formats.rollo2016 import read_ekf_run
from rollo.formats.tum import read_tum
from rollo.record import paths
from rollo.record.pose_log import GLYPH_STEP_S
from rollo.record.reader import read_recording
from tests.conftest import DATASETS, invoke_rollo

EKF_RUNS = DATASETS / "rollo_2016" / "ekf_runs_280216"
pytestmark = pytest.mark.skipif(not EKF_RUNS.is_dir(), reason=f"2016 EKF runs not found at {EKF_RUNS}")

REQUIRED = [  # run, q, r
    ("01F19-EKF-q0-1-r0-1wrttime", "0.1", "0.1"),
    ("05fL12R19-EKF-q1-r10wrttime", "1", "10"),
    ("05fL19R12-EKF-q-1-0-r10wrttime", "1", "10"),
    ("07fL12R19-EKF-q100-r10wrttime", "100", "10"),
]


def replay(run: str, q: str, r: str, tmp_path: Path, *extra: str) -> tuple[str, Path]:
    tum = tmp_path / f"{run}.txt"
    result = invoke_rollo(
        [
            "replay",
            str(EKF_RUNS / f"{run}.csv"),
            "--format",
            "rollo-ekf-run",
            "--timing",
            "seed",
            "--q",
            q,
            "--r",
            r,
            "--init",
            "logged",
            "--loop-phase",
            "auto",
            "--tum",
            str(tum),
            *extra,
        ]
    )
    assert result.returncode == 0, result.stderr
    return result.stdout, tum


def score(run: str, tum: Path) -> tuple[float, float, float]:
    """Coverage, mean position error, mean heading error of a TUM file against the logged ekf."""
    logged = read_ekf_run(EKF_RUNS / f"{run}.csv").ekf
    written = read_tum(tum)
    t, x, y, theta = written.t_s, written.pose[:, 0], written.pose[:, 1], written.theta
    lt, lx = logged.t_s[1:], logged.pose[1:]  # the first logged row is the start
    index = np.clip(np.searchsorted(t, lt - 1e-6), 0, len(t) - 1)
    hit = np.abs(t[index] - lt) < 1e-6
    position = np.hypot(x[index] - lx[:, 0], y[index] - lx[:, 1])[hit]
    heading = np.abs(np.angle(np.exp(1j * (theta[index] - lx[:, 2]))))[hit]
    return float(hit.mean()), float(position.mean()), float(heading.mean())


@pytest.mark.slow
@pytest.mark.parametrize(("run", "q", "r"), REQUIRED)
def test_reproduces_the_logged_estimate(run: str, q: str, r: str, tmp_path: Path) -> None:
    out, tum = replay(run, q, r, tmp_path)
    phase_ms = int(re.search(r"loop phase: auto → (\d+) ms", out).group(1))  # type: ignore[union-attr]
    assert 0 <= phase_ms < 100
    coverage, position_m, heading_rad = score(run, tum)
    assert coverage >= 0.85
    assert position_m <= 1e-3
    assert heading_rad <= 1e-3
    # what rollo printed agrees with the independent scoring above
    printed = re.search(r"mean position error ([\d.]+) mm", out)
    assert printed is not None and float(printed.group(1)) == pytest.approx(position_m * 1e3, abs=1e-4)


@pytest.mark.slow
def test_the_ambiguous_run_is_reported(tmp_path: Path) -> None:
    # 03: robot still and r = 100, so the filter barely corrects; reported, not required.
    out, tum = replay("03fL12R19-EKF-q0-1-r100wrttime", "0.1", "100", tmp_path, "--meas-offset", "-1")
    coverage, _, _ = score("03fL12R19-EKF-q0-1-r100wrttime", tum)
    assert coverage >= 0.85
    assert "compared at" in out


@pytest.mark.slow
def test_replay_recording_holds_the_filter_streams(tmp_path: Path) -> None:
    output = tmp_path / "replay.rrd"
    run = str(EKF_RUNS / f"{REQUIRED[0][0]}.csv")
    result = invoke_rollo(["replay", run, "--timing", "seed", "--loop-phase", "0.065", "-o", str(output)])
    assert result.returncode == 0, result.stderr
    recording = read_recording(output)
    assert recording.application_id == paths.APP_REPLAY
    assert paths.entities_of(paths.REPLAY) <= set(recording.entity_paths())
    updates = recording.rows(paths.state_entity("x_m"))  # every row of the filter
    assert updates == 91
    t = recording.times_s(paths.state_entity("x_m"))
    slots = np.floor((t - t[0]) / 0.25)  # ellipses are drawn at most every 0.25 s of data
    assert recording.rows(paths.ESTIMATE_ELLIPSE) == len(np.unique(slots))
    glyph_slots = np.floor((t - t[0]) / GLYPH_STEP_S)  # the pose glyph at most every 0.1 s
    assert recording.rows(paths.ESTIMATE_POSE) == len(np.unique(glyph_slots))
    strip = np.array(recording.column(paths.ESTIMATE_ELLIPSE, "strips")[0][0])
    assert strip.shape == (21, 3)
    for axis in paths.STATE_AXES:
        bands = recording.scalar_rows(paths.state_entity(axis), 3)  # estimate, +2σ, −2σ
        assert bands.shape == (updates, 3) and np.all(bands[:, 1] >= bands[:, 0]) and np.all(bands[:, 2] <= bands[:, 0])
    assert recording.rows(paths.NIS_VALUE) == updates
    assert t[0] > 1.45e9  # 2016 on the timeline
    run_s = recording.tables[paths.state_entity("x_m")].column(paths.RUN_TIMELINE).to_numpy()
    # and seconds from the start on the run's: its first row comes one 10 Hz tick after the start
    assert np.timedelta64(0, "ns") < run_s[0] < np.timedelta64(200, "ms")


def test_replay_bad_input_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.csv"
    bad.write_text("nope\n")
    result = invoke_rollo(["replay", str(bad)])
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f"rollo replay: error: {bad}: not a format rollo knows from its content; give --format"
        " (rollo-ekf-run, rollo-mocap-log, rrd, mrclam, rosbag)"
    ]
    result = invoke_rollo(["replay", str(bad), "--format", "rollo-ekf-run"])
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f"rollo replay: error: {bad}: not a rollo-ekf-run file (expected a 'series,t_rel_s,…' header)"
    ]
    result = invoke_rollo(["replay", str(bad), "--q", "-1"])
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1


def test_replay_never_writes_over_its_input(tmp_path: Path) -> None:
    run = tmp_path / "r.rrd"
    assert (
        invoke_rollo(["replay", str(EKF_RUNS / "05fL19R12-EKF-q-1-0-r10wrttime.csv"), "-o", str(run)]).returncode == 0
    )
    size = run.stat().st_size
    for args in (["-o", str(run)], ["-o", str(tmp_path / "s.rrd"), "--tum", str(run)]):
        result = invoke_rollo(["replay", str(run), "--format", "rrd", *args])
        assert result.returncode == 1
        assert result.stderr.strip() == f"rollo replay: error: {run} is the input: give another output file"
    assert run.stat().st_size == size
    for output, message in ((run, "ends in .toml"), (tmp_path / "p.txt", "ends in .toml")):
        result = invoke_rollo(["calibrate", str(run), "-o", str(output)])
        assert result.returncode == 2 and message in result.stderr
    assert run.stat().st_size == size


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--mocap-rate", "0"], "Invalid value for '--mocap-rate': must be more than 0 and at most 1000 Hz, got 0"),
        (["--vicon-noise", "-1,1"], "--vicon-noise must not be negative, got -1,1"),
        (["--vicon-outage", "10,20"], "--vicon-outage needs 0 < LENGTH < EVERY, got 10,20"),
    ],
)
def test_replay_bad_numbers_say_which(tmp_path: Path, args: list[str], message: str) -> None:
    run = EKF_RUNS / "05fL19R12-EKF-q-1-0-r10wrttime.csv"
    result = invoke_rollo(["replay", str(run), *args, "-o", str(tmp_path / "r.rrd")])
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr

"""``rollo check``: good recordings pass; recordings broken on purpose fail, each for its reason."""

from __future__ import annotations

import json
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

from rollo.filter.types import FilterResult
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.filter_log import log_filter
from rollo.record.reader import read_recording
from rollo.record.style import Styles
from rollo.record.timeline import Timelines
from rollo.robot.protocol import STOP
from rollo.run.check import FAIL, PASS, check_recording, passed
from tests.conftest import DATASETS, invoke_rollo, run_rollo, start_rollo

EPOCH = 1.8e9


def write_run(
    path: Path,
    *,
    reverse_at: int | None = None,
    nan_at: int | None = None,
    signalling_nan_at: int | None = None,
    gap: tuple[float, float] | None = None,
    drop: str | None = None,
    bad_covariance_at: int | None = None,
    stop_burst: int = 10,
) -> Path:
    """A square-kind recording: 25 Hz estimate with covariance and NIS, 120 Hz truth and mocap,
    datagrams ending with a stop burst; each keyword breaks one thing."""
    rec = rr.RecordingStream(paths.APP_SQUARE)
    rec.save(str(path))
    t = np.arange(0, 10, 1 / 120.0)
    if gap is not None:
        t = t[(t < gap[0]) | (t >= gap[0] + gap[1])]
    poses = np.column_stack([0.1 * t, np.zeros_like(t), np.zeros_like(t)])
    stamps = t + EPOCH
    index = [rr.TimeColumn(paths.TIMELINE, timestamp=stamps)]
    xyz = np.column_stack([poses[:, :2], np.zeros(len(t))])
    heading = poses[:, 2].copy()
    if nan_at is not None:
        heading[nan_at] = np.nan
    if drop != paths.TRUTH_POSE:  # position and heading a row
        truth = [*rr.Points3D.columns(positions=xyz), *rr.Scalars.columns(scalars=heading)]
        rec.send_columns(paths.TRUTH_POSE, indexes=index, columns=truth)
    mocap = xyz.astype(np.float32)  # as Rerun stores positions
    if signalling_nan_at is not None:  # a NaN whose cast to float64 raises "invalid" (a flipped bit can make one)
        mocap.view(np.uint32)[signalling_nan_at, 0] = 0x7F800001
    rec.send_columns(paths.MOCAP_POSE, indexes=index, columns=rr.Points3D.columns(positions=mocap))
    k = np.arange(0, len(t), 5)
    n = len(k)
    covariance = np.tile(np.diag([1e-4, 1e-4, 1e-4]), (n, 1, 1))
    if bad_covariance_at is not None:
        covariance[bad_covariance_at] = np.diag([1e-4, -1e-6, 1e-4])
    nis = np.random.default_rng(1).chisquare(3, n)
    estimate = Trajectory(t[k] + EPOCH, poses[k], covariance)
    result = FilterResult(estimate, poses[k], np.zeros((n, 3)), nis, np.ones(n, bool), np.zeros(n, np.int8))
    times = Timelines(EPOCH)
    times.state_origin(rec)  # its rows on the run timeline; the rest above on another writer's stamps
    log_filter(rec, result, styles=Styles(), times=times)
    datagrams = [bytes.fromhex("7C 56 25")] * 20 + [STOP] * stop_burst
    t_d = EPOCH + np.arange(len(datagrams)) * 0.1
    rec.send_columns(
        paths.DATAGRAM,
        indexes=[rr.TimeColumn(paths.TIMELINE, timestamp=t_d)],
        columns=rr.AnyValues.columns(drop_untyped_nones=True, hex=[d.hex(" ").upper() for d in datagrams]),
    )
    rec.set_time(paths.TIMELINE, timestamp=EPOCH)
    rec.log(paths.EVENTS, rr.TextLog("start"))
    if reverse_at is not None:  # the clock stepped back: one more pose, stamped in the past
        rec.set_time(paths.TIMELINE, timestamp=stamps[reverse_at])
        rec.log(paths.MOCAP_POSE, rr.Points3D([[0.0, 0.0, 0.0]]))
    rec.flush()
    rec.disconnect()
    return path


def failures(path: Path, expect: Path | None = None) -> list[tuple[str, str]]:
    _, results = check_recording(path, expect)
    return [(r.name, r.entity) for r in results if r.status == FAIL]


def test_a_good_recording_passes(tmp_path: Path) -> None:
    kind, results = check_recording(write_run(tmp_path / "good.rrd"))
    assert kind == "square" and passed(results)
    by_name = {(r.name, r.entity): r for r in results}
    assert by_name[("rate", paths.TRUTH_POSE)].status == PASS
    assert by_name[("stop burst", paths.DATAGRAM)].detail.startswith("ends with 10 stop datagrams")


def test_a_reversed_timestamp_fails(tmp_path: Path) -> None:
    assert failures(write_run(tmp_path / "back.rrd", reverse_at=300)) == [("monotonic", paths.MOCAP_POSE)]


def test_a_nan_fails(tmp_path: Path) -> None:
    assert failures(write_run(tmp_path / "nan.rrd", nan_at=42)) == [("finite", paths.TRUTH_POSE)]


def test_a_signalling_nan_fails_without_a_warning(tmp_path: Path) -> None:
    run = write_run(tmp_path / "snan.rrd", signalling_nan_at=7)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "invalid value encountered in cast" reached the user's stderr
        assert failures(run) == [("finite", paths.MOCAP_POSE)]


def test_a_missing_stream_fails(tmp_path: Path) -> None:
    # without truth the simulator streams are not expected; the estimate is required for a square run
    path = write_run(tmp_path / "missing.rrd")
    toml = tmp_path / "expect.toml"
    toml.write_text('[streams."world/truth/pose"]\nrequired = true\nrate_hz = 120\n')
    assert failures(write_run(tmp_path / "no-truth.rrd", drop=paths.TRUTH_POSE), toml) == [
        ("present", paths.TRUTH_POSE)
    ]
    assert failures(path, toml) == []


def test_a_gap_fails(tmp_path: Path) -> None:
    found = failures(write_run(tmp_path / "gap.rrd", gap=(4.0, 1.5)))
    assert ("gap", paths.TRUTH_POSE) in found and ("gap", paths.ESTIMATE_POSE) in found
    assert ("rate", paths.TRUTH_POSE) in found  # 15 % of the samples are missing


def test_a_bad_covariance_and_a_missing_stop_burst_fail(tmp_path: Path) -> None:
    assert failures(write_run(tmp_path / "cov.rrd", bad_covariance_at=7)) == [("covariance", paths.ESTIMATE_COVARIANCE)]
    assert failures(write_run(tmp_path / "nostop.rrd", stop_burst=3)) == [("stop burst", paths.DATAGRAM)]


def test_expectations_override_the_defaults(tmp_path: Path) -> None:
    path = write_run(tmp_path / "good.rrd")
    toml = tmp_path / "strict.toml"
    toml.write_text('[streams."world/estimate/pose"]\nrate_hz = 50\ntolerance = 0.05\n\n[nis]\nmin_inside = 0.99\n')
    assert failures(path, toml) == [("rate", paths.ESTIMATE_POSE), ("nis band", paths.NIS_VALUE)]
    bad = tmp_path / "bad.toml"
    bad.write_text("[streamz]\n")
    result = invoke_rollo(["check", str(path), "--expect", str(bad)])
    assert result.returncode == 1
    assert result.stderr.strip() == f"rollo check: error: {bad}: unknown section(s) streamz (streams, nis, datagrams)"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[nis]\nmax_above_upper = "a"\n', "[nis] max_above_upper must be a number ≥ 0, not 'a'"),
        ("[nis]\nfoo = 1\n", "[nis] takes max_above_upper, min_inside"),
        (
            '[streams."world/truth/pose"]\nrate_hz = true\n',
            '[streams."world/truth/pose"] rate_hz must be a number ≥ 0, not True',
        ),
        (
            '[streams."world/truth/pose"]\nrequired = 1\n',
            '[streams."world/truth/pose"] required must be true or false, not 1',
        ),
        ("[datagrams]\nstop_burst = 2.5\n", "[datagrams] stop_burst must be a whole number ≥ 0, not 2.5"),
    ],
)
def test_an_expectations_file_of_the_wrong_types_is_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = write_run(tmp_path / "good.rrd")
    toml = tmp_path / "x.toml"
    toml.write_text(text)
    result = invoke_rollo(["check", str(path), "--expect", str(toml)])
    assert result.returncode == 1
    assert result.stderr.strip() == f"rollo check: error: {toml}: {message}"


@pytest.mark.slow
def test_the_command_reports_and_exits_non_zero_on_failure(tmp_path: Path) -> None:
    good = invoke_rollo(["check", str(write_run(tmp_path / "good.rrd"))])
    assert good.returncode == 0 and "0 failed" in good.stdout.splitlines()[0]
    bad = invoke_rollo(["check", str(write_run(tmp_path / "nan.rrd", nan_at=3)), "--json"])
    assert bad.returncode == 1
    report = json.loads(bad.stdout)
    assert report["passed"] is False and report["kind"] == "square"
    assert [c["entity"] for c in report["checks"] if c["status"] == "fail"] == [paths.TRUTH_POSE]


@pytest.mark.slow
@pytest.mark.parametrize("args", [["square", "--order", "1"], ["square", "--order", "2", "--mocap-dropout", "0.1"]])
def test_recordings_the_commands_make_pass(tmp_path: Path, args: list[str]) -> None:
    out = tmp_path / "run.rrd"
    assert invoke_rollo([*args, "-o", str(out)]).returncode == 0
    result = invoke_rollo(["check", str(out)])
    assert result.returncode == 0, result.stdout
    # and the series rollo eval writes beside it: only the checks every recording gets
    assert invoke_rollo(["eval", str(out)]).returncode == 0
    series = invoke_rollo(["check", str(out.with_suffix(".eval.rrd"))])
    assert series.returncode == 0 and series.stdout.startswith(f"{out.with_suffix('.eval.rrd')}: eval series recording")


@pytest.mark.slow
def test_a_replay_whose_bands_end_with_its_data_passes(tmp_path: Path) -> None:
    # past the last measurement the ±2σ band is NaN (it only grows there): the estimate must be
    # finite, the band need not be; the replay's own check must pass
    folder = DATASETS / "MRCLAM" / "MRCLAM_Dataset6"
    if not folder.is_dir():
        pytest.skip(f"the MRCLAM dataset is not at {folder}")
    output = tmp_path / "mr.rrd"
    done = invoke_rollo(["replay", str(folder), "--format", "mrclam", "--mocap-rate", "5", "-o", str(output)])
    assert done.returncode == 0, done.stderr
    bands = read_recording(output).scalar_rows(paths.state_entity("x_m"), 3)
    assert np.isnan(bands[-1, 1]) and np.isfinite(bands[:, 0]).all()  # there are rows past the data
    # q = r = 0.1 on Vicon poses is mistuned: the NIS band is the check's one failure
    checked = invoke_rollo(["check", str(output)])
    assert checked.returncode == 1 and " 1 failed" in checked.stdout.splitlines()[0], checked.stdout
    failed = [line.split()[1:3] for line in checked.stdout.splitlines() if line.lstrip().startswith("FAIL")]
    assert failed == [["nis", "band"]], checked.stdout


@pytest.mark.slow
def test_many_recordings_one_row_each_totals_and_the_same_table_on_two_processes(tmp_path: Path) -> None:
    good = write_run(tmp_path / "a_good.rrd")
    write_run(tmp_path / "b_back.rrd", reverse_at=300)
    (tmp_path / "sub").mkdir()
    write_run(tmp_path / "sub" / "c_nan.rrd", nan_at=100)
    (tmp_path / "sub" / "c_nan.eval.rrd").write_bytes(good.read_bytes())  # eval's series: not a run
    (tmp_path / "d_text.rrd").write_text("not a recording\n")
    one = invoke_rollo(["check", str(tmp_path), "--jobs", "1"])
    two = run_rollo(["check", str(tmp_path), "--jobs", "2"])
    assert one.returncode == two.returncode == 1  # a failing recording fails the command
    assert one.stdout == two.stdout
    lines = one.stdout.splitlines()
    assert [line.split()[0] for line in lines[1:-1]] == [
        str(tmp_path / "a_good.rrd"),
        str(tmp_path / "b_back.rrd"),
        str(tmp_path / "d_text.rrd"),
        str(tmp_path / "sub" / "c_nan.rrd"),
    ]
    assert lines[-1] == "4 recordings: 1 passed, 3 failed"
    rows = {line.split()[0]: line for line in lines[1:-1]}
    assert rows[str(tmp_path / "b_back.rrd")].split()[1:4] == ["square", "46", "1"]
    assert f"monotonic {paths.MOCAP_POSE}: time goes back" in rows[str(tmp_path / "b_back.rrd")]
    assert "error: " in rows[str(tmp_path / "d_text.rrd")]
    # off a terminal: the progress once, and the final count (issue 26: it ended on "1 done")
    assert one.stderr.splitlines() == ["checking 4 recordings | 1 done", "checking 4 recordings | 4 done"]
    report = json.loads(invoke_rollo(["check", str(tmp_path / "*.rrd"), "--json", "-j", "1"]).stdout)
    assert report["total"] == {"runs": 3, "passed": 1, "failed": 2}
    assert [r["passed"] for r in report["runs"]] == [True, False, False]
    csv_lines = invoke_rollo(["check", str(good), str(tmp_path / "sub"), "--csv", "-j", "1"]).stdout.splitlines()
    assert csv_lines[0] == "recording,kind,checks,failed,passed,first_failure"
    assert csv_lines[1] == f"{good},square,46,0,yes,"
    assert csv_lines[2] == (
        f"{tmp_path / 'sub' / 'c_nan.rrd'},square,46,1,no,"
        f'"finite {paths.TRUTH_POSE}: 1 rows with NaN or infinite values, first at row 100"'
    )


def test_many_recordings_that_name_nothing_are_one_line_errors(tmp_path: Path) -> None:
    for argument, message in (
        (str(tmp_path / "none*.rrd"), "no .rrd recordings match"),
        (str(tmp_path / "missing.rrd"), "no such file or folder"),
        (str(tmp_path), "no .rrd recordings in this folder"),
    ):
        result = invoke_rollo(["check", argument, str(tmp_path / "x.rrd")])
        assert result.returncode == 1
        assert result.stderr.strip().splitlines() == [f"rollo check: error: {argument}: {message}"]


@pytest.mark.slow
def test_a_dask_cluster_on_loopback_gives_the_same_table(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="--scheduler needs Dask's distributed (the test extra)")
    write_run(tmp_path / "a_good.rrd")
    write_run(tmp_path / "b_back.rrd", reverse_at=300)
    (tmp_path / "c_text.rrd").write_text("not a recording\n")
    local = invoke_rollo(["check", str(tmp_path), "--jobs", "1"])
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        remote = run_rollo(["check", str(tmp_path), "--scheduler", address], timeout_s=120.0)
    assert remote.returncode == local.returncode == 1
    assert remote.stdout == local.stdout
    assert remote.stdout.splitlines()[-1] == "3 recordings: 1 passed, 2 failed"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scheduler", "localhost:8786"], "--scheduler 'localhost:8786': expected tcp://HOST:PORT"),
        (["--scheduler", "tcp://127.0.0.1:9", "--jobs", "2"], "give --jobs or --scheduler, not both"),
    ],
)
def test_bad_scheduler_options_are_one_line_errors(tmp_path: Path, args: list[str], message: str) -> None:
    result = invoke_rollo(["check", str(write_run(tmp_path / "a.rrd")), *args])
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr


# --- issue 23, item 8: a cluster without workers is given up on, in one line, after a bounded time


@pytest.mark.wallclock
def test_a_cluster_without_workers_is_given_up_on(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="--scheduler needs Dask's distributed (the test extra)")
    run, other = write_run(tmp_path / "a.rrd"), write_run(tmp_path / "b.rrd")
    with distributed.LocalCluster(
        n_workers=0, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        started = time.monotonic()
        result = run_rollo(
            ["check", str(run), str(other), "--scheduler", cluster.scheduler_address, "--cluster-timeout", "2"],
            timeout_s=60.0,
        )
        took = time.monotonic() - started
    print(f"a cluster without workers: gave up after {took:.1f} s")
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert lines[0].startswith(f"waiting for a worker: the Dask scheduler at {cluster.scheduler_address} has none")
    assert lines[-1] == (
        f"rollo check: error: the Dask scheduler at {cluster.scheduler_address} has had no worker for 2 s:"
        " gave up with 0 of 2 done"
    )
    assert took < 30.0


@pytest.mark.slow
def test_a_cluster_whose_only_worker_goes_is_given_up_on(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed", reason="--scheduler needs Dask's distributed (the test extra)")
    runs = [write_run(tmp_path / f"r{k}.rrd") for k in range(3)]
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    ) as cluster:
        process = start_rollo(
            ["check", *map(str, runs), "--scheduler", cluster.scheduler_address, "--cluster-timeout", "2"]
        )
        try:
            # the worker goes once the batch is on the cluster
            with distributed.Client(cluster.scheduler_address, set_as_default=False) as client:
                deadline = time.monotonic() + 60
                while not client.processing() or not any(client.processing().values()):
                    assert time.monotonic() < deadline, "the batch never reached the worker"
                    time.sleep(0.02)
                cluster.scale(0)
            _, err = process.communicate(timeout=60)
        finally:
            if process.poll() is None:
                process.kill()
                process.communicate(timeout=20)
    assert process.returncode == 1, err
    assert "has had no worker for 2 s: gave up with" in err.strip().splitlines()[-1]


def test_a_scheduler_port_that_is_no_port_is_a_usage_error(tmp_path: Path) -> None:
    result = invoke_rollo(["check", str(write_run(tmp_path / "a.rrd")), "--scheduler", "tcp://127.0.0.1:99999"])
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "rollo check: error: --scheduler 'tcp://127.0.0.1:99999': port 99999 is not a port (1..65535) (see --help)"
    )
    result = invoke_rollo(["check", str(tmp_path / "a.rrd"), "--cluster-timeout", "5"])
    assert result.returncode == 2 and "--cluster-timeout needs --scheduler" in result.stderr


@pytest.mark.slow
def test_a_default_run_on_the_simulator_is_consistent_and_a_mistuned_one_is_told(tmp_path: Path) -> None:
    """On the built-in simulator the live filter takes the simulator's own noise: a default run's
    NEES and NIS sit in their bands and its check passes. The same run with q = r = 0.1 (the
    default on a real robot) on 0.5 mm mocap is mistuned: eval names the fix, check fails."""
    from rollo.run.check import check_recording
    from rollo.run.eval import EvalSettings, evaluate

    default, untuned = tmp_path / "default.rrd", tmp_path / "untuned.rrd"
    assert invoke_rollo(["square", "-o", str(default)]).returncode == 0
    assert invoke_rollo(["square", "--q", "0.1", "--r", "0.1", "-o", str(untuned)]).returncode == 0
    report = evaluate(default, EvalSettings())
    assert report.nees is not None and report.nis is not None
    assert report.nees.inside_fraction > 0.9 and report.nis.inside_fraction > 0.9, (report.nees, report.nis)
    assert report.advice is None
    _, results = check_recording(default)
    assert [r.name for r in results if r.status == "fail"] == []
    assert any(r.name == "nis band" and r.status == "pass" for r in results)
    told = evaluate(untuned, EvalSettings())
    assert told.nis is not None and told.nis.inside_fraction < 0.5
    assert told.advice is not None and f"`rollo calibrate {untuned} -o params.toml`" in told.advice
    _, results = check_recording(untuned)
    assert [r.name for r in results if r.status == "fail"] == ["nis band"]


@pytest.mark.slow
def test_a_recording_made_with_any_valid_rate_passes_its_own_check(tmp_path: Path) -> None:
    """The recording states the rates it was made with; check expects those, not 120 Hz."""
    run = tmp_path / "s240.rrd"
    assert invoke_rollo(["square", "--order", "1", "--sim-mocap-rate", "240", "-o", str(run)]).returncode == 0
    recording = read_recording(run)
    assert recording.settings["sim_mocap_rate_hz"] == 240.0
    assert recording.settings["filter_timeout_s"] == 0.5
    _, results = check_recording(run)
    assert passed(results), [r for r in results if r.status == FAIL]
    rate = next(r for r in results if r.name == "rate" and r.entity == paths.TRUTH_POSE)
    assert "240" in rate.detail


def test_check_expects_the_driver_rate_and_the_filter_timeout_the_recording_states() -> None:
    from rollo.record.reader import Recording
    from rollo.run.check import default_expectations

    stated = Recording("rollo_drive", "r", (), {}, {}, {"driver_rate_hz": 20.0, "filter_timeout_s": 1.5})
    streams = default_expectations(paths.DRIVE, stated).streams
    assert streams[paths.DATAGRAM].max_gap_s == pytest.approx(0.15)
    assert streams[paths.WHEEL_SPEEDS].max_gap_s == pytest.approx(0.15)  # ticks and changes: no one rate
    unstated = default_expectations(paths.DRIVE, Recording("rollo_drive", "r", (), {}, {})).streams
    assert unstated[paths.DATAGRAM].max_gap_s == pytest.approx(0.3)  # recordings made before: 10 Hz
    assert unstated[paths.WHEEL_SPEEDS].max_gap_s == pytest.approx(0.3)

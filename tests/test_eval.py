"""``rollo eval`` on recordings: the estimate against the simulator's truth, JSON/CSV, the series
recording beside the run, the outage-drift curve, and clear errors."""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path

import numpy as np
import pytest

from rollo.formats.tum import write_tum
from rollo.metrics.association import associate
from rollo.metrics.pose_errors import ape
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.run.eval import EvalSettings, evaluate
from tests.conftest import LISTEN_ANY, invoke_rollo, run_rollo


@pytest.fixture(scope="module")
def square_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "square.rrd"
    result = run_rollo(
        ["square", "--order", "1", "--q", "0.002,0.002,0.004", "--r", "0.001,0.001,0.004", "-o", str(out)]
    )
    assert result.returncode == 0, result.stderr
    return out


@pytest.mark.slow
def test_eval_scores_the_estimate_against_the_recorded_truth(square_run: Path) -> None:
    report = evaluate(square_run, EvalSettings())
    estimate = next(s for s in report.subjects if s.name == "estimate")
    dead = next(s for s in report.subjects if s.name == "dead_reckoning")
    # the same numbers by hand from the recording: estimate rows against the interpolated truth
    rec = read_recording(square_run)
    est = Trajectory.of(
        rec.times_s(paths.state_entity("x_m")),
        np.column_stack([rec.scalars(paths.state_entity(axis)) for axis in paths.STATE_AXES]),
    )
    truth = Trajectory.of(
        rec.times_s(paths.TRUTH_POSE),
        np.column_stack([rec.vectors(paths.TRUTH_POSE, "origins")[:, :2], rec.scalars(paths.HEADING_TRUTH)]),
    )
    _, e, r = associate(est, truth)
    assert estimate.ape.translation.rmse == pytest.approx(ape(e, r).translation.rmse, abs=1e-12)
    assert estimate.ape.translation.rmse < 0.002  # mocap-corrected: about a millimetre
    assert dead.ape.translation.rmse > 5 * estimate.ape.translation.rmse  # odometry alone drifts
    assert report.nees is not None and report.nees.n == len(e)
    assert report.nis is not None and report.nis.n > 100
    assert [d.outage_s for d in report.drift] == [1.0, 2.0, 5.0, 10.0, 20.0]  # the run is over 60 s
    drifts = [d.mean_m for d in report.drift]
    assert drifts[-1] > drifts[0]  # longer outages drift further


@pytest.mark.slow
def test_eval_outputs(square_run: Path, tmp_path: Path) -> None:
    series = tmp_path / "series.rrd"
    result = run_rollo(["eval", str(square_run), "--json", "--series", str(series)])
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert document["truth"] == "the recorded truth" and document["alignment"] == "none"
    subjects = {(row["subject"], row["metric"], row["part"]) for row in document["errors"]}
    assert ("estimate", "ape", "translation_m") in subjects and (
        "dead_reckoning",
        "rpe_per_s",
        "rotation_rad",
    ) in subjects
    run = read_recording(square_run)
    written = read_recording(series)
    assert (written.application_id, written.recording_id) == (run.application_id, run.recording_id)
    assert written.rows(f"{paths.EVAL}/ape_m/estimate") == document["errors"][0]["n"]
    assert written.rows(f"{paths.EVAL}/nees/nees") == document["nees"]["n"]
    table = run_rollo(["eval", str(square_run), "--csv", "--no-series", "--align", "se2"])
    rows = list(csv.DictReader(io.StringIO(table.stdout)))
    assert rows[0]["subject"] == "estimate" and rows[0]["metric"] == "ape" and float(rows[0]["rmse"]) > 0
    text = run_rollo(["eval", str(square_run), "--no-series"])
    assert text.stdout.splitlines()[0].startswith("square: against the recorded truth, alignment none")
    assert "NEES: mean" in text.stdout and "outage drift" in text.stdout


def test_eval_with_a_truth_file_and_an_offset_search(square_run: Path, tmp_path: Path) -> None:
    rec = read_recording(square_run)
    t = rec.times_s(paths.TRUTH_POSE)
    xy = rec.vectors(paths.TRUTH_POSE, "origins")
    truth_file = tmp_path / "truth.txt"
    truth = Trajectory(t + 0.25, np.column_stack([xy, rec.scalars(paths.HEADING_TRUTH)]))  # truth clock 250 ms ahead
    write_tum(truth_file, truth)
    report = evaluate(square_run, EvalSettings(truth=truth_file, max_offset_s=0.5))
    assert report.truth_label == "truth file truth.txt"
    assert report.offset_s == pytest.approx(0.25, abs=0.01)


@pytest.mark.slow
def test_eval_errors_are_one_line(tmp_path: Path) -> None:
    sim = tmp_path / "sim.rrd"
    assert run_rollo(["sim", "--listen", LISTEN_ANY, "--duration", "0.3", "-o", str(sim)]).returncode == 0
    result = invoke_rollo(["eval", str(sim)])
    assert result.returncode == 1
    assert result.stderr.strip() == "rollo eval: error: the recording has no filter estimate to evaluate"
    both = invoke_rollo(["eval", str(sim), "--json", "--csv"])
    assert both.returncode == 2 and "give --json or --csv, not both" in both.stderr
    assert not sim.with_suffix(".eval.rrd").exists()  # a failed eval writes no series


@pytest.mark.parametrize(
    ("args", "code", "message"),
    [
        (
            ["--truth", "{bad}"],
            1,
            "cannot read the truth file {bad}: a TUM line has 8 numbers (t x y z qx qy qz qw), this file has 3",
        ),
        (["--truth", "{empty}"], 1, "cannot read the truth file {empty}: no poses in the file"),
        (["--series", "{missing}/s.rrd"], 1, "folder '{missing}' does not exist"),
        (["--series", "/proc/s.rrd"], 1, "cannot write"),
        (["--mocap-rate", "0"], 2, "Invalid value for '--mocap-rate': must be more than 0 and at most 1000 Hz, got 0"),
        (["--series", "{run}"], 1, "{run} is the input: give another output file"),
        (["--t-start", "60", "--t-end", "30"], 2, "--t-end (30 s) must be after --t-start (60 s)"),
        (["--t-start", "-1"], 2, "--t-start must not be negative"),
        (["--t-start", "5000"], 1, "fewer than two estimate rows between --t-start and --t-end"),
    ],
)
def test_eval_bad_input_is_one_line(square_run: Path, tmp_path: Path, args: list[str], code: int, message: str) -> None:
    (tmp_path / "bad.tum").write_text("1 2 3\n4 5 6\n")
    (tmp_path / "empty.tum").write_text("")
    names = {"bad": tmp_path / "bad.tum", "empty": tmp_path / "empty.tum", "missing": tmp_path / "missing"}
    names["run"] = square_run
    result = run_rollo(["eval", str(square_run), *(a.format(**names) for a in args)])
    assert result.returncode == code
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message.format(**names) in lines[0], result.stderr
    assert read_recording(square_run).rows(paths.ESTIMATE_POSE) > 0  # the run is intact


def test_the_table_says_dash_for_no_value_and_keeps_columns_apart() -> None:
    from rollo.run.eval import _cell

    assert _cell(float("nan"), "mm", 12) == "           —"  # RPE per metre of a run under a metre
    assert _cell(18126.44, "mm", 9) == " 18126.4mm"  # wider than its column: still one space before
    assert _cell(2.854, "°", 10) == "     2.85°"


@pytest.mark.slow
def test_many_recordings_one_row_each_their_mean_and_the_same_table_on_two_processes(
    square_run: Path, tmp_path: Path
) -> None:
    runs = tmp_path / "runs"
    runs.mkdir()
    for seed in (1, 2):
        made = run_rollo(
            ["square", "--forward-time", "4", "--turn-time", "2", "--seed", str(seed), "-o", str(runs / f"s{seed}.rrd")]
        )
        assert made.returncode == 0, made.stderr
    (runs / "x_text.rrd").write_text("not a recording\n")
    one = run_rollo(["eval", str(runs), "-j", "1"])
    two = run_rollo(["eval", str(runs), "-j", "2"])
    assert one.returncode == two.returncode == 1  # one recording could not be evaluated
    assert one.stdout == two.stdout
    lines = one.stdout.splitlines()
    assert lines[0].split("  ")[0] == "recording"
    assert [line.split()[0] for line in lines[1:]] == [
        str(runs / "s1.rrd"),
        str(runs / "s2.rrd"),
        str(runs / "x_text.rrd"),
        "mean",
        "3",
    ]
    assert lines[3].startswith(f"{runs / 'x_text.rrd'}  error: ")
    assert lines[-1] == "3 recordings: 2 evaluated, 1 failed"
    # each row is what the single-run report says of that run, and the mean is theirs
    singles = [json.loads(run_rollo(["eval", str(runs / f"s{s}.rrd"), "--json", "--no-series"]).stdout) for s in (1, 2)]
    apes = [
        next(
            r["rmse"]
            for r in doc["errors"]
            if (r["subject"], r["metric"], r["part"]) == ("estimate", "ape", "translation_m")
        )
        for doc in singles
    ]
    assert [float(lines[k].split()[1]) for k in (1, 2)] == [round(a * 1e3, 1) for a in apes]
    assert float(lines[4].split()[1]) == pytest.approx(np.mean(apes) * 1e3, abs=0.051)
    assert (runs / "s1.eval.rrd").is_file() and (runs / "s2.eval.rrd").is_file()  # each run's series beside it
    report = json.loads(run_rollo(["eval", str(runs / "s*.rrd"), "--json", "-j", "1", "--no-series"]).stdout)
    assert report["total"]["runs"] == 2 and report["total"]["failed"] == 0
    assert report["total"]["mean"]["ape_m"] == pytest.approx(np.mean(apes), rel=1e-12)
    assert report["runs"][0]["report"]["errors"] == singles[0]["errors"]
    table = list(csv.reader(io.StringIO(run_rollo(["eval", str(runs / "s*.rrd"), "--csv", "--no-series"]).stdout)))
    assert table[0][:3] == ["recording", "truth", "ape_m"]
    assert float(table[1][2]) == pytest.approx(apes[0], rel=1e-12)
    several = invoke_rollo(["eval", str(runs / "s1.rrd"), str(runs / "s2.rrd"), "--series", str(tmp_path / "x.rrd")])
    assert several.returncode == 2 and "--series names one file" in several.stderr


def test_a_series_interrupted_half_way_leaves_nothing(
    square_run: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # issue 23, item 6: a SIGTERM of a batch eval left its partial series behind
    import rollo.run.eval as eval_module
    from rollo.errors import Interrupted
    from rollo.run.eval import write_series

    report = evaluate(square_run, EvalSettings())

    def interrupted(*_: object, **__: object) -> None:
        raise Interrupted("SIGTERM")

    monkeypatch.setattr(eval_module, "log_aligned_map", interrupted)
    series = tmp_path / "s.eval.rrd"
    with pytest.raises(Interrupted):
        write_series(report, read_recording(square_run), series, None)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def _write_slowly(path: Path) -> None:
    """A worker's job: a recording's partial file open, then a long wait (it is stopped first)."""
    import time

    from rollo.record.rrd_file import RrdFile

    RrdFile(path)
    time.sleep(60)


@pytest.mark.slow
def test_workers_stopped_at_once_remove_their_partial_outputs(tmp_path: Path) -> None:
    import time

    from rollo.process.pool import WorkerPool

    pool = WorkerPool(1)
    try:
        pool.start(_write_slowly, [tmp_path / "w.rrd"])
        deadline = time.monotonic() + 30
        while not any(tmp_path.iterdir()) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert [p.name.startswith(".w.rrd.partial-") for p in tmp_path.iterdir()] == [True]
    finally:
        pool.close(now=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def _drift(document: dict[str, object]) -> list[object]:
    rows = document["outage_drift"]
    assert isinstance(rows, list)
    return rows


def test_eval_s_outage_drift_reruns_take_the_params_file(square_run: Path, tmp_path: Path) -> None:
    """``rollo eval --params``: the re-runs' filter is the file's (the same numbers as its q and r
    given by hand), its odometry fit is applied, and --q still wins over the file (issue 24, item 5)."""
    noise = tmp_path / "noise.toml"
    noise.write_text("[filter]\nq = [0.002, 0.002, 0.004]\nr = [0.001, 0.001, 0.004]\n")
    faster = tmp_path / "faster.toml"
    faster.write_text("[odometry]\nspeed_scale = 1.3\n[filter]\nq = [0.002, 0.002, 0.004]\nr = [0.001, 0.001, 0.004]\n")

    def drift(*args: str) -> list[object]:
        done = invoke_rollo(["eval", str(square_run), "--json", "--no-series", *args])
        assert done.returncode == 0, done.stderr
        return _drift(json.loads(done.stdout))

    default, by_hand = drift(), drift("--q", "0.002,0.002,0.004", "--r", "0.001,0.001,0.004")
    assert default and by_hand != default
    assert drift("--params", str(noise)) == by_hand
    assert drift("--params", str(noise), "--q", "0.1", "--r", "0.1") == default
    assert drift("--params", str(faster)) != by_hand  # the fit's odometry, not the recorded one


@pytest.mark.slow
def test_eval_scores_only_the_rows_in_its_window(square_run: Path) -> None:
    """``--t-start``/``--t-end``, seconds from the run's start: the second half alone, as one
    checks a fit made on the first half."""
    origin = read_recording(square_run).run_origin_s()
    assert origin is not None
    whole = evaluate(square_run, EvalSettings())
    half = evaluate(square_run, EvalSettings(t_start_s=60.0))
    both = [next(s for s in r.subjects if s.name == "estimate") for r in (whole, half)]
    assert both[1].score.rows < both[0].score.rows
    assert both[1].ape.t_s.min() >= origin + 60.0 and both[0].ape.t_s.min() < origin + 60.0
    assert half.nis is not None and whole.nis is not None and half.nis.n < whole.nis.n
    assert "rows from 60 s to the end" in half.table().splitlines()[0]

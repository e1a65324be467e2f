"""``rollo eval`` on recordings: the estimate against the simulator's truth, JSON/CSV, the series
recording beside the run, the outage-drift curve, and clear errors."""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

from rollo.formats.tum import write_tum
from rollo.metrics.association import Alignment, associate
from rollo.metrics.pose_errors import ape
from rollo.numerics.trajectory import Trajectory
from rollo.record import paths
from rollo.record.reader import read_recording
from rollo.run.eval import EvalReport, EvalSettings, SubjectResult, evaluate, write_series
from tests.conftest import LISTEN_ANY, invoke_rollo, run_rollo


@pytest.fixture(scope="module")
def square_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("eval") / "square.rrd"
    result = invoke_rollo(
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
        np.column_stack([rec.vectors(paths.TRUTH_POSE, "positions")[:, :2], rec.scalars(paths.TRUTH_POSE)]),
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
        "rpe_1s",
        "rotation_rad",
    ) in subjects
    run = read_recording(square_run)
    written = read_recording(series)
    assert (written.application_id, written.recording_id) == (run.application_id, run.recording_id)
    assert written.rows(f"{paths.EVAL}/ape_mm/estimate") == document["errors"][0]["n"]
    assert written.rows(f"{paths.EVAL}/nees/nees") == document["nees"]["n"]
    table = invoke_rollo(["eval", str(square_run), "--csv", "--no-series", "--align", "se2"])
    rows = list(csv.DictReader(io.StringIO(table.stdout)))
    assert rows[0]["subject"] == "estimate" and rows[0]["metric"] == "ape" and float(rows[0]["rmse"]) > 0
    text = invoke_rollo(["eval", str(square_run), "--no-series"])
    assert text.stdout.splitlines()[0].startswith("square: against the recorded truth, alignment none")
    assert "NEES: mean" in text.stdout and "outage drift" in text.stdout


def test_eval_with_a_truth_file_and_an_offset_search(square_run: Path, tmp_path: Path) -> None:
    rec = read_recording(square_run)
    t = rec.times_s(paths.TRUTH_POSE)
    xy = rec.vectors(paths.TRUTH_POSE, "positions")
    truth_file = tmp_path / "truth.txt"
    truth = Trajectory(t + 0.25, np.column_stack([xy, rec.scalars(paths.TRUTH_POSE)]))  # truth clock 250 ms ahead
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
    result = invoke_rollo(["eval", str(square_run), *(a.format(**names) for a in args)])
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
        made = invoke_rollo(
            [
                "square",
                "--forward-time",
                "4",
                "--turn-time",
                "2",
                "--sim-seed",
                str(seed),
                "-o",
                str(runs / f"s{seed}.rrd"),
            ]
        )
        assert made.returncode == 0, made.stderr
    (runs / "x_text.rrd").write_text("not a recording\n")
    one = invoke_rollo(["eval", str(runs), "-j", "1"])  # no worker: in this process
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
    singles = [
        json.loads(invoke_rollo(["eval", str(runs / f"s{s}.rrd"), "--json", "--no-series"]).stdout) for s in (1, 2)
    ]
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
    report = json.loads(invoke_rollo(["eval", str(runs / "s*.rrd"), "--json", "-j", "1", "--no-series"]).stdout)
    assert report["total"]["runs"] == 2 and report["total"]["failed"] == 0
    assert report["total"]["mean"]["ape_m"] == pytest.approx(np.mean(apes), rel=1e-12)
    assert report["runs"][0]["report"]["errors"] == singles[0]["errors"]
    table = list(
        csv.reader(io.StringIO(invoke_rollo(["eval", str(runs / "s*.rrd"), "--csv", "--no-series", "-j", "1"]).stdout))
    )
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


def _estimate_of(report: EvalReport) -> SubjectResult:
    return next(s for s in report.subjects if s.name == "estimate")


def test_the_table_has_evo_s_statistics_and_the_pair_counts(square_run: Path) -> None:
    """Issue 25, item 3: every error with evo's max, mean, median, min, RMSE and std, and how
    many pairs it is over, one row each."""
    report = evaluate(square_run, EvalSettings())
    lines = report.table().splitlines()
    assert lines[1].split() == ["pairs", "rmse", "mean", "median", "std", "min", "max"]
    estimate = _estimate_of(report)
    rows: dict[str, list[str]] = {}
    for line in lines[2:]:  # the estimate's rows come first: the first of each label is its
        rows.setdefault(line[:38].strip(), line[38:].split())
    for label, stats, scale in (
        ("estimate        APE (mm)", estimate.ape.translation, 1e3),
        ("APE θ (°)", estimate.ape.rotation, math.degrees(1.0)),
        ("RPE 1 s (mm)", estimate.rpe[1].translation, 1e3),
    ):
        unit = "mm" if scale == 1e3 else "°"
        digits = 1 if unit == "mm" else 2
        cells = rows[label]
        assert int(cells[0]) == stats.n > 0
        expected = [
            f"{getattr(stats, f) * scale:.{digits}f}{unit}" for f in ("rmse", "mean", "median", "std", "min", "max")
        ]
        assert cells[1:] == expected, label
    assert rows["RPE 1 m (mm)"][0] == str(estimate.rpe[0].translation.n)


@pytest.mark.parametrize(
    ("args", "metric", "unit"),
    [
        (["--rpe-delta", "25", "--rpe-unit", "f"], "rpe_25f", "f"),
        (["--rpe-delta", "45", "--rpe-unit", "d"], "rpe_45deg", "deg"),  # evo's d: degrees
        (["--rpe-delta", "2"], "rpe_2m", "m"),
    ],
)
def test_the_rpe_delta_and_unit_are_options(square_run: Path, args: list[str], metric: str, unit: str) -> None:
    """evo's --delta/--delta_unit: one RPE with those pairs instead of the default two."""
    done = invoke_rollo(["eval", str(square_run), "--json", "--no-series", *args])
    assert done.returncode == 0, done.stderr
    document = json.loads(done.stdout)
    assert {row["metric"] for row in document["errors"]} == {"ape", metric}
    assert document["rpe"] == [{"metric": metric, "delta": float(args[1]), "unit": unit}]
    pairs = next(r["n"] for r in document["errors"] if (r["subject"], r["metric"]) == ("estimate", metric))
    if unit == "f":  # evo's frames: rows 0, 25, 50, …
        assert pairs == (document["errors"][0]["n"] - 1) // 25
    elif unit == "deg":  # a square turns 4 × 90°: two 45° pairs in each turn, at least
        assert pairs >= 8


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--rpe-delta", "0"], "the RPE needs a positive delta, not 0 m"),
        (["--rpe-delta", "2.5", "--rpe-unit", "f"], "an RPE delta in rows (f) is a whole number, not 2.5"),
        (["--rpe-delta", "200", "--rpe-unit", "deg"], "an RPE delta angle is at most 180° (π rad), not 200 deg"),
        (["--truth-topic", "/rollo/truth"], "--truth-topic names a pose topic of the ROS bag given as --truth"),
        (["--plot", "{tmp}/p.jpg"], "--plot {tmp}/p.jpg: the file ends in .png, .pdf, .svg"),
    ],
)
def test_bad_eval_options_are_usage_errors(square_run: Path, tmp_path: Path, args: list[str], message: str) -> None:
    done = invoke_rollo(["eval", str(square_run), "--no-series", *(a.format(tmp=tmp_path) for a in args)])
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and message.format(tmp=tmp_path) in lines[-1], done.stderr
    assert not any(tmp_path.iterdir())


def _rotated(truth: Trajectory, angle: float, shift: tuple[float, float]) -> Trajectory:
    c, s = math.cos(angle), math.sin(angle)
    xy = truth.xy @ np.array([[c, -s], [s, c]]).T + np.array(shift)
    return Trajectory(truth.t_s, np.column_stack([xy, truth.theta + angle]))


def test_the_outage_drift_honours_the_alignment(square_run: Path, tmp_path: Path) -> None:
    """A truth in another frame (turned 0.3 rad, moved 2 m): without alignment the drift is the
    frames' distance; aligned se2, each re-run is moved onto the truth as the APE's estimate is,
    and the drift is the one against the truth in the run's own frame."""
    from rollo.run.eval import load_truth

    truth, _ = load_truth(read_recording(square_run), None)
    other = tmp_path / "other.tum"
    write_tum(other, _rotated(truth, 0.3, (2.0, -1.0)))
    lengths = (1.0, 5.0)
    own = evaluate(square_run, EvalSettings(alignment=Alignment.SE2, outage_lengths_s=lengths))
    moved = evaluate(square_run, EvalSettings(truth=other, alignment=Alignment.SE2, outage_lengths_s=lengths))
    unaligned = evaluate(square_run, EvalSettings(truth=other, outage_lengths_s=lengths))
    assert [d.windows for d in moved.drift] == [d.windows for d in own.drift] and len(own.drift) == 2
    for a, b in zip(own.drift, moved.drift, strict=True):
        assert b.mean_m == pytest.approx(a.mean_m, abs=2e-6) and b.max_m == pytest.approx(a.max_m, abs=2e-6)
    assert all(d.mean_m > 0.5 for d in unaligned.drift)  # metres: the frames apart
    assert all(d.mean_m < 0.05 for d in moved.drift)
    assert "aligned se2" in moved.table()


def test_the_truth_may_be_another_recording_or_a_bag_topic(square_run: Path, tmp_path: Path) -> None:
    """Issue 25, item 3: ``--truth`` takes a rollo recording with a truth (a separate ``rollo
    sim``'s) and a bag's pose topic (with ``--truth-topic``), scored as the recording's own."""
    own = _estimate_of(evaluate(square_run, EvalSettings()))
    recording = evaluate(square_run, EvalSettings(truth=square_run))
    assert recording.truth_label == f"the truth recorded in {square_run.name}"
    assert _estimate_of(recording).ape.translation == own.ape.translation
    bag = tmp_path / "square.bag"
    exported = invoke_rollo(["export", str(square_run), "-o", str(bag)])
    assert exported.returncode == 0, exported.stderr
    from_bag = evaluate(square_run, EvalSettings(truth=bag, truth_topic="/rollo/truth"))
    assert from_bag.truth_label == "truth /rollo/truth of square.bag"
    scored = _estimate_of(from_bag).ape.translation
    assert scored.n == own.ape.translation.n and scored.rmse == pytest.approx(own.ape.translation.rmse, abs=1e-7)
    # a bag without its topic, a recording without a truth: one line each, exit 1
    no_topic = invoke_rollo(["eval", str(square_run), "--no-series", "--truth", str(bag)])
    assert no_topic.returncode == 1
    assert no_topic.stderr.strip().endswith("/rollo/odom (Odometry), /rollo/truth (PoseStamped), /tf (TFMessage))")
    assert "give --truth-topic TOPIC, one of its pose topics (/rollo/estimate" in no_topic.stderr
    series = tmp_path / "series.rrd"
    write_series(evaluate(square_run, EvalSettings()), read_recording(square_run), series, None)
    no_truth = invoke_rollo(["eval", str(square_run), "--no-series", "--truth", str(series)])
    assert no_truth.returncode == 1
    assert (
        no_truth.stderr.strip()
        == f"rollo eval: error: {series} has no truth to compare with (it records no world/truth/pose)"
    )


def test_the_plot_is_drawn_without_a_display(square_run: Path, tmp_path: Path) -> None:
    """``--plot``: PNG and SVG (the trajectories, the APE with its RMSE, median and mean, NEES in
    its band); a file the user named is kept without --overwrite."""
    png, svg = tmp_path / "e.png", tmp_path / "e.svg"
    done = invoke_rollo(["eval", str(square_run), "--no-series", "--plot", str(png)])
    assert done.returncode == 0, done.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 50_000
    report = evaluate(square_run, EvalSettings())
    from rollo.run.eval_plot import write_plot

    write_plot(report, svg)
    text = svg.read_text()
    estimate = _estimate_of(report).ape.translation
    for words in ("Trajectories as scored", "APE position (mm)", f"estimate RMSE {estimate.rmse * 1e3:.1f} mm",
                  f"estimate median {estimate.median * 1e3:.1f} mm", "χ²(3) 95 % band"):  # fmt: skip
        assert words in text, words
    before = png.read_bytes()
    again = invoke_rollo(["eval", str(square_run), "--no-series", "--plot", str(png)])
    assert again.returncode == 1 and "exists: give --overwrite" in again.stderr and png.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.png", "e.svg"]


def test_without_matplotlib_the_plot_is_one_clear_line(square_run: Path, tmp_path: Path) -> None:
    import subprocess
    import sys

    script = (
        "import sys; sys.modules['matplotlib'] = None\n"
        "from rollo.cli.main import main\n"
        f"sys.argv = ['rollo', 'eval', {str(square_run)!r}, '--no-series', '--plot', {str(tmp_path / 'p.png')!r}]\n"
        "main()\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 1
    assert done.stderr.strip() == (
        "rollo eval: error: --plot needs matplotlib: pip install 'rollo[plot]' (or pip install matplotlib)"
    )
    assert not any(tmp_path.iterdir()) and done.stdout == ""  # refused before the work

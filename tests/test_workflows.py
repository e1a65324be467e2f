"""The journeys users make across commands, each asserting the numbers agree (issue 25, item 6).

A run on the built-in simulator with noisy mocap and an outage → ``rollo calibrate`` on its first
half → ``rollo replay --params --smooth`` → ``rollo eval`` (the figures replay printed) and on
the second half (the fit holds there) → ``rollo check`` (passes; the untuned replay fails) →
``rollo export`` → ``evo_ape`` on the bag (eval's APE).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from rollo.record.reader import read_recording
from tests.conftest import invoke_rollo, run_rollo

#: replay's line of one subject's score (rollo.metrics.scoring.Score.describe)
SCORE_LINE = re.compile(
    r"against the simulator truth, (?P<subject>\w+): APE RMSE (?P<rmse>[\d.]+) mm, mean (?P<mean>[\d.]+) mm,"
    r" max (?P<max>[\d.]+) mm, heading RMSE (?P<heading>[\d.]+)° over (?P<n>\d+)/(?P<rows>\d+) rows"
    r"; inside outages RMSE (?P<out_rmse>[\d.]+) mm, mean (?P<out_mean>[\d.]+) mm, max (?P<out_max>[\d.]+) mm"
    r" over (?P<out_n>\d+) rows"
)


def _ok(args: list[str], *, own_process: bool = False) -> subprocess.CompletedProcess[str]:
    """``rollo ARGS``, in this process unless it starts workers of its own (square, calibrate,
    replay: a process each, as a user runs them)."""
    done = run_rollo(args, timeout_s=120.0) if own_process else invoke_rollo(args)
    assert done.returncode == 0, (args, done.stderr)
    return done


def _errors(document: dict[str, object], subject: str, metric: str) -> dict[str, float]:
    rows = document["errors"]
    assert isinstance(rows, list)
    row: dict[str, float] = next(
        r for r in rows if (r["subject"], r["metric"], r["part"]) == (subject, metric, "translation_m")
    )
    return row


@pytest.mark.slow
def test_calibrate_the_first_half_then_replay_eval_check_export_and_evo_agree(tmp_path: Path) -> None:
    run, params = tmp_path / "w.rrd", tmp_path / "w.toml"
    _ok(
        [
            "square",
            "--order",
            "1",
            "--mocap-noise",
            "0.003",
            "--mocap-outage",
            "40,8",
            "--sim-seed",
            "3",
            "-o",
            str(run),
        ],
        own_process=True,
    )
    _ok(["calibrate", str(run), "--fraction", "0.5", "-o", str(params)], own_process=True)
    tuned, untuned = tmp_path / "tuned.rrd", tmp_path / "untuned.rrd"
    replayed = _ok(
        ["replay", str(run), "--format", "rrd", "--params", str(params), "--smooth", "-o", str(tuned)], own_process=True
    )
    _ok(["replay", str(run), "--format", "rrd", "-o", str(untuned)], own_process=True)

    # eval prints what replay printed: the filter's and the smoother's APE, over all rows and in the outage
    whole = json.loads(_ok(["eval", str(tuned), "--json", "--no-series"]).stdout)
    said = {m["subject"]: m for m in SCORE_LINE.finditer(replayed.stdout)}
    assert sorted(said) == ["estimate", "smoothed"], replayed.stdout
    for subject, line in said.items():
        ape, inside = _errors(whole, subject, "ape"), _errors(whole, subject, "ape_in_outage")
        for key in ("rmse", "mean", "max"):
            assert line[key] == f"{ape[key] * 1e3:.1f}", (subject, key)
            assert line[f"out_{key}"] == f"{inside[key] * 1e3:.1f}", (subject, key)
        assert int(line["n"]) == ape["n"] and int(line["out_n"]) == inside["n"] > 50  # the 8 s outage
    assert float(said["smoothed"]["out_rmse"]) < float(said["estimate"]["out_rmse"])  # the smoother bridges it

    # the second half, which the fit did not see: consistent there too, nothing to advise
    recording = read_recording(tuned)
    origin = recording.run_origin_s()
    assert origin is not None
    half_s = 0.5 * (float(recording.estimate_rows().t_s[-1]) - origin)
    second = json.loads(_ok(["eval", str(tuned), "--json", "--no-series", "--t-start", f"{half_s:.3f}"]).stdout)
    assert second["window_s"] == [pytest.approx(half_s, abs=1e-3), None]
    assert _errors(second, "estimate", "ape")["n"] < _errors(whole, "estimate", "ape")["n"]
    assert second["nees"]["inside_fraction"] > 0.8 and second["nis"]["inside_fraction"] > 0.8
    assert second["advice"] is None

    # check: the calibrated replay passes; q = r = 0.1 on 3 mm mocap fails its NIS band, and says the fix
    assert "0 failed" in _ok(["check", str(tuned)]).stdout.splitlines()[0]
    failed = invoke_rollo(["check", str(untuned)])
    assert failed.returncode == 1 and "FAIL nis band" in failed.stdout
    assert f"`rollo calibrate {untuned} -o params.toml`" in failed.stdout

    # the bag of the calibrated replay, scored by evo: eval's APE of the estimate
    evo_ape = Path(sys.executable).parent / "evo_ape"  # beside this interpreter, as pip installs it
    if not evo_ape.exists():
        pytest.skip(f"evo_ape is not installed beside {sys.executable} (pip install evo)")
    bag = tmp_path / "tuned.bag"
    _ok(["export", str(tuned), "-o", str(bag)])
    for subject, topic in (("estimate", "/rollo/estimate"), ("smoothed", "/rollo/smoothed")):
        results = tmp_path / f"ape-{subject}.zip"
        scored = subprocess.run(
            [str(evo_ape), "bag", str(bag), "/rollo/truth", topic, "--save_results", str(results)],
            capture_output=True,
            text=True,
            timeout=120,
            check=False,
        )
        assert scored.returncode == 0, scored.stderr
        with zipfile.ZipFile(results) as archive:
            stats = json.loads(archive.read("stats.json"))
        ape = _errors(whole, subject, "ape")
        # to 0.1 µm: evo pairs each estimate with the nearest truth sample, eval interpolates; stamps
        # since the epoch are floats to 0.24 µs, so a row may sit that far off the truth's sample
        for key in ("rmse", "mean", "median", "std", "min", "max"):
            assert stats[key] == pytest.approx(ape[key], abs=1e-7), (subject, key, stats, ape)
        print(f"{subject}: evo_ape on {topic} RMSE {stats['rmse'] * 1e3:.4f} mm, eval {ape['rmse'] * 1e3:.4f} mm")
    held_out = _errors(second, "estimate", "ape")["rmse"]
    print(f"estimate APE RMSE: replay {said['estimate']['rmse']} mm; the second half {held_out * 1e3:.4f} mm")

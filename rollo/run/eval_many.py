"""``rollo eval RUNS…``: one row per recording and the totals (the work per recording on local
processes or a Dask cluster, :mod:`rollo.run.many`)."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rollo.errors import RolloError
from rollo.record.reader import read_recording
from rollo.run.eval import EvalReport, EvalSettings, evaluate, write_series
from rollo.run.recording import BlueprintFor


@dataclass(frozen=True, slots=True)
class RunScore:
    """The figures of one recording's row (NaN where the run has none)."""

    ape_m: float
    ape_rad: float
    rpe_m: float  # the first RPE's (1 m unless told)
    nees_mean: float
    nees_inside: float
    nis_inside: float

    @staticmethod
    def of(report: EvalReport) -> RunScore:
        estimate = next(s for s in report.subjects if s.name == "estimate")
        nan = math.nan
        return RunScore(
            estimate.ape.translation.rmse,
            estimate.ape.rotation.rmse,
            estimate.rpe[0].translation.rmse,
            report.nees.mean if report.nees is not None else nan,
            report.nees.inside_fraction if report.nees is not None else nan,
            report.nis.inside_fraction if report.nis is not None else nan,
        )


@dataclass(frozen=True, slots=True)
class RunEval:
    """One recording's evaluation: its figures and its full report as JSON, or why it failed."""

    path: Path
    truth: str = ""
    score: RunScore | None = None
    report_json: str = ""
    series: Path | None = None
    error: str | None = None


def eval_run(job: tuple[Path, EvalSettings, Path | None, BlueprintFor | None]) -> RunEval:
    """Evaluate one of many (a worker's job), its series written beside it with the blueprint the
    command chose (a module-level function: it travels by name): errors become its row. Only the
    figures and the JSON travel back, not the series' arrays."""
    path, settings, series, blueprint_for = job
    try:
        report = evaluate(path, settings)
        if series is not None:
            write_series(report, read_recording(path), series, blueprint_for)
    except RolloError as exc:
        return RunEval(path, error=str(exc))
    return RunEval(path, report.truth_label, RunScore.of(report), report.as_json(), series)


#: The row's columns: (header, RunScore field, scale, format).
COLUMNS = (
    ("APE rmse (mm)", "ape_m", 1e3, ".1f"),
    ("APE θ rmse (°)", "ape_rad", 180.0 / math.pi, ".2f"),
    ("RPE rmse (mm)", "rpe_m", 1e3, ".1f"),
    ("NEES mean", "nees_mean", 1.0, ".2f"),
    ("NEES in band (%)", "nees_inside", 100.0, ".1f"),
    ("NIS in band (%)", "nis_inside", 100.0, ".1f"),
)


def _mean(runs: list[RunEval], name: str) -> float:
    values = [getattr(r.score, name) for r in runs if r.score is not None]
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def totals_line(runs: list[RunEval]) -> str:
    errors = sum(r.error is not None for r in runs)
    scored = len(runs) - errors
    return f"{len(runs)} recordings: {scored} evaluated, {errors} failed"


def runs_text(runs: list[RunEval]) -> str:
    """One row per recording, the mean over the evaluated ones, the totals."""
    width = max(len("recording"), len("mean"), *(len(str(r.path)) for r in runs))
    heads = [head for head, *_ in COLUMNS]
    lines = [f"{'recording':<{width}}  " + "  ".join(f"{h:>{len(h)}}" for h in heads)]

    def cells(values: list[float]) -> str:
        return "  ".join(
            f"{'—' if not math.isfinite(v) else format(v * scale, form):>{len(head)}}"
            for v, (head, _, scale, form) in zip(values, COLUMNS, strict=True)
        )

    for run in runs:
        if run.score is None:
            lines.append(f"{run.path!s:<{width}}  error: {run.error}")
        else:
            lines.append(f"{run.path!s:<{width}}  " + cells([getattr(run.score, f) for _, f, _, _ in COLUMNS]))
    if any(r.score is not None for r in runs):
        lines.append(f"{'mean':<{width}}  " + cells([_mean(runs, f) for _, f, _, _ in COLUMNS]))
    lines.append(totals_line(runs))
    return "\n".join(lines)


def _figures(score: RunScore | None) -> dict[str, float | None]:
    if score is None:
        return {field: None for _, field, _, _ in COLUMNS}
    return {field: (v if math.isfinite(v := getattr(score, field)) else None) for _, field, _, _ in COLUMNS}


def runs_json(runs: list[RunEval]) -> str:
    errors = sum(r.error is not None for r in runs)
    return json.dumps(
        {
            "runs": [
                {
                    "recording": str(r.path),
                    "error": r.error,
                    "figures": _figures(r.score),
                    "report": json.loads(r.report_json) if r.report_json else None,
                }
                for r in runs
            ],
            "total": {
                "runs": len(runs),
                "evaluated": len(runs) - errors,
                "failed": errors,
                "mean": {field: (None if math.isnan(m := _mean(runs, field)) else m) for _, field, _, _ in COLUMNS},
            },
        },
        indent=2,
    )


def runs_csv(runs: list[RunEval]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    fields = [field for _, field, _, _ in COLUMNS]
    writer.writerow(["recording", "truth", *fields, "error"])
    for r in runs:
        figures = _figures(r.score)
        writer.writerow(
            [str(r.path), r.truth, *("" if figures[f] is None else repr(figures[f]) for f in fields), r.error or ""]
        )
    return out.getvalue().rstrip("\n")


__all__ = ["RunEval", "RunScore", "eval_run", "runs_csv", "runs_json", "runs_text"]

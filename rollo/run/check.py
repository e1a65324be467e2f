"""``rollo check``: is a recording sound? Timelines, rates, gaps, values, covariances, NIS, datagrams.

Each check is a pure function of arrays read back with Rerun's reader (time order is checked on
every entity but ``events``, whose filter notes are logged at the end of a run, stamped with the
time they held); what is expected comes
from the kind of recording (its application id) and can be overridden by a TOML file:

.. code-block:: toml

    [streams."world/estimate/pose"]   # any entity path
    rate_hz = 25          # expected mean rate (omit: not checked)
    tolerance = 0.2       # relative
    max_gap_s = 0.6       # longest allowed gap between rows
    required = true       # missing or empty is a failure

    [nis]
    max_above_upper = 0.1 # at most this fraction of updates above the 97.5 % χ² bound
    min_inside = 0.0      # at least this fraction inside the 95 % band (two-sided; 0: off)

    [datagrams]
    stop_burst = 10       # the run must end with this many stop datagrams (0: off)
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from rollo.errors import RolloError
from rollo.io.tomlfile import read_toml
from rollo.metrics.consistency import MISTUNED_INSIDE_FRACTION, Consistency, tuning_advice
from rollo.numerics.chi2 import CHI2_3DOF_97P5
from rollo.numerics.covariance import covariance_from_upper
from rollo.record import paths
from rollo.record.reader import Recording, floats, read_recording
from rollo.robot.protocol import STOP, STOP_BURST

PASS, FAIL, SKIP = "pass", "fail", "skip"


class CheckError(RolloError):
    """The expectations file is not usable."""


@dataclass(frozen=True, slots=True)
class StreamExpectation:
    rate_hz: float | None = None
    tolerance: float = 0.1
    max_gap_s: float | None = None
    required: bool = True


@dataclass(frozen=True, slots=True)
class Expectations:
    streams: dict[str, StreamExpectation] = field(default_factory=dict)
    nis_max_above_upper: float = 0.1
    #: below it the filter is mistuned: a calibrated run (and a default one on the built-in
    #: simulator) has about 95 % of its NIS inside the band, q = r = 0.1 on mm mocap none
    nis_min_inside: float = MISTUNED_INSIDE_FRACTION
    stop_burst: int = 0


@dataclass(frozen=True, slots=True)
class CheckResult:
    name: str
    entity: str
    status: str
    detail: str


KIND_OF_APP = {
    paths.APP_SQUARE: paths.SQUARE,
    paths.APP_SIM: paths.SIM,
    paths.APP_TELEOP: paths.TELEOP,
    paths.APP_DRIVE: paths.DRIVE,
    paths.APP_LOCALIZE: paths.LOCALIZE,  # the driver loop, fed datagrams: checked as drive
    paths.APP_FOLLOW: paths.FOLLOW,
    paths.APP_REPLAY: paths.REPLAY,
}
_DRIVING = (paths.SQUARE, paths.TELEOP, paths.DRIVE, paths.LOCALIZE, paths.FOLLOW)


#: What a recording that states no settings (made before they were recorded) was made with.
DEFAULT_SETTINGS: dict[str, float] = {"sim_mocap_rate_hz": 120.0, "driver_rate_hz": 10.0, "filter_timeout_s": 0.5}


def _setting(recording: Recording, name: str) -> float:
    value = recording.settings.get(name, DEFAULT_SETTINGS[name])
    return float(value) if isinstance(value, (int, float)) and value > 0 else DEFAULT_SETTINGS[name]


def default_expectations(kind: str, recording: Recording) -> Expectations:
    """What a recording of ``kind`` should hold, by default, at the rates the recording states it
    was made with (:data:`rollo.record.paths.SETTINGS_PROPERTY`: the simulator's mocap rate, the
    driver's tick rate, the filter's timeout). Streams of the simulator and the filter are
    expected when the recording shows the simulator ran (it has its truth)."""
    streams: dict[str, StreamExpectation] = {paths.EVENTS: StreamExpectation()}
    simulated = recording.rows(paths.TRUTH_POSE) > 0
    if kind in _DRIVING or kind == paths.SIM:
        streams[paths.DATAGRAM] = StreamExpectation(required=kind != paths.SIM)
    if kind in (paths.TELEOP, paths.DRIVE, paths.LOCALIZE, paths.FOLLOW):
        # the driver sends every tick and a new command at once, and publishes its wheel speeds
        # at both: never silent for 3 ticks (the rate is the ticks' and the changes')
        tick_hz = _setting(recording, "driver_rate_hz")
        streams[paths.DATAGRAM] = StreamExpectation(max_gap_s=3.0 / tick_hz)
        streams[paths.WHEEL_SPEEDS] = StreamExpectation(max_gap_s=3.0 / tick_hz)
    if simulated and kind != paths.REPLAY:
        truth_hz = _setting(recording, "sim_mocap_rate_hz")  # its grid: the truth's rate
        streams[paths.TRUTH_POSE] = StreamExpectation(
            rate_hz=truth_hz, tolerance=0.05, max_gap_s=max(0.05, 6 / truth_hz)
        )
        streams[paths.MOCAP_POSE] = StreamExpectation(max_gap_s=2.0)
    filtered = kind == paths.REPLAY or (kind in _DRIVING and (simulated or recording.rows(paths.MOCAP_POSE) > 0))
    if filtered:
        # a row at each measurement, and past the filter's timeout prediction rows
        live_gap_s = _setting(recording, "filter_timeout_s") + 0.25
        streams[paths.ESTIMATE_POSE] = StreamExpectation(max_gap_s=None if kind == paths.REPLAY else live_gap_s)
        streams[paths.NIS_VALUE] = StreamExpectation(
            required=kind != paths.REPLAY or recording.rows(paths.NIS_VALUE) > 0
        )
    return Expectations(streams=streams, stop_burst=STOP_BURST if kind in _DRIVING else 0)


def _number(path: Path, section: str, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
        raise CheckError(f"{path}: [{section}] {key} must be a number ≥ 0, not {value!r}")
    return float(value)


def load_expectations(path: Path, base: Expectations) -> Expectations:
    """The TOML file's values over ``base``."""
    document = read_toml(path, CheckError)
    unknown = set(document) - {"streams", "nis", "datagrams"}
    if unknown:
        raise CheckError(f"{path}: unknown section(s) {', '.join(sorted(unknown))} (streams, nis, datagrams)")
    streams = dict(base.streams)
    known = {"rate_hz", "tolerance", "max_gap_s", "required"}
    for entity, values in document.get("streams", {}).items():
        section = f'streams."{entity}"'
        if not isinstance(values, dict) or set(values) - known:
            raise CheckError(f"{path}: [{section}] takes {', '.join(sorted(known))}")
        if "required" in values and not isinstance(values["required"], bool):
            raise CheckError(f"{path}: [{section}] required must be true or false, not {values['required']!r}")
        numbers = {k: _number(path, section, k, v) for k, v in values.items() if k != "required"}
        given = {**values, **numbers}
        streams[entity.lstrip("/")] = replace(streams.get(entity.lstrip("/"), StreamExpectation()), **given)
    nis: dict[str, Any] = document.get("nis", {})
    datagrams: dict[str, Any] = document.get("datagrams", {})
    for section, table, keys in (
        ("nis", nis, {"max_above_upper", "min_inside"}),
        ("datagrams", datagrams, {"stop_burst"}),
    ):
        if not isinstance(table, dict) or set(table) - keys:
            raise CheckError(f"{path}: [{section}] takes {', '.join(sorted(keys))}")
    burst = datagrams.get("stop_burst", base.stop_burst)
    if isinstance(burst, bool) or not isinstance(burst, int) or burst < 0:
        raise CheckError(f"{path}: [datagrams] stop_burst must be a whole number ≥ 0, not {burst!r}")
    return Expectations(
        streams=streams,
        nis_max_above_upper=_number(
            path, "nis", "max_above_upper", nis.get("max_above_upper", base.nis_max_above_upper)
        ),
        nis_min_inside=_number(path, "nis", "min_inside", nis.get("min_inside", base.nis_min_inside)),
        stop_burst=burst,
    )


# --- the checks (pure) --------------------------------------------------------------------------


def check_monotonic(entity: str, t_s: np.ndarray, start_s: float = 0.0) -> CheckResult:
    back = np.flatnonzero(np.diff(t_s) < 0)
    if len(back):
        k = int(back[0])
        return CheckResult(
            "monotonic",
            entity,
            FAIL,
            f"time goes back {len(back)} times, first at row {k + 1}:"
            f" +{t_s[k] - start_s:.6f} → +{t_s[k + 1] - start_s:.6f} s",
        )
    return CheckResult("monotonic", entity, PASS, f"{len(t_s)} rows in time order")


def check_rate(entity: str, t_s: np.ndarray, expect: StreamExpectation, start_s: float = 0.0) -> list[CheckResult]:
    out = []
    t = np.sort(t_s)
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    if expect.rate_hz is not None:
        if span <= 0:
            out.append(CheckResult("rate", entity, FAIL, f"{len(t)} rows: no rate to measure"))
        else:
            rate = (len(t) - 1) / span
            ok = abs(rate - expect.rate_hz) <= expect.tolerance * expect.rate_hz
            out.append(
                CheckResult(
                    "rate",
                    entity,
                    PASS if ok else FAIL,
                    f"{rate:.2f} Hz, expected {expect.rate_hz:g} Hz ± {expect.tolerance * 100:g} %",
                )
            )
    if expect.max_gap_s is not None and len(t) > 1:
        gaps = np.diff(t)
        k = int(np.argmax(gaps))
        ok = gaps[k] <= expect.max_gap_s
        out.append(
            CheckResult(
                "gap",
                entity,
                PASS if ok else FAIL,
                f"longest gap {gaps[k]:.3f} s at +{t[k] - start_s:.3f} s, allowed {expect.max_gap_s:g} s",
            )
        )
    return out


def check_finite(entity: str, checked: int, bad_rows: np.ndarray) -> CheckResult:
    if len(bad_rows):
        return CheckResult(
            "finite", entity, FAIL, f"{len(bad_rows)} rows with NaN or infinite values, first at row {bad_rows[0]}"
        )
    return CheckResult("finite", entity, PASS, f"{checked} values, all finite")


def check_covariances(upper: np.ndarray) -> CheckResult:
    """(n, 6) upper triangles (xx, xy, xt, yy, yt, tt): symmetric by construction, positive definite?"""
    full = covariance_from_upper(upper)
    finite = np.all(np.isfinite(full), axis=(1, 2))
    eig = np.full((len(full), 3), np.nan)
    if finite.any():
        eig[finite] = np.linalg.eigvalsh(full[finite])
    bad = ~finite | ~(eig[:, 0] > 0)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        return CheckResult(
            "covariance",
            paths.ESTIMATE_COVARIANCE,
            FAIL,
            f"{int(bad.sum())} of {len(full)} covariances not positive definite, first at row {k}"
            f" (smallest eigenvalue {eig[k, 0]:.3g})",
        )
    return CheckResult(
        "covariance",
        paths.ESTIMATE_COVARIANCE,
        PASS,
        f"{len(full)} covariances symmetric positive definite (smallest eigenvalue {np.nanmin(eig[:, 0]):.3g})",
    )


def check_nis(values: np.ndarray, expect: Expectations, run: str = "RUN.rrd") -> list[CheckResult]:
    v = values[np.isfinite(values)]
    if not len(v):
        return [CheckResult("nis", paths.NIS_VALUE, SKIP, "no updates")]
    above = float(np.mean(v > CHI2_3DOF_97P5))
    consistency = Consistency.of(v)  # the share inside the band, as eval and replay count it
    inside = consistency.inside_fraction
    out = [
        CheckResult(
            "nis",
            paths.NIS_VALUE,
            PASS if above <= expect.nis_max_above_upper else FAIL,
            f"{above * 100:.1f} % of {len(v)} updates above the χ²(3) 97.5 % bound {CHI2_3DOF_97P5:.2f},"
            f" allowed {expect.nis_max_above_upper * 100:g} % ({inside * 100:.1f} % inside the 95 % band)",
        )
    ]
    if expect.nis_min_inside > 0:
        passed = inside >= expect.nis_min_inside
        detail = f"{inside * 100:.1f} % inside the 95 % band, expected ≥ {expect.nis_min_inside * 100:g} %"
        advice = tuning_advice(run, {"NIS": consistency})
        if advice is None and not passed:
            advice = f"fit the filter's noise with `rollo calibrate {run} -o params.toml`"
        if advice is not None:
            detail += f"; {advice}"
        out.append(CheckResult("nis band", paths.NIS_VALUE, PASS if passed else FAIL, detail))
    return out


def check_datagrams(hexes: list[str], stop_burst: int) -> list[CheckResult]:
    out = []
    bad = [h for h in hexes if len(bytes.fromhex(h)) != 3 or bytes.fromhex(h)[0] not in (0x7B, 0x7C, 0x7D, 0x7E, 0x7F)]
    out.append(
        CheckResult(
            "datagrams",
            paths.DATAGRAM,
            FAIL if bad else PASS,
            f"{len(bad)} of {len(hexes)} are not Rollo datagrams (first {bad[0]})"
            if bad
            else f"{len(hexes)} datagrams of the protocol",
        )
    )
    if stop_burst > 0:
        stop = STOP.hex(" ").upper()
        tail = 0
        for h in reversed(hexes):
            if h.upper() != stop:
                break
            tail += 1
        out.append(
            CheckResult(
                "stop burst",
                paths.DATAGRAM,
                PASS if tail >= stop_burst else FAIL,
                f"ends with {tail} stop datagrams ({stop}), expected ≥ {stop_burst}",
            )
        )
    return out


# --- a recording --------------------------------------------------------------------------------


#: Entities whose rows are (value, +2σ, −2σ): the band is NaN where it stops meaning anything
#: (past an offline run's data; eval's before the filter's first update), so only the value
#: must be finite.
_BANDED = frozenset(
    [*(paths.state_entity(axis) for axis in paths.STATE_AXES), *(paths.eval_error(a) for a in paths.EVAL_ERROR_AXES)]
)


def nonfinite_rows(recording: Recording, entity: str) -> tuple[int, np.ndarray]:
    """(float values checked, rows holding a NaN or infinite value) over every component column."""
    if entity in _BANDED:
        estimate = recording.scalars(entity)
        return len(estimate), np.flatnonzero(~np.isfinite(estimate))
    if entity == paths.NIS_VALUE:  # its log is NaN where the NIS is 0: the NIS is the data
        nis = recording.nis()
        return len(nis), np.flatnonzero(~np.isfinite(nis))
    table = recording.tables[entity]
    checked, bad_rows = 0, []
    for name in table.column_names:
        if name == paths.TIMELINE or name.startswith("rerun.controls"):
            continue
        current = table.column(name).combine_chunks()
        parents = np.arange(len(current))
        while (
            pa.types.is_list(current.type)
            or pa.types.is_large_list(current.type)
            or pa.types.is_fixed_size_list(current.type)
        ):
            parents = parents[np.asarray(pc.list_parent_indices(current))]
            current = pc.list_flatten(current)
        if not pa.types.is_floating(current.type):
            continue
        if current.null_count:
            valid = ~np.asarray(current.is_null().to_numpy(zero_copy_only=False), dtype=bool)
        else:
            valid = np.ones(len(current), dtype=bool)
        values = floats(current)
        checked += int(valid.sum())
        bad_rows.append(parents[valid & ~np.isfinite(values)])
    rows = np.unique(np.concatenate(bad_rows)) if bad_rows else np.zeros(0, dtype=np.int64)
    return checked, rows


def check_recording(path: Path, expectations_file: Path | None = None) -> tuple[str, list[CheckResult]]:
    recording = read_recording(path)
    kind = KIND_OF_APP.get(recording.application_id)
    if kind is None:
        raise CheckError(f"{path}: application id {recording.application_id!r} is not a rollo recording kind")
    if recording.tables and all(e == paths.EVAL or e.startswith(f"{paths.EVAL}/") for e in recording.tables):
        kind = "eval series"  # rollo eval's RUN.eval.rrd (the run's application id): no stream of a run in it
        expect = Expectations()
    else:
        expect = default_expectations(kind, recording)
    if expectations_file is not None:
        expect = load_expectations(expectations_file, expect)
    results: list[CheckResult] = []
    start_s = min((float(recording.times_s(e).min()) for e in recording.tables if recording.rows(e)), default=0.0)
    for entity, stream in sorted(expect.streams.items()):
        if recording.rows(entity) == 0:
            results.append(
                CheckResult(
                    "present", entity, FAIL if stream.required else SKIP, "missing" if stream.required else "absent"
                )
            )
            continue
        if entity in recording.tables:
            t = recording.times_s(entity)
            results.append(CheckResult("present", entity, PASS, f"{len(t)} rows"))
            results.extend(check_rate(entity, t, stream, start_s))
    for entity in sorted(recording.tables):
        if entity != paths.EVENTS:  # annotations: the filter's notes are logged at the end, stamped when they held
            results.append(check_monotonic(entity, recording.times_s(entity), start_s))
        checked, bad_rows = nonfinite_rows(recording, entity)
        if checked:
            results.append(check_finite(entity, checked, bad_rows))
    if recording.rows(paths.ESTIMATE_COVARIANCE):
        upper = recording.scalar_rows(paths.ESTIMATE_COVARIANCE, len(paths.COVARIANCE_FIELDS))
        results.append(check_covariances(upper))
    if recording.rows(paths.NIS_VALUE):
        results.extend(check_nis(recording.nis(), expect, str(path)))
    if recording.rows(paths.DATAGRAM):
        order = np.argsort(recording.times_s(paths.DATAGRAM), kind="stable")
        hexes = [str(recording.column(paths.DATAGRAM, "hex")[k][0]) for k in order]
        results.extend(check_datagrams(hexes, expect.stop_burst))
    return kind, results


#: Checks made on every entity: their passes are counted in one line unless ``verbose``.
_PER_ENTITY = ("present", "monotonic", "finite")


def report_text(path: Path, kind: str, results: list[CheckResult], verbose: bool = False) -> str:
    failed = [r for r in results if r.status == FAIL]
    lines = [f"{path}: {kind} recording, {len(results)} checks, {len(failed)} failed"]
    marks = {PASS: "ok  ", FAIL: "FAIL", SKIP: "skip"}
    for name in _PER_ENTITY:
        passes = [r for r in results if r.name == name and r.status == PASS]
        if passes and not verbose:
            lines.append(f"  ok   {name:<11} {len(passes)} entities")
    for r in results:
        if verbose or r.name not in _PER_ENTITY or r.status != PASS:
            lines.append(f"  {marks[r.status]} {r.name:<11} {r.entity:<36} {r.detail}")
    return "\n".join(lines)


def report_json(path: Path, kind: str, results: list[CheckResult]) -> str:
    return json.dumps(
        {
            "recording": str(path),
            "kind": kind,
            "passed": not any(r.status == FAIL for r in results),
            "checks": [{"check": r.name, "entity": r.entity, "status": r.status, "detail": r.detail} for r in results],
        },
        indent=2,
    )


def passed(results: list[CheckResult]) -> bool:
    return not any(r.status == FAIL for r in results)


# --- many recordings (rollo check RUNS… --jobs N) ---------------------------------------------


@dataclass(frozen=True, slots=True)
class RunCheck:
    """One recording's checks, or why it could not be checked (``error``)."""

    path: Path
    kind: str = ""
    results: tuple[CheckResult, ...] = ()
    error: str | None = None

    @property
    def passed(self) -> bool:
        return self.error is None and passed(list(self.results))

    @property
    def failures(self) -> list[CheckResult]:
        return [r for r in self.results if r.status == FAIL]


def check_run(job: tuple[Path, Path | None]) -> RunCheck:
    """:func:`check_recording` of one of many (a worker's job): its errors become its row."""
    path, expectations_file = job
    try:
        kind, results = check_recording(path, expectations_file)
    except RolloError as exc:
        return RunCheck(path, error=str(exc))
    return RunCheck(path, kind, tuple(results))


def _first_failure(run: RunCheck) -> str:
    if run.error is not None:
        return f"error: {run.error}"
    failures = run.failures
    if not failures:
        return ""
    first = failures[0]
    more = f" (+{len(failures) - 1} more)" if len(failures) > 1 else ""
    return f"{first.name} {first.entity}: {first.detail}{more}"


def totals_line(runs: list[RunCheck]) -> str:
    failed = sum(not run.passed for run in runs)
    return f"{len(runs)} recordings: {len(runs) - failed} passed, {failed} failed"


def runs_text(runs: list[RunCheck], verbose: bool = False) -> str:
    """One row per recording, then the totals (``verbose``: each report after the table)."""
    width = max(len("recording"), *(len(str(run.path)) for run in runs))
    lines = [f"{'recording':<{width}}  {'kind':<11}  {'checks':>6}  {'failed':>6}  first failure"]
    for run in runs:
        checks = "—" if run.error is not None else str(len(run.results))
        failed = "—" if run.error is not None else str(len(run.failures))
        lines.append(f"{run.path!s:<{width}}  {run.kind or '—':<11}  {checks:>6}  {failed:>6}  {_first_failure(run)}")
    lines.append(totals_line(runs))
    if verbose:
        for run in runs:
            if run.error is None:
                lines += ["", report_text(run.path, run.kind, list(run.results), verbose=True)]
    return "\n".join(lines)


def runs_json(runs: list[RunCheck]) -> str:
    failed = sum(not run.passed for run in runs)
    return json.dumps(
        {
            "runs": [
                {
                    "recording": str(run.path),
                    "kind": run.kind or None,
                    "passed": run.passed,
                    "error": run.error,
                    "checks": [
                        {"check": r.name, "entity": r.entity, "status": r.status, "detail": r.detail}
                        for r in run.results
                    ],
                }
                for run in runs
            ],
            "total": {"runs": len(runs), "passed": len(runs) - failed, "failed": failed},
        },
        indent=2,
    )


def runs_csv(runs: list[RunCheck]) -> str:
    import csv
    import io

    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["recording", "kind", "checks", "failed", "passed", "first_failure"])
    for run in runs:
        checks = "" if run.error is not None else len(run.results)
        failed = "" if run.error is not None else len(run.failures)
        writer.writerow([str(run.path), run.kind, checks, failed, "yes" if run.passed else "no", _first_failure(run)])
    return out.getvalue().rstrip("\n")


__all__ = [
    "CheckError",
    "CheckResult",
    "Expectations",
    "RunCheck",
    "StreamExpectation",
    "check_recording",
    "check_run",
    "passed",
    "runs_csv",
    "runs_json",
    "runs_text",
]

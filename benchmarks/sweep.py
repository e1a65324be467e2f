"""A sweep over MRCLAM Dataset 6: robots × mocap rates × outage patterns × seeds, each cell replayed,
calibrated and evaluated; timed on 1 and 2 local processes and on a two-worker Dask LocalCluster.

Per cell, in-process with the library functions the commands run (``rollo replay``'s MRCLAM input,
``rollo calibrate``'s fit on the first half, the calibrated filter over the whole run): APE
(position RMSE), the position RMSE inside the outages and the NEES in its 95 % band, all on the
second half at 10 Hz against the full-rate Vicon (``benchmarks/mrclam.py``'s scoring). The same
cells run three times — ``--jobs 1``, ``--jobs 2``, a LocalCluster of two single-threaded worker
processes on 127.0.0.1 — through :func:`rollo.run.many.run_many`, the tables must be identical,
and the wall times are printed side by side.

Run: ``python benchmarks/sweep.py [--robots 1,2,3,4,5] [--rates 1,5,25] [--seeds 1]``
(needs ``../shared/datasets/MRCLAM`` and Dask's ``distributed``, in the test extra).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.mrclam import (  # noqa: E402
    DATASET,
    GRID_S,
    SIGMA_DEG,
    SIGMA_M,
    calibrated_config,
    on_grid,
    robot_run,
    rollo_score,
)
from rollo.filter.batch import run_batch  # noqa: E402
from rollo.filter.model import Noise  # noqa: E402
from rollo.filter.types import FilterConfig, QMode  # noqa: E402
from rollo.run.calibrate import calibrate_arrays  # noqa: E402
from rollo.run.many import Cluster, run_many  # noqa: E402
from rollo.run.replay import replay_config  # noqa: E402

OUTAGES: dict[str, tuple[float, float] | None] = {"none": None, "30/10": (30.0, 10.0), "60/20": (60.0, 20.0)}


@dataclass(frozen=True, slots=True)
class Cell:
    robot: int
    rate_hz: float
    outage: str
    seed: int


@dataclass(frozen=True, slots=True)
class CellResult:
    cell: Cell
    ape_m: float
    outage_rmse_m: float  # NaN without outages
    nees_inside: float


def run_cell(cell: Cell) -> CellResult:
    """Replay, calibrate on the first half, filter with the fit, score the second half."""
    run = robot_run(cell.robot, cell.rate_hz, OUTAGES[cell.outage], cell.seed)
    settings, truth, odometry, meas = run.settings, run.truth, run.odometry, run.measurements
    t_start, half, grid, outage = run.t_start, run.half, run.grid, run.outage
    r = (SIGMA_M, SIGMA_M, math.radians(SIGMA_DEG))
    base = replay_config(settings, Noise((0.002, 0.002, 0.004), r))
    base = FilterConfig(noise=base.noise, q_mode=QMode.STEP, timeout_s=base.timeout_s, grid_s=GRID_S)
    fitted = calibrate_arrays(odometry, meas, truth, (t_start, half), base)
    config = calibrated_config(fitted, base.timeout_s, r)
    result, _ = run_batch(fitted.params.odometry.apply(odometry), meas, config)
    rows = on_grid(result.t_s) & (result.t_s >= grid[0]) & (result.t_s <= grid[-1] + 1e-9)
    s = rollo_score(result, rows, grid, truth, outage)
    return CellResult(cell, s.rmse_m, s.rmse_outage_m, s.nees_inside)


def table(results: list[CellResult]) -> str:
    lines = [f"{'robot':>5} {'mocap':>6} {'outage':>7} {'seed':>4} {'APE':>9} {'in outage':>10} {'NEES in band':>13}"]
    for r in results:
        c = r.cell
        inside = "—" if math.isnan(r.outage_rmse_m) else f"{r.outage_rmse_m * 1e3:.1f}mm"
        lines.append(
            f"{c.robot:>5} {c.rate_hz:>4g}Hz {c.outage:>7} {c.seed:>4} {r.ape_m * 1e3:>7.1f}mm {inside:>10}"
            f" {r.nees_inside * 100:>11.1f} %"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default="1,2,3,4,5")
    parser.add_argument("--rates", default="1,5,25")
    parser.add_argument("--outages", default="none,30/10,60/20", help="outage patterns: none, PERIOD/LENGTH")
    parser.add_argument("--seeds", type=int, default=1)
    args = parser.parse_args()
    if not DATASET.is_dir():
        raise SystemExit(f"MRCLAM Dataset 6 not found at {DATASET}")
    outages = args.outages.split(",")
    unknown = [o for o in outages if o not in OUTAGES]
    if unknown:
        raise SystemExit(f"unknown outage pattern(s) {', '.join(unknown)}: {', '.join(OUTAGES)}")
    cells = [
        Cell(robot, float(rate), outage, seed)
        for robot in (int(x) for x in args.robots.split(","))
        for rate in args.rates.split(",")
        for outage in outages
        for seed in range(1, args.seeds + 1)
    ]
    print(
        f"{len(cells)} cells: robots {args.robots} × mocap {args.rates} Hz × outages {', '.join(outages)}"
        f" × {args.seeds} seed(s)"
    )
    timings: list[tuple[str, float]] = []
    tables: list[str] = []
    for label, jobs in (("--jobs 1", 1), ("--jobs 2", 2)):
        start = time.perf_counter()
        tables.append(table(run_many(run_cell, cells, jobs)))
        timings.append((label, time.perf_counter() - start))
    import dask
    from distributed import LocalCluster

    # Dask's nanny starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which turns off glibc's
    # adaptive mmap threshold: every array over 128 KiB is then mapped and unmapped, and a cell
    # took 2.3 s on a worker against 1.3 s in a plain process (measured). Left to glibc here.
    dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None})
    cluster = LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address="127.0.0.1:0"
    )
    with cluster:
        start = time.perf_counter()
        tables.append(table(run_many(run_cell, cells, 1, scheduler=Cluster(cluster.scheduler_address))))
        timings.append(("LocalCluster, 2 workers", time.perf_counter() - start))
    print(tables[0])
    same = all(t == tables[0] for t in tables)
    print(f"tables identical across the three: {'yes' if same else 'NO'}")
    base = timings[0][1]
    print("wall time: " + "; ".join(f"{label} {s:.1f} s ({base / s:.2f}× jobs 1)" for label, s in timings))
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()

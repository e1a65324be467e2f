"""``rollo eval --plot FILE``: the evaluation as a figure without a display (PNG, PDF or SVG).

evo's plots, in one page: the trajectories as scored (moved by the alignment) on the truth, the
APE over time with its RMSE, median and mean, and NEES over time on a log scale inside its χ²
band. matplotlib is an optional extra (``pip install 'rollo[plot]'``); its object API draws into
a buffer, no backend or window is chosen, and the file is renamed into place when complete.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rollo.errors import RolloError
from rollo.io.files import write_atomically

if TYPE_CHECKING:
    from rollo.record.style import Source
    from rollo.run.eval import EvalReport

#: The figure formats by file suffix, as matplotlib names them.
PLOT_FORMATS = {".png": "png", ".pdf": "pdf", ".svg": "svg"}


class PlotError(RolloError):
    """The plot cannot be made (no matplotlib, a suffix it does not write)."""


def plot_format(path: Path) -> str:
    """The format matplotlib writes ``path`` in, by its suffix; a suffix it is not is refused."""
    written = PLOT_FORMATS.get(path.suffix.lower())
    if written is None:
        raise PlotError(f"--plot {path}: the file ends in {', '.join(PLOT_FORMATS)}")
    return written


def check_plot_path(path: Path) -> None:
    """Refuse a suffix the plot is not written as, and a missing matplotlib, before the work."""
    plot_format(path)
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise PlotError("--plot needs matplotlib: pip install 'rollo[plot]' (or pip install matplotlib)") from None


def _rgb(source: Source) -> tuple[float, float, float]:
    r, g, b = (c / 255.0 for c in source.color)
    return (r, g, b)


#: the truth: the viewer's light grey is lost on paper, drawn dark
_TRUTH_ON_PAPER = (0.25, 0.25, 0.25)


def write_plot(report: EvalReport, path: Path) -> None:
    """Draw ``report`` to ``path`` (its suffix chooses the format), atomically."""
    check_plot_path(path)
    from matplotlib.figure import Figure

    # the viewer's colours and names (imported here: the CLI builds its options without Rerun)
    from rollo.record.style import DEAD_RECKONING, ESTIMATE, SMOOTHED

    sources = {"estimate": ESTIMATE, "smoothed": SMOOTHED, "dead_reckoning": DEAD_RECKONING}

    figure = Figure(figsize=(13.0, 7.5), layout="constrained")
    grid = figure.add_gridspec(2, 2, width_ratios=(1.0, 1.4))
    trajectories = figure.add_subplot(grid[:, 0])
    errors = figure.add_subplot(grid[0, 1])
    consistency = figure.add_subplot(grid[1, 1])
    origin_s = report.origin_s
    figure.suptitle(f"{report.run}: against {report.truth_label}, alignment {report.alignment}", fontsize=11, wrap=True)

    drawn_truth = False
    for subject in report.subjects:
        source = sources.get(subject.name, ESTIMATE)
        if not drawn_truth:
            truth_xy = subject.reference_xy
            trajectories.plot(*truth_xy.T, "--", color=_TRUTH_ON_PAPER, lw=1.2, label="truth")
            drawn_truth = True
        trajectories.plot(*subject.aligned_xy.T, color=_rgb(source), lw=1.0, label=source.label)
    trajectories.set_aspect("equal", adjustable="datalim")
    trajectories.set_xlabel("x (m)")
    trajectories.set_ylabel("y (m)")
    trajectories.set_title("Trajectories as scored")
    trajectories.grid(True, alpha=0.3)
    trajectories.legend(loc="best", fontsize=8)

    for subject in report.subjects:
        if subject.name == "dead_reckoning":  # metres beside millimetres: the table has it
            continue
        source = sources.get(subject.name, ESTIMATE)
        ape = subject.ape
        errors.plot(ape.t_s - origin_s, ape.translation_m * 1e3, color=_rgb(source), lw=0.8, label=source.label)
        stats = ape.translation
        for value, style, name in (
            (stats.rmse, "-", "RMSE"),
            (stats.median, ":", "median"),
            (stats.mean, "--", "mean"),
        ):
            label = f"{source.label} {name} {value * 1e3:.1f} mm"
            errors.axhline(
                value * 1e3,
                color="black" if subject.name == "estimate" else _rgb(source),
                ls=style,
                lw=1.1,
                label=label,
            )
    errors.set_xlabel("time since the start (s)")
    errors.set_ylabel("APE position (mm)")
    errors.set_title("Absolute position error")
    errors.set_ylim(bottom=0.0)
    errors.grid(True, alpha=0.3)
    errors.legend(loc="upper left", fontsize=8, ncols=2)

    if report.nees_series is not None and report.nees is not None:
        t, nees = report.nees_series
        low, high = report.nees.sample_band
        consistency.axhspan(low, high, color=_rgb(ESTIMATE), alpha=0.12, label=f"χ²(3) 95 % band {low:.2f}–{high:.2f}")
        floor = max(1e-6, float(np.nanmin(nees[nees > 0])) if np.any(nees > 0) else 1e-6)
        consistency.semilogy(t - origin_s, np.clip(nees, floor, None), ".", ms=1.5, color=_rgb(ESTIMATE), label="NEES")
        consistency.set_title(
            f"NEES: mean {report.nees.mean:.2f}, {report.nees.inside_fraction * 100:.1f} % inside its 95 % band"
        )
        consistency.legend(loc="upper right", fontsize=8)
    else:
        consistency.text(
            0.5, 0.5, "no NEES: the recording has no covariances", ha="center", transform=consistency.transAxes
        )
        consistency.set_title("NEES")
    consistency.set_xlabel("time since the start (s)")
    consistency.set_ylabel("NEES (log)")
    consistency.grid(True, alpha=0.3)

    buffer = io.BytesIO()
    figure.savefig(buffer, format=plot_format(path), dpi=120)
    try:
        write_atomically(path, buffer.getvalue())
    except OSError as exc:
        raise PlotError(f"cannot write {path}: {exc.strerror or exc}") from None


__all__ = ["PLOT_FORMATS", "PlotError", "check_plot_path", "plot_format", "write_plot"]

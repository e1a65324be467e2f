"""A run's blueprint with a tab of ``rollo eval``'s series (``RUN.eval.rrd``) beside it."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import Focus, map_view, series_view
from rollo.record import paths


def _errors(subject: str, title: str) -> rrb.Vertical:
    """One subject's errors, one unit a plot: its position APE (mm), heading APE (°), RPE (mm)."""
    ape_mm, heading_deg, rpe_mm = paths.EVAL_METRICS
    return rrb.Vertical(
        # one series a plot, named in its title: no legend over the data
        series_view(f"{title}: APE position (mm)", paths.eval_series(ape_mm, subject), legend=False),
        series_view(f"{title}: APE heading (°)", paths.eval_series(heading_deg, subject), legend=False),
        series_view(f"{title}: RPE position (mm)", paths.eval_series(rpe_mm, subject), legend=False),
    )


def _bands() -> rrb.Vertical:
    """The estimate's error against the truth per axis, inside the ±2σ the filter claimed."""
    units = dict(zip(paths.EVAL_ERROR_AXES, ("x (mm)", "y (mm)", "θ (°)"), strict=True))
    return rrb.Vertical(
        *[
            series_view(f"Error {units[axis]} with the filter's ±2σ", paths.eval_error(axis), legend=False)
            for axis in paths.EVAL_ERROR_AXES
        ]
    )


def eval_tab(focus: Focus | None = None) -> rrb.Vertical:
    """The eval series: the estimate's errors and dead reckoning's side by side (never on one
    axis: millimetres against metres), the error against the truth inside its ±2σ, NEES on a log
    scale, the outage-drift bars, the aligned trajectories on a map of their own, and the printed
    table."""
    aligned = map_view("Aligned against the truth (as scored)", focus, paths.EVAL_MAP)
    return rrb.Vertical(
        rrb.Horizontal(
            _errors("estimate", "Estimate"),
            _errors("smoothed", "Smoothed"),  # replay --smooth: what the table scores beside
            _bands(),
            _errors("dead_reckoning", "Dead reckoning"),
            rrb.Vertical(
                aligned,
                series_view("log₁₀ NEES and its χ²(3) 95 % band", paths.EVAL_NEES_LOG10),
                rrb.BarChartView(name="Error at the end of an outage (mm) by its length (s)", origin=paths.EVAL_DRIFT),
                row_shares=[3, 2, 2],
            ),
            column_shares=[2, 2, 2, 2, 3],
        ),
        rrb.TextDocumentView(name="rollo eval", origin=f"{paths.EVAL}/summary"),  # full width: the table's lines
        row_shares=[4, 1],
        name="Eval",
    )


def with_eval(run: rrb.Blueprint, focus: Focus | None = None) -> rrb.Blueprint:
    """``run``'s layout as the first tab, the eval series as the second, shown first."""
    series = eval_tab(focus)
    layout = run.root_container
    if layout is not None and layout.name is None:
        layout.name = "Run"
    tabs = rrb.Tabs(series) if layout is None else rrb.Tabs(layout, series, active_tab=1)
    parts: list[rrb.BlueprintPart] = [tabs]
    parts += [panel for panel in (run.blueprint_panel, run.time_panel, run.selection_panel) if panel is not None]
    return rrb.Blueprint(*parts)

"""A run's blueprint with a tab of ``rollo eval``'s series (``RUN.eval.rrd``) beside it."""

from __future__ import annotations

import rerun.blueprint as rrb

from rollo.blueprints.views import series_view
from rollo.record import paths


def with_eval(run: rrb.Blueprint) -> rrb.Blueprint:
    """``run``'s layout as the first tab, the eval series (APE, RPE per metre, NEES with its
    band, the printed table) as the second, shown first."""
    series = rrb.Vertical(
        rrb.Horizontal(
            series_view("APE translation (m)", f"{paths.EVAL}/ape_m"),
            series_view("RPE per metre, translation (m)", f"{paths.EVAL}/rpe_per_m_m"),
            series_view("NEES and its χ²(3) 95 % band", f"{paths.EVAL}/nees"),
        ),
        rrb.TextDocumentView(name="rollo eval", origin=f"{paths.EVAL}/summary"),  # full width: the table's lines
        row_shares=[3, 2],
        name="Eval",
    )
    layout = run.root_container
    if layout is not None and layout.name is None:
        layout.name = "Run"
    tabs = rrb.Tabs(series) if layout is None else rrb.Tabs(layout, series, active_tab=1)
    parts: list[rrb.BlueprintPart] = [tabs]
    parts += [panel for panel in (run.blueprint_panel, run.time_panel, run.selection_panel) if panel is not None]
    return rrb.Blueprint(*parts)

"""A run's summary: static, about the whole run. Text, and tables as named columns."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import rerun as rr

from rollo.record import paths

Columns = Mapping[str, Sequence[float | int | str] | float]


def log_summary_text(rec: rr.RecordingStream, text: str) -> None:
    rec.log(paths.SUMMARY, rr.TextDocument(text), static=True)


def log_summary_table(rec: rr.RecordingStream, entity: str, columns: Columns) -> None:
    """One table of the summary (e.g. :data:`~rollo.record.paths.SUMMARY_SQUARES`)."""
    table = rr.AnyValues()
    for name, values in columns.items():
        table = table.with_component_from_data(name, values)
    rec.log(entity, table, static=True)


__all__ = ["Columns", "log_summary_table", "log_summary_text"]

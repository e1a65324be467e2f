"""Waypoint files for ``rollo follow --waypoints`` (pure): a CSV of ``x,y`` (m) per line, with or
without a header line, or a TUM trajectory (``t x y z qx qy qz qw``: its x and y)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from rollo.formats.text import first_sentence, load_table
from rollo.formats.tum import TUM_COLUMNS


def read_waypoints(path: Path) -> np.ndarray:
    """(n, 2) x, y (m) of the waypoints in ``path``; a ValueError that says why it is not one."""
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError("not a text file") from None
    lines = [line for line in text.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    if lines and not _numeric(lines[0]):
        lines = lines[1:]  # a header: x,y
    if not lines:
        raise ValueError("no waypoints in the file")
    delimiter = "," if "," in lines[0] else None
    try:
        table = load_table(io.StringIO("\n".join(lines)), delimiter=delimiter)
    except ValueError as exc:
        raise ValueError(f"expected x,y per line (or a TUM trajectory): {first_sentence(exc)}") from None
    if table.shape[1] == TUM_COLUMNS:
        points = table[:, 1:3]
    elif table.shape[1] == 2:
        points = table
    else:
        raise ValueError(f"expected 2 numbers a line (x,y) or {TUM_COLUMNS} (TUM), got {table.shape[1]}")
    if not np.all(np.isfinite(points)):
        raise ValueError("waypoints must be finite numbers")
    return np.ascontiguousarray(points, dtype=np.float64)


def _numeric(line: str) -> bool:
    try:
        [float(field) for field in line.replace(",", " ").split()]
    except ValueError:
        return False
    return True


__all__ = ["read_waypoints"]

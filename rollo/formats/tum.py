"""TUM trajectory files: ``t x y z qx qy qz qw`` per line, for evo and other tools."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from rollo.formats.text import load_table
from rollo.io.files import write_atomically
from rollo.numerics.angles import wrap_angle

TUM_COLUMNS = 8


def write_tum(path: Path, t_s: np.ndarray, x_m: np.ndarray, y_m: np.ndarray, theta_rad: np.ndarray) -> None:
    """A planar trajectory as TUM: z = 0, rotation about z by θ."""
    half = np.asarray(theta_rad) / 2.0
    table = np.column_stack(
        [t_s, x_m, y_m, np.zeros_like(half), np.zeros_like(half), np.zeros_like(half), np.sin(half), np.cos(half)]
    )
    text = io.StringIO()
    np.savetxt(text, table, fmt="%.9f", delimiter=" ")
    write_atomically(path, text.getvalue().encode())


def read_tum(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t, x, y, θ) of a planar TUM file (θ from the quaternion's rotation about z). A file that
    is not one is a ValueError that says why."""
    table = load_table(path)  # an empty file: the check below says it
    if table.size == 0:
        raise ValueError("no poses in the file")
    if table.shape[1] != TUM_COLUMNS:
        raise ValueError(f"a TUM line has {TUM_COLUMNS} numbers (t x y z qx qy qz qw), this file has {table.shape[1]}")
    if len(table) < 2:
        raise ValueError(f"a trajectory needs at least 2 poses, this file has {len(table)}")
    theta = 2.0 * np.arctan2(table[:, 6], table[:, 7])
    return table[:, 0], table[:, 1], table[:, 2], wrap_angle(theta)

"""TUM trajectory files: ``t x y z qx qy qz qw`` per line, for evo and other tools."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from rollo.formats.text import load_table
from rollo.io.files import write_atomically
from rollo.numerics.angles import wrap_angle
from rollo.numerics.trajectory import Trajectory

TUM_COLUMNS = 8


def write_tum(path: Path, trajectory: Trajectory) -> None:
    """A planar trajectory as TUM: z = 0, rotation about z by θ (wrapped)."""
    half = wrap_angle(trajectory.theta) / 2.0
    zeros = np.zeros_like(half)
    table = np.column_stack([trajectory.t_s, trajectory.xy, zeros, zeros, zeros, np.sin(half), np.cos(half)])
    text = io.StringIO()
    np.savetxt(text, table, fmt="%.9f", delimiter=" ")
    write_atomically(path, text.getvalue().encode())


def read_tum(path: Path) -> Trajectory:
    """A planar TUM file's poses, as written (θ from the quaternion's rotation about z). A file
    that is not one is a ValueError that says why."""
    table = load_table(path)  # an empty file: the check below says it
    if table.size == 0:
        raise ValueError("no poses in the file")
    if table.shape[1] != TUM_COLUMNS:
        raise ValueError(f"a TUM line has {TUM_COLUMNS} numbers (t x y z qx qy qz qw), this file has {table.shape[1]}")
    if len(table) < 2:
        raise ValueError(f"a trajectory needs at least 2 poses, this file has {len(table)}")
    theta = 2.0 * np.arctan2(table[:, 6], table[:, 7])
    return Trajectory(table[:, 0], np.column_stack([table[:, 1], table[:, 2], wrap_angle(theta)]))

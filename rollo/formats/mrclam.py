"""UTIAS MRCLAM files: ``RobotN_Odometry.dat`` (t, v m/s, w rad/s: the logged velocity commands)
and ``RobotN_Groundtruth.dat`` (t, x, y, θ from Vicon); 4 comment lines, whitespace separated."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rollo.errors import RolloError
from rollo.formats.text import first_sentence, load_table
from rollo.numerics.timeseries import last_per_stamp
from rollo.numerics.trajectory import Trajectory


class MrclamError(RolloError):
    """A MRCLAM folder or file rollo cannot read."""


def _table(path: Path, columns: int) -> np.ndarray:
    try:
        table = load_table(path, comments="#")
    except OSError as exc:
        raise MrclamError(f"cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise MrclamError(f"{path}: not a text file (a MRCLAM table is text)") from None
    except ValueError as exc:
        raise MrclamError(f"{path}: not a MRCLAM table ({first_sentence(exc)})") from None
    if table.shape[1] < columns or not len(table) or not np.all(np.isfinite(table[:, :columns])):
        raise MrclamError(f"{path}: expected {columns} columns of numbers, found {table.shape[1]}")
    return table


def read_odometry(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, v, w), sorted; a repeated stamp keeps its last command."""
    table = _table(path, 3)
    table = table[last_per_stamp(table[:, 0])]
    return table[:, 0], table[:, 1], table[:, 2]


def read_groundtruth(path: Path) -> Trajectory:
    """The Vicon poses, sorted, repeated stamps dropped."""
    table = _table(path, 4)
    table = table[last_per_stamp(table[:, 0])]
    return Trajectory(table[:, 0], table[:, 1:4])


#: The robots of a MRCLAM dataset (``Robot1_Odometry.dat`` … ``Robot5_…``).
ROBOT_IDS = range(1, 6)


def robot_files(folder: Path, robot_id: int) -> tuple[Path, Path]:
    odometry = folder / f"Robot{robot_id}_Odometry.dat"
    truth = folder / f"Robot{robot_id}_Groundtruth.dat"
    missing = [p.name for p in (odometry, truth) if not p.is_file()]
    if missing:
        raise MrclamError(f"{folder}: no {' or '.join(missing)} (is it a MRCLAM dataset folder, robots 1–5?)")
    return odometry, truth


__all__ = ["ROBOT_IDS", "MrclamError", "read_groundtruth", "read_odometry", "robot_files"]

"""Component columns made as arrow arrays directly from numpy: what Rerun's
``Archetype.columns(...)`` makes of the same arrays, without its Python conversions (each copies,
flattens and partitions the whole array again; an hour's replay sends 1.5 million rows). Each
function here is checked equal to Rerun's own conversion in tests/record/test_columns.py.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np
import pyarrow as pa
import rerun as rr
from rerun._send_columns import TimeColumnLike
from rerun.components import LineStrip3DBatch, Position3DBatch, ScalarBatch, Vector3DBatch


class _Batch:
    """An arrow array already in a component's type (``rr.ComponentBatchLike``)."""

    def __init__(self, array: pa.Array) -> None:
        self._array = array

    def as_arrow_array(self) -> pa.Array:
        return self._array


def _rows_of(count: int, width: int) -> np.ndarray:
    """Offsets of ``count`` rows of ``width`` values each (int32, the leading 0 included)."""
    return np.arange(0, count * width + 1, width, dtype=np.int32)


def scalar_rows(values: np.ndarray) -> list[rr.ComponentColumn]:
    """(n,) values as n rows of one Scalars value, (n, k) values as n rows of k:
    ``rr.Scalars.columns(scalars=values.ravel()).partition([k] * n)``."""
    rows = np.ascontiguousarray(values, dtype=np.float64)
    width = 1 if rows.ndim == 1 else int(np.prod(rows.shape[1:]))
    flat = pa.array(rows.reshape(-1), type=ScalarBatch._ARROW_DATATYPE)
    return [rr.ComponentColumn(rr.Scalars.descriptor_scalars(), _Batch(flat), offsets=_rows_of(len(rows), width))]


def _vectors(xyz: np.ndarray, datatype: pa.DataType) -> pa.Array:
    flat = pa.array(np.ascontiguousarray(xyz, dtype=np.float32).reshape(-1), type=pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, type=datatype)


def point_rows(positions: np.ndarray) -> list[rr.ComponentColumn]:
    """(n, 3) positions as n rows of one point: ``rr.Points3D.columns(positions=positions)``."""
    array = _vectors(positions, Position3DBatch._ARROW_DATATYPE)
    return [rr.ComponentColumn(rr.Points3D.descriptor_positions(), _Batch(array), offsets=_rows_of(len(positions), 1))]


def arrow_rows(origins: np.ndarray, vectors: np.ndarray) -> list[rr.ComponentColumn]:
    """(n, 3) origins and vectors as n rows of one arrow: ``rr.Arrows3D.columns(origins=…, vectors=…)``."""
    offsets = _rows_of(len(origins), 1)
    return [
        rr.ComponentColumn(
            rr.Arrows3D.descriptor_vectors(), _Batch(_vectors(vectors, Vector3DBatch._ARROW_DATATYPE)), offsets=offsets
        ),
        rr.ComponentColumn(
            rr.Arrows3D.descriptor_origins(),
            _Batch(_vectors(origins, Position3DBatch._ARROW_DATATYPE)),
            offsets=offsets,
        ),
    ]


def strips_array(strips: np.ndarray) -> pa.Array:
    """(n, k, 3) points as n line strips of k points each, in Rerun's arrow type: what
    ``LineStrips3D.columns(strips=…)`` makes of them, without its Python loop over the strips
    (an hour's replay draws 50,000)."""
    count, points, _ = strips.shape
    datatype = LineStrip3DBatch._ARROW_DATATYPE
    vertices = _vectors(strips, datatype.value_type)
    return pa.ListArray.from_arrays(pa.array(_rows_of(count, points)), vertices, type=datatype)


def strip_rows(strips: np.ndarray) -> list[rr.ComponentColumn]:
    """(n, k, 3) points as n rows of one line strip of k points:
    ``rr.LineStrips3D.columns(strips=…).partition([1] * n)``."""
    array = strips_array(strips)
    return [rr.ComponentColumn(rr.LineStrips3D.descriptor_strips(), _Batch(array), offsets=_rows_of(len(strips), 1))]


#: Rows of one chunk: a longer ``send_columns`` goes to Rerun in pieces of this many. Rerun
#: encodes a chunk whole, and what it holds meanwhile grows with the chunk: an hour's 360 000
#: rows sent at once held 45 MB more than the same rows in pieces.
PIECE_ROWS = 20_000


class _Sliced:
    """Rows of a time or component column: what ``send_columns`` reads of either (its name or
    descriptor, and its arrow array), the array a slice of the column's."""

    def __init__(self, column: TimeColumnLike | rr.ComponentColumn, array: pa.Array) -> None:
        self._column = column
        self._array = array

    def timeline_name(self) -> str:
        assert not isinstance(self._column, rr.ComponentColumn)
        return self._column.timeline_name()

    def component_descriptor(self) -> rr.ComponentDescriptor:
        assert isinstance(self._column, rr.ComponentColumn)
        return self._column.component_descriptor()

    def as_arrow_array(self) -> pa.Array:
        return self._array


class PiecewiseStream(rr.RecordingStream):
    """A recording stream whose ``send_columns`` hands Rerun at most :data:`PIECE_ROWS` rows a
    chunk (zero-copy slices of the columns given); the rest is Rerun's own."""

    def send_columns(
        self,
        entity_path: str,
        indexes: Iterable[TimeColumnLike],
        columns: Iterable[rr.ComponentColumn],
        *,
        strict: bool | None = None,
    ) -> None:
        times, components = list(indexes), list(columns)
        given: list[TimeColumnLike | rr.ComponentColumn] = [*times, *components]
        arrays = [column.as_arrow_array() for column in given]
        rows = len(arrays[0]) if arrays else 0
        if rows <= PIECE_ROWS:
            super().send_columns(entity_path, times, components, strict=strict)
            return
        for start in range(0, rows, PIECE_ROWS):
            pieces = [
                _Sliced(column, array.slice(start, PIECE_ROWS)) for column, array in zip(given, arrays, strict=True)
            ]
            piece_components: Any = pieces[len(times) :]  # read as send_columns reads a ComponentColumn
            super().send_columns(entity_path, pieces[: len(times)], piece_components, strict=strict)


__all__ = ["PIECE_ROWS", "PiecewiseStream", "arrow_rows", "point_rows", "scalar_rows", "strip_rows", "strips_array"]

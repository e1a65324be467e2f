"""Columns made as arrow directly (:mod:`rollo.record.columns`) are what Rerun's own
``Archetype.columns(...)`` makes of the same arrays: the same descriptors, the same arrow rows."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
import rerun as rr
from rerun.components import LineStrip3DBatch

from rollo.record.columns import (
    PIECE_ROWS,
    PiecewiseStream,
    arrow_rows,
    point_rows,
    scalar_rows,
    strip_rows,
    strips_array,
)

RNG = np.random.default_rng(4)


def _as_sent(columns: Iterable[rr.ComponentColumn]) -> list[tuple[str, pa.Array]]:
    """What send_columns takes of each column: its descriptor and its arrow array."""
    return [(str(c.component_descriptor()), c.as_arrow_array()) for c in columns]


def _same(ours: Iterable[rr.ComponentColumn], theirs: Iterable[rr.ComponentColumn]) -> None:
    made, expected = _as_sent(ours), _as_sent(theirs)
    assert [name for name, _ in made] == [name for name, _ in expected]
    for (name, array), (_, other) in zip(made, expected, strict=True):
        assert array.equals(other), name


@pytest.mark.parametrize("shape", [(1000,), (1000, 3), (1000, 6), (0,), (0, 2)])
def test_scalar_rows_are_rerun_s_scalars_partitioned_by_row(shape: tuple[int, ...]) -> None:
    values = RNG.normal(size=shape)
    width = 1 if len(shape) == 1 else shape[1]
    theirs = rr.Scalars.columns(scalars=values.ravel()).partition(np.full(shape[0], width))
    _same(scalar_rows(values), theirs)
    if shape[0]:
        assert scalar_rows(values)[0].as_arrow_array()[7].as_py() == np.atleast_1d(values[7]).tolist()


def test_scalar_rows_take_any_float_array_as_float64() -> None:
    values = np.arange(12, dtype=np.float32).reshape(4, 3)[:, ::2]  # strided, float32
    _same(scalar_rows(values), rr.Scalars.columns(scalars=values.astype(np.float64).ravel()).partition([2] * 4))


def test_point_and_arrow_rows_are_rerun_s() -> None:
    origins, vectors = RNG.normal(size=(700, 3)), RNG.normal(size=(700, 3))
    _same(point_rows(origins), rr.Points3D.columns(positions=origins))
    _same(arrow_rows(origins, vectors), rr.Arrows3D.columns(origins=origins, vectors=vectors))
    assert point_rows(origins)[0].as_arrow_array()[5].as_py() == [origins[5].astype(np.float32).tolist()]


def test_strips_are_the_arrow_array_rerun_makes_of_them() -> None:
    strips = RNG.normal(size=(500, 20, 3))
    made = strips_array(strips)  # float64 in, float32 out, as Rerun's own conversion rounds them
    single = strips.astype(np.float32)
    assert made.equals(LineStrip3DBatch(single).as_arrow_array())
    assert len(made) == 500 and made[3].as_py()[7] == [float(v) for v in strips[3, 7].astype(np.float32)]
    _same(strip_rows(strips), rr.LineStrips3D.columns(strips=single).partition(np.ones(500, dtype=np.int64)))
    assert len(strips_array(np.zeros((0, 2, 3)))) == 0


def test_a_long_send_goes_to_rerun_in_pieces_and_reads_back_whole(tmp_path: Path) -> None:
    from rerun.chunk import RrdReader

    rows = 2 * PIECE_ROWS + 7
    t_s = np.arange(rows) * 0.01
    xyz = RNG.standard_normal((rows, 3))
    heading = RNG.standard_normal(rows)
    path = tmp_path / "pieces.rrd"
    rec = PiecewiseStream("rollo_test")
    rec.save(str(path))
    columns = [*point_rows(xyz), *scalar_rows(heading)]
    rec.send_columns("pose", indexes=[rr.TimeColumn("run_time", duration=t_s)], columns=columns)
    rec.send_columns("short", indexes=[rr.TimeColumn("run_time", duration=t_s[:5])], columns=scalar_rows(heading[:5]))
    rec.flush()
    rec.disconnect()
    reader = RrdReader(path)
    chunks = [c for c in reader.stream(store=reader.recordings()[0]) if c.entity_path == "/pose"]
    assert [c.to_record_batch().num_rows for c in chunks] == [PIECE_ROWS, PIECE_ROWS, 7]
    read = pa.concat_tables([pa.Table.from_batches([c.to_record_batch()]) for c in chunks])
    positions = np.asarray(read.column("Points3D:positions").combine_chunks().flatten().flatten())
    assert np.array_equal(positions.reshape(-1, 3), xyz.astype(np.float32))
    assert np.array_equal(np.asarray(read.column("Scalars:scalars").combine_chunks().flatten()), heading)
    assert np.array_equal(read.column("run_time").to_numpy().astype(np.int64), (t_s * 1e9).astype(np.int64))

"""Reading recordings back with Rerun's own reader (``rerun.chunk.RrdReader``).

:func:`read_recording` gathers every chunk of the first recording store into one table per
entity path, rows in stored order (so a check can tell whether time ever went backwards).
"""

from __future__ import annotations

import contextlib
import os
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, TypeVar, cast

import numpy as np
import pyarrow as pa
from rerun.chunk import Chunk, RrdReader, StoreEntry
from rerun.error_utils import RerunWarning

from rollo.errors import RecordingError, RolloError
from rollo.numerics.angles import wrap_angle
from rollo.numerics.timeseries import seconds_of_ns
from rollo.numerics.trajectory import Trajectory
from rollo.process import Child, EndedError, NoAnswerError
from rollo.record import paths
from rollo.record.timeline import stamps_of_run_ns

T = TypeVar("T")
U = TypeVar("U")


_NUMPY_TYPES = {pa.int32(): np.int32, pa.int64(): np.int64, pa.float32(): np.float32, pa.float64(): np.float64}


def numbers(array: pa.Array) -> np.ndarray:
    """A numeric arrow array's values (a temporal one's as int64), read from its buffer without a
    copy. pyarrow's own ``to_numpy`` imports pandas where pandas is installed (0.15 s of an export
    or an eval) and a cast imports pyarrow.compute (30 ms of a replay's reading)."""
    kind = pa.int64() if pa.types.is_temporal(array.type) and array.type.bit_width == 64 else array.type
    dtype = _NUMPY_TYPES.get(kind)
    if dtype is None or array.null_count:
        return np.asarray(array.to_numpy(zero_copy_only=False))
    width = np.dtype(dtype).itemsize
    values: np.ndarray = np.frombuffer(array.buffers()[1], dtype=dtype, count=len(array), offset=width * array.offset)
    return values


def floats(values: pa.Array | np.ndarray) -> np.ndarray:
    """Numeric values (an arrow array's, or those :func:`numbers` gave) as float64. A signalling
    NaN in a float32 column (a flipped bit in a damaged file) reads as a NaN, without numpy's
    "invalid value" warning on the cast."""
    with np.errstate(invalid="ignore"):
        return np.asarray(numbers(values) if isinstance(values, pa.Array) else values, dtype=np.float64)


def nanoseconds(column: pa.ChunkedArray) -> np.ndarray:
    """A timeline's column (timestamps or durations, ns) as int64 ns."""
    parts = [numbers(chunk).astype(np.int64, copy=False) for chunk in column.chunks]
    return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)


@dataclass(frozen=True, slots=True)
class Recording:
    """One recording store read back."""

    application_id: str
    recording_id: str
    blueprint_application_ids: tuple[str, ...]
    tables: dict[str, pa.Table]  # entity path (without the leading '/') → rows on the timeline
    static: dict[str, pa.Table]  # entity path → static rows
    #: the settings the run stated it was made with (:data:`rollo.record.paths.SETTINGS_PROPERTY`)
    settings: dict[str, float | str] = field(default_factory=dict)

    def entity_paths(self) -> list[str]:
        return sorted(set(self.tables) | set(self.static))

    def rows(self, entity: str) -> int:
        """Rows on the timeline, or static rows for a static entity."""
        table = self.tables.get(entity, self.static.get(entity))
        return 0 if table is None else int(table.num_rows)

    def times_s(self, entity: str) -> np.ndarray:
        """Row stamps as float seconds since the epoch: the run's origin plus the rows' run time
        (an older or another writer's recording: its ``time`` timeline)."""
        table = self.tables[entity]
        if paths.TIMELINE in table.column_names:
            return seconds_of_ns(nanoseconds(table.column(paths.TIMELINE)))
        origin_s = self.settings.get(paths.RUN_ORIGIN_SETTING)
        if not isinstance(origin_s, float):
            raise RecordingError(f"{entity}: rows on {paths.RUN_TIMELINE} but no {paths.RUN_ORIGIN_SETTING} setting")
        return stamps_of_run_ns(nanoseconds(table.column(paths.RUN_TIMELINE)), origin_s)

    def column(self, entity: str, name: str) -> list[Any]:
        """Values of a component column, one list per row (timeline rows, else static ones)."""
        values: list[Any] = self._arrow_column(entity, name).to_pylist()
        return values

    def _arrow_column(self, entity: str, name: str) -> pa.ChunkedArray:
        """A component column by its name (``hex``) or its archetype-qualified one (``Scalars:scalars``)."""
        table = self.tables.get(entity)
        if table is None:
            table = self.static[entity]
        matches = [c for c in table.column_names if c == name or c.endswith(f":{name}")]
        if not matches:
            raise KeyError(f"{entity} has no column {name!r} (columns: {', '.join(table.column_names)})")
        return table.column(matches[0])

    def scalars(self, entity: str) -> np.ndarray:
        """The first value of each row of a Scalars entity, as floats (columnar)."""
        return _first_values(self._arrow_column(entity, "scalars"))

    def headings(self, entity: str) -> np.ndarray:
        """A heading series (rad) wrapped to (−π, π]: the plots hold headings unwrapped."""
        return wrap_angle(self.scalars(entity))

    def nis(self) -> np.ndarray:
        """The filter's NIS, one per update (:data:`rollo.record.paths.NIS_VALUE`'s second value)."""
        values: np.ndarray = self.scalar_rows(paths.NIS_VALUE, 2)[:, 1]
        return values

    def scalar_rows(self, entity: str, width: int) -> np.ndarray:
        """A Scalars entity with ``width`` values per row, as (rows, width) floats."""
        column = self._arrow_column(entity, "scalars").combine_chunks()
        values = floats(column.values)
        if len(values) != width * len(column):
            raise RecordingError(f"{entity}: expected {width} values per row")
        return values.reshape(len(column), width)

    def run_origin_s(self) -> float | None:
        """Run time 0 (s since the epoch): the recording's setting, else (an older recording) an
        entity's first row on both timelines; None for a recording without the run timeline."""
        origin_s = self.settings.get(paths.RUN_ORIGIN_SETTING)
        if isinstance(origin_s, float):
            return origin_s
        for table in self.tables.values():
            if paths.RUN_TIMELINE in table.column_names and paths.TIMELINE in table.column_names and table.num_rows:
                stamp_ns = int(nanoseconds(table.column(paths.TIMELINE).slice(0, 1))[0])
                run_ns = int(nanoseconds(table.column(paths.RUN_TIMELINE).slice(0, 1))[0])
                return (stamp_ns - run_ns) * 1e-9
        return None

    def estimate_rows(self, entity_of: Callable[[str], str] = paths.state_entity) -> Trajectory:
        """The filter's rows (stamps in s since the epoch), from the state entities (the pose
        glyph on the map is thinned), without their covariance; ``entity_of``
        :func:`~rollo.record.paths.smoothed_entity`: the smoother's rows."""
        t = self.times_s(entity_of("x_m"))
        x, y, heading = (entity_of(axis) for axis in paths.STATE_AXES)
        return Trajectory(t, np.column_stack([self.scalars(x), self.scalars(y), self.headings(heading)]))

    def vectors(self, entity: str, name: str) -> np.ndarray:
        """The first vector of each row (e.g. Points3D positions, Arrows3D origins), (rows, dim)."""
        column = self._arrow_column(entity, name).combine_chunks()
        starts = numbers(column.offsets)[:-1]
        fixed = column.values  # fixed_size_list<float>[dim]
        dim = fixed.type.list_size
        flat = floats(fixed.values).reshape(-1, dim)
        first: np.ndarray = flat[starts]
        return first


def read_recording(path: Path, entities: Sequence[str] | None = None) -> Recording:
    """Read a .rrd (only ``entities``, when given: see :func:`read_here`); :class:`RecordingError`
    if it is not a readable recording.

    Rerun's reader is native code that can abort the process on a corrupt file (a panic on a
    flipped bit); so the file is read in a forked child, and a child that dies is a one-line
    error about the file, not the end of rollo."""
    return contained(partial(read_here, entities=entities), path)


#: A reader that has not answered after this long is stopped (s): a corrupt file must not hang.
READ_TIMEOUT_S = 600.0


def contained(read: Callable[[Path], T], path: Path, timeout_s: float = READ_TIMEOUT_S) -> T:
    """``read(path)`` in a forked child (:class:`rollo.process.Child`); its result, or its
    :class:`RolloError`, comes back streamed."""
    with _started([read], path, timeout_s) as answers:
        return cast(T, answers()[0])


def contained_both(
    first: Callable[[Path], T], second: Callable[[Path], U], path: Path, timeout_s: float = READ_TIMEOUT_S
) -> tuple[T, U]:
    """:func:`contained` for two reads of one file at once, each in a child of its own (on two
    cores): both results, or the first one's error (the first read's if both failed)."""
    with started_both(first, second, path, timeout_s) as answers:
        return answers()


@contextlib.contextmanager
def started_both(
    first: Callable[[Path], T], second: Callable[[Path], U], path: Path, timeout_s: float = READ_TIMEOUT_S
) -> Iterator[Callable[[], tuple[T, U]]]:
    """:func:`contained_both`'s reads started: the block does other work while they read, and
    calls what it is given for their results. Leaving the block stops what still reads."""
    with _started([first, second], path, timeout_s) as answers:

        def both() -> tuple[T, U]:
            one, other = answers()
            return cast(T, one), cast(U, other)

        yield both


@contextlib.contextmanager
def _started(
    reads: Sequence[Callable[[Path], object]], path: Path, timeout_s: float
) -> Iterator[Callable[[], list[object]]]:
    if not path.is_file():
        raise RecordingError(f"cannot read {path}: {'a folder' if path.is_dir() else 'no such file'}")

    def failed(exc: Exception) -> Exception:
        return exc if isinstance(exc, RolloError) else RecordingError(f"cannot read {path}: {exc}")

    children: list[Child[object]] = []
    deadline = time.monotonic() + timeout_s

    def answers() -> list[object]:
        try:
            return [child.answer(max(0.0, deadline - time.monotonic())) for child in children]
        except NoAnswerError:
            raise RecordingError(f"cannot read {path}: no answer from the reader within {timeout_s:g} s") from None
        except EndedError as exc:
            if exc.signal_name is None:
                raise RecordingError(f"cannot read {path}: the reader ended without an answer") from None
            raise RecordingError(
                f"cannot read {path}: the file is corrupt (Rerun's reader failed on it: {exc.signal_name})"
            ) from None

    try:
        for read in reads:
            children.append(Child(partial(read, path), failed))
        yield answers
    finally:
        for child in children:
            child.stop()


@contextlib.contextmanager
def _nameable(path: Path) -> Iterator[Path]:
    """A name of ``path`` that Rerun's reader takes: itself, or, when it is not UTF-8 (a file
    system of another encoding), the open file's ``/proc/self/fd`` name."""
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        fd = os.open(path, os.O_RDONLY)
        try:
            yield Path(f"/proc/self/fd/{fd}")
        finally:
            os.close(fd)
        return
    yield path


def read_here(path: Path, entities: Sequence[str] | None = None) -> Recording:
    """:func:`read_recording` in this process: for a reader already running in the child (which
    turns the tables into what its parent needs before it sends them). ``entities`` (paths
    without the leading '/'): only those are read, and only their chunks are decoded where the
    file has Rerun's footer (it lists where each chunk is)."""
    try:
        with _nameable(path) as name, _rerun_quiet():
            try:
                return _read(name, entities)
            except RecordingError as exc:
                raise RecordingError(str(exc).replace(str(name), str(path))) from None
    except OSError as exc:
        raise RecordingError(f"cannot read {path}: {exc.strerror or exc}") from None


def _read(path: Path, entities: Sequence[str] | None) -> Recording:
    try:
        reader = RrdReader(path)
        stores = reader.recordings()
        if not stores:
            raise RecordingError(f"{path}: no recording in the file")
        store = stores[0]
        blueprints = tuple(b.application_id for b in reader.blueprints())
        batches: dict[str, list[pa.RecordBatch]] = {}
        static_batches: dict[str, list[pa.RecordBatch]] = {}
        settings: dict[str, float | str] = {}
        for chunk in _chunks(reader, store, entities):
            entity = chunk.entity_path.lstrip("/")
            if chunk.is_static:
                if entity == f"__properties/{paths.SETTINGS_PROPERTY}":
                    settings |= _settings(chunk.to_record_batch())
                elif not entity.startswith("__"):
                    static_batches.setdefault(entity, []).append(chunk.to_record_batch())
            elif paths.RUN_TIMELINE in chunk.timeline_names or paths.TIMELINE in chunk.timeline_names:
                batches.setdefault(entity, []).append(chunk.to_record_batch())
    except RecordingError:
        raise
    except Exception as exc:
        raise RecordingError(f"cannot read {path}: {exc}") from None
    tables = upgraded(_tables(batches))
    return Recording(store.application_id, store.recording_id, blueprints, tables, _tables(static_batches), settings)


def _settings(batch: pa.RecordBatch) -> dict[str, float | str]:
    """A settings row's values (each a one-value list), the row id aside."""
    out: dict[str, float | str] = {}
    for name, values in batch.to_pydict().items():
        if "RowId" in name:
            continue
        for value in values:
            if isinstance(value, list) and len(value) == 1 and isinstance(value[0], (int, float, str)):
                out[name] = value[0]
    return out


def _chunks(reader: RrdReader, store: StoreEntry, entities: Sequence[str] | None) -> Iterable[Chunk]:
    """The store's chunks in file order, of ``entities`` only when given."""
    if entities is None:
        return reader.stream(store=store)
    content = [f"/{entity}" for entity in with_legacy(entities)] + [f"/__properties/{paths.SETTINGS_PROPERTY}"]
    try:
        lazy = reader.store(store=store)
    except RuntimeError:  # a file without the footer (another writer's, an older Rerun's)
        return reader.stream(store=store).filter(content=content)
    return lazy.stream().filter(content=content)


#: Entities of the layout before issue 27's hour (a recording made then): read as today's.
LEGACY_HEADINGS = {"plots/heading_rad/truth": paths.TRUTH_POSE, "plots/heading_rad/mocap": paths.MOCAP_POSE}
LEGACY_WHEEL_SPEEDS = ("plots/wheel_speed_rad_s/left", "plots/wheel_speed_rad_s/right")
LEGACY_NIS = "plots/nis/nis"
_SCALARS = "Scalars:scalars"


def upgraded(tables: dict[str, pa.Table]) -> dict[str, pa.Table]:
    """An older recording's tables in today's layout: a pose's heading in its own rows (it was an
    entity of its own), the truth's arrows' origins as its positions, the two wheel speeds one
    entity, the NIS beside its log. Today's recordings pass through as they are."""
    out = dict(tables)
    for old, pose in LEGACY_HEADINGS.items():
        heading, table = out.pop(old, None), out.get(pose)
        if heading is not None and table is not None and table.num_rows == heading.num_rows:
            out[pose] = table.append_column(_SCALARS, heading.column(_SCALARS))
    truth = out.get(paths.TRUTH_POSE)
    if (
        truth is not None
        and "Arrows3D:origins" in truth.column_names
        and "Points3D:positions" not in truth.column_names
    ):
        out[paths.TRUTH_POSE] = truth.append_column("Points3D:positions", truth.column("Arrows3D:origins"))
    left, right = (out.pop(name, None) for name in LEGACY_WHEEL_SPEEDS)
    if left is not None and right is not None and left.num_rows == right.num_rows and paths.WHEEL_SPEEDS not in out:
        both = np.column_stack([_first_values(left.column(_SCALARS)), _first_values(right.column(_SCALARS))])
        out[paths.WHEEL_SPEEDS] = _with_scalars(left, both)
    nis = out.pop(LEGACY_NIS, None)
    if nis is not None:
        from rollo.record.filter_log import nis_rows

        out[paths.NIS_VALUE] = _with_scalars(nis, nis_rows(_first_values(nis.column(_SCALARS))))
    return out


def _first_values(column: pa.ChunkedArray) -> np.ndarray:
    """The first value of each row of a list column (a Scalars column), as floats."""
    rows = column.combine_chunks()
    first: np.ndarray = floats(numbers(rows.values)[numbers(rows.offsets)[:-1]])  # the first ones, then cast
    return first


def with_legacy(entities: Sequence[str]) -> list[str]:
    """``entities`` and what an older recording held them as (read too: :func:`upgraded` merges them)."""
    older = {
        **{pose: [heading] for heading, pose in LEGACY_HEADINGS.items()},
        paths.WHEEL_SPEEDS: list(LEGACY_WHEEL_SPEEDS),
        paths.NIS_VALUE: [LEGACY_NIS],
    }
    return [*entities, *(old for entity in entities for old in older.get(entity, []))]


def _with_scalars(table: pa.Table, rows: np.ndarray) -> pa.Table:
    """``table``'s rows (its row ids and times) with ``rows`` (n, k) as their Scalars."""
    n, k = rows.shape
    scalars = pa.ListArray.from_arrays(pa.array(np.arange(0, n * k + 1, k, dtype=np.int32)), pa.array(rows.ravel()))
    return table.drop_columns([_SCALARS]).append_column(_SCALARS, scalars)


def _tables(batches: dict[str, list[pa.RecordBatch]]) -> dict[str, pa.Table]:
    return {
        entity: pa.concat_tables([pa.Table.from_batches([p]) for p in parts], promote_options="default")
        for entity, parts in batches.items()
    }


def application_id_of(path: Path) -> str:
    """Application id of the first recording in a .rrd (read as :func:`read_recording` does)."""
    return contained(_application_id_of, path)


@contextlib.contextmanager
def _rerun_quiet() -> Iterator[None]:
    """Rerun's reader warns on a file without its footer (a live run's, on purpose) or with a cut
    last message (what is whole is read): rollo tells what a recording lacks itself, in one line."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RerunWarning)
        yield


def _application_id_of(path: Path) -> str:
    try:
        with _nameable(path) as name, _rerun_quiet():
            stores = RrdReader(name).recordings()
    except Exception as exc:
        raise RecordingError(f"cannot read {path}: {exc}") from None
    if not stores:
        raise RecordingError(f"{path}: no recording in the file")
    return stores[0].application_id

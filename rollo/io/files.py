"""Output files that never destroy an older one: written beside the target, renamed into place."""

from __future__ import annotations

import contextlib
import hashlib
import os
from datetime import datetime
from pathlib import Path

from rollo.errors import OutputExistsError, RecordingError

#: The longest file name most file systems take (bytes).
NAME_MAX_BYTES = 255


def partial_path(target: Path) -> Path:
    """The temporary file an output is written to before it replaces ``target``: beside it,
    hidden, named for this process, and never longer than a file name may be (a target's name of
    250 bytes is cut, not refused)."""
    tag = f".partial-{os.getpid()}"
    return target.with_name(f".{_fitted(target.name, NAME_MAX_BYTES - 1 - len(tag))}{tag}")


def _fitted(name: str, room: int) -> str:
    """``name`` in at most ``room`` bytes: as it is when it fits, else cut and told apart from
    other names cut the same (a recording's .rrd and its .rbl) by a hash of the whole."""
    raw = os.fsencode(name)
    if len(raw) <= room:
        return name
    digest = hashlib.sha256(raw).hexdigest()[:8]
    return os.fsdecode(raw[: room - 9]) + "~" + digest


#: The partial files this process is writing now (see :func:`remove_open_partials`).
_open_partials: set[Path] = set()


def opened_partial(path: Path) -> None:
    """``path`` (a partial file) is being written by this process."""
    _open_partials.add(path)


def closed_partial(path: Path) -> None:
    """``path`` was put in place or removed."""
    _open_partials.discard(path)


def remove_open_partials() -> None:
    """Remove every partial file this process is writing: a worker stopped half way (SIGTERM)
    leaves nothing behind."""
    for path in list(_open_partials):
        with contextlib.suppress(OSError):
            path.unlink()
        _open_partials.discard(path)


def is_partial(path: Path) -> bool:
    """A temporary output of a run (see :func:`partial_path`), not a user's file."""
    return path.name.startswith(".") and ".partial-" in path.name


def keep_beside(temp: Path, target: Path, what: str = "incomplete") -> Path:
    """Give ``temp`` a name of its own beside ``target`` (``STEM.incomplete.rrd``, then
    ``STEM.incomplete-2.rrd``…): never over another file. Returns the name."""
    for number in range(1, 1000):
        tag = f".{what}" + ("" if number == 1 else f"-{number}") + target.suffix
        candidate = target.with_name(_fitted(target.stem, NAME_MAX_BYTES - len(os.fsencode(tag))) + tag)
        try:
            os.link(temp, candidate)
        except FileExistsError:
            continue
        temp.unlink()
        return candidate
    raise FileExistsError(f"no free name beside {target}")


def write_atomically(path: Path, data: bytes) -> None:
    """Write ``data`` beside ``path`` and rename it into place: a failed write (OSError) leaves
    an older file of that name as it was, and no temporary file behind."""
    temp = partial_path(path)
    try:
        temp.write_bytes(data)
        os.replace(temp, path)
    except OSError:
        temp.unlink(missing_ok=True)
        raise


def blueprint_path(rrd_path: Path) -> Path:
    """The .rbl written beside a recording."""
    return rrd_path.with_suffix(".rbl")


def refuse_input_as_output(output: Path, *inputs: Path) -> None:
    """An output that is one of the inputs would be emptied before it is read."""
    for source in inputs:
        if output.resolve() == source.resolve():
            raise RecordingError(f"{output} is the input: give another output file")


def check_output(path: Path, *, overwrite: bool = True, suffix: str | None = ".rrd") -> Path:
    """Fail early if ``path`` cannot be written (or, without ``overwrite``, exists already);
    nothing is created or truncated: outputs are written beside and renamed into place."""
    if suffix is not None and path.suffix != suffix:
        raise RecordingError(f"output {str(path)!r} must end in {suffix}")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise RecordingError(f"cannot write {str(path)!r}: folder {str(parent)!r} does not exist")
    if path.is_dir():
        raise RecordingError(f"cannot write {str(path)!r}: it is a folder")
    if not overwrite:
        for existing in (path, blueprint_path(path)) if suffix == ".rrd" else (path,):
            if existing.exists():
                raise OutputExistsError(f"{str(existing)!r} exists: give --overwrite to replace it, or another name")
    probe = partial_path(path)  # the file the output is written to first, created and removed
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
        probe.unlink()
    except FileExistsError:
        pass  # this process writes it already
    except OSError as exc:
        raise RecordingError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    return path


def default_output(kind: str, now: datetime | None = None) -> Path:
    """``rollo-<kind>-YYYYmmdd-HHMMSS.rrd`` in the current directory."""
    stamp = (now or datetime.now()).strftime("%Y%m%d-%H%M%S")
    return Path(f"rollo-{kind}-{stamp}.rrd")

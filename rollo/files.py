"""Output files that never destroy an older one: written beside the target, renamed into place."""

from __future__ import annotations

import os
from pathlib import Path


def partial_path(target: Path) -> Path:
    """The temporary file an output is written to before it replaces ``target``."""
    return target.with_name(f"{target.stem}.partial-{os.getpid()}{target.suffix}")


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

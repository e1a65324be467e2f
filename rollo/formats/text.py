"""What the text-table readers share: numpy's loadtxt without its warnings, its errors short."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import IO, Any

import numpy as np


def load_table(source: Path | IO[str], **kwargs: Any) -> np.ndarray:
    """``np.loadtxt(source, ndmin=2, **kwargs)``, quiet: numpy warns about an empty table, and
    each reader says what is missing itself."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        table: np.ndarray = np.loadtxt(source, ndmin=2, **kwargs)
    return table


def first_sentence(exc: BaseException) -> str:
    """numpy's parse errors end in advice for programmers (use ``usecols``): the first line only."""
    return str(exc).strip().splitlines()[0].split(". ")[0] if str(exc).strip() else type(exc).__name__

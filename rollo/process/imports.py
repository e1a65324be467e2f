"""A rollo command runs without pandas and scipy, as rollo's own install has it (rollo depends on
neither).

Where they are installed for something else (evo, FilterPy, Jupyter), two of rollo's
dependencies import them on their own: pyarrow imports pandas at its first conversion of a Python
object (Rerun's logging of any string, a list in the reader), numba imports scipy to look for
BLAS. That is 0.25–0.45 s and 47 MB more on every command that records, reads a recording or
filters, for nothing: rollo hands pyarrow no pandas object and compiles no BLAS call. So a
command's imports of them fail, as where they are not installed. ``benchmarks/start_speed.py``
measures what it buys; ``ROLLO_ONE_PROCESS=1`` turns it off, as it turns off every process trick,
and so does either package imported already (``python -c "import pandas; …"``).
"""

from __future__ import annotations

import importlib.abc
import sys
from collections.abc import Sequence
from types import ModuleType

from rollo.process.switch import one_process

#: The packages that rollo's dependencies import if they are there and no rollo command uses.
UNUSED_PACKAGES = ("pandas", "scipy")


class _NotInstalled(importlib.abc.MetaPathFinder):
    """Finds :data:`UNUSED_PACKAGES` nowhere: their imports raise ModuleNotFoundError, from Python
    and from compiled code alike (a ``None`` in ``sys.modules`` is not seen by Cython's import)."""

    def find_spec(self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None) -> None:
        if fullname.partition(".")[0] in UNUSED_PACKAGES:
            raise ModuleNotFoundError(f"No module named {fullname!r} (a rollo command runs without it)", name=fullname)


def without_unused_packages() -> bool:
    """Make this process's imports of :data:`UNUSED_PACKAGES` fail, as where they are not
    installed; False where one of them is imported already or under
    :func:`~rollo.process.switch.one_process`. For a command's processes, not a library's caller."""
    if one_process() or any(name in sys.modules for name in UNUSED_PACKAGES):
        return False
    if not any(isinstance(finder, _NotInstalled) for finder in sys.meta_path):
        sys.meta_path.insert(0, _NotInstalled())
    return True


__all__ = ["UNUSED_PACKAGES", "without_unused_packages"]

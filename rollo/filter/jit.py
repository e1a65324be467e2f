"""numba on first use: a module's kernels are compiled (or loaded from numba's cache) when a filter
first runs, not when rollo is imported. Importing numba and loading its code costs about 0.3 s and
100 MB; the commands that never filter do not pay it, and a replay pays it while its input is
being read in another process (:func:`rollo.filter.batch.warm_up`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from types import SimpleNamespace
from typing import Any

#: Each function's one dispatcher, wherever it is compiled: a helper that two modules' kernels call
#: (``inverse_sym3``, ``wrap_angle_scalar``) is compiled, or loaded from the cache, once.
_DISPATCHERS: dict[Callable[..., Any], Any] = {}


def compile_in_place(namespace: dict[str, Any], names: Sequence[str]) -> SimpleNamespace:
    """Compile ``namespace[name]`` for each of ``names`` with numba (``cache=True``), in place, and
    return them by name. In place because a kernel calls its helpers by their global names, which
    numba looks up in the kernel's module when it compiles it: the helpers must be compiled where
    the kernel finds them. Without numba (a platform with no wheel) the plain functions run."""
    try:
        import numba
    except ImportError:  # pragma: no cover - exotic platforms without numba wheels
        return SimpleNamespace(**{name: namespace[name] for name in names})
    made = []
    for name in names:
        function = namespace[name]
        if not isinstance(function, numba.core.dispatcher.Dispatcher):
            if function not in _DISPATCHERS:
                _DISPATCHERS[function] = numba.njit(cache=True)(function)
                made.append(_DISPATCHERS[function])
            namespace[name] = _DISPATCHERS[function]
    if notice is not None and not _TOLD and made and not all(cached(d) for d in made):
        _TOLD.append(True)  # once a process: the smoother's kernels may follow the filter's
        notice("compiling the filter's kernels with numba: once after install, a few seconds (then cached)")
    return SimpleNamespace(**{name: namespace[name] for name in names})


_TOLD: list[bool] = []  # non-empty once the notice was given

#: Told (one line) when kernels are about to be compiled, not loaded from numba's cache: the
#: command line sets it to print on stderr; a library user's program hears nothing.
notice: Callable[[str], None] | None = None


def cached(dispatcher: Any) -> bool:
    """Whether numba's cache holds ``dispatcher``'s compiled code (its index file is there). It
    reads numba's cache layout (not a public API): anything unexpected counts as cached, so a
    numba that changed it says nothing rather than something wrong."""
    try:
        index_path = dispatcher._cache._cache_file._index_path
    except AttributeError:
        return True
    return Path(index_path).exists()

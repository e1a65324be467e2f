"""How a rollo process's C allocator keeps the memory its arrays free (glibc; elsewhere nothing).

rollo's numeric loops (a calibration's 882 filter runs, a replay's columns) make and free arrays of
the same few megabytes thousands of times. glibc maps each array above its threshold fresh and
returns it when freed; its threshold rises only after such an array has been freed, so whether a
process pays a round of page faults per array depends on what it happened to free first: two
processes running the same calibration grid took 0.63 s and 1.0–1.2 s. With the thresholds fixed,
arrays up to :data:`HEAP_ARRAY_BYTES` come from the heap and what is freed stays for the next one,
up to :data:`KEPT_FREE_BYTES`.
"""

from __future__ import annotations

import ctypes
import sys

from rollo.process.switch import one_process

#: Arrays up to this size are taken from the heap, not mapped one by one (B).
HEAP_ARRAY_BYTES = 16 << 20
#: Freed memory at the heap's top is kept up to this much, not handed back (B).
KEPT_FREE_BYTES = 64 << 20
# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def keep_freed_memory() -> bool:
    """Fix the allocator's thresholds for this process (and the children it forks); False where
    the C library is not glibc, and under :func:`~rollo.process.switch.one_process`. The C
    library is the one already loaded (``ctypes.util.find_library`` would run ``ldconfig``)."""
    if not sys.platform.startswith("linux") or one_process():
        return False
    try:
        libc = ctypes.CDLL(None)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    gnu = getattr(libc, "gnu_get_libc_version", None)
    if gnu is None:  # musl has a mallopt that does nothing
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, HEAP_ARRAY_BYTES)) and bool(mallopt(_M_TRIM_THRESHOLD, KEPT_FREE_BYTES))


__all__ = ["HEAP_ARRAY_BYTES", "KEPT_FREE_BYTES", "keep_freed_memory"]

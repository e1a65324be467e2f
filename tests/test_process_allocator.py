"""The allocator's thresholds (:mod:`rollo.process.allocator`): arrays freed and made again, as rollo's
numeric loops do, reuse the memory instead of mapping it fresh (a page fault per 4 KiB)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from rollo.process import keep_freed_memory

_LOOP = """
import resource, sys
import numpy as np
from rollo.process import keep_freed_memory
if sys.argv[1] == "kept":
    assert keep_freed_memory()
np.ones(1 << 16)  # one 512 KiB array made and freed first: glibc's threshold follows it
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(100):
    arrays = [np.ones(1 << 16) for _ in range(4)]  # 4 x 512 KiB made, then freed
    del arrays
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


#: glibc's threshold held at its default (128 KiB): what a process does until it has freed a large
#: array, and, after one, depending on what else sits at the heap's top (a module compiled from
#: source or read from its .pyc made it 4,352 or 47,978 faults here): the baseline made certain.
_DEFAULT_THRESHOLD = {"MALLOC_MMAP_THRESHOLD_": str(128 * 1024)}


def _page_faults(how: str) -> int:
    env = {**os.environ, **(_DEFAULT_THRESHOLD if how == "plain" else {})}
    done = subprocess.run(
        [sys.executable, "-c", _LOOP, how], capture_output=True, text=True, check=True, timeout=60, env=env
    )
    return int(done.stdout)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_arrays_made_again_reuse_the_memory_freed() -> None:
    assert keep_freed_memory() is True  # this is glibc
    plain, kept = _page_faults("plain"), _page_faults("kept")
    print(f"page faults over 400 arrays of 512 KiB: {plain} at glibc's default threshold, {kept} with rollo's")
    assert kept < 2_000  # the first round's, then none: 51,200 pages were asked for
    assert plain > 20 * kept  # the default maps (and faults) each array anew

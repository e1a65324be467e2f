"""The one switch of the process machinery: ``ROLLO_ONE_PROCESS=1`` runs everything in the
command's own process, with the C library's own allocator settings."""

from __future__ import annotations

import os

#: The environment variable that turns every process trick off (any value but "", "0").
ONE_PROCESS_ENV = "ROLLO_ONE_PROCESS"


def one_process() -> bool:
    """Everything runs here: no forked child, no worker pool, no allocator tuning."""
    return os.environ.get(ONE_PROCESS_ENV, "") not in ("", "0")


__all__ = ["ONE_PROCESS_ENV", "one_process"]

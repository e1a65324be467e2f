"""Many recordings per command: the arguments expanded into recordings, and the work per
recording run on local processes or on a Dask cluster, the results in the order of the arguments
(so ``--jobs 1``, ``--jobs N`` and ``--scheduler`` print the same).

On a cluster each worker reads the recordings itself, by the path given here: the files must be
where every worker sees them under that path (a shared folder), and rollo must be installed on
the workers (``pip install 'rollo[cluster]'``). Only the results travel back."""

from __future__ import annotations

import glob
import math
import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TypeVar

from rollo.errors import RolloError
from rollo.io.files import is_partial
from rollo.process.pool import WorkerPool, in_order

T = TypeVar("T")
R = TypeVar("R")

#: Files in a folder that are not runs: eval's series beside a run, a recording being written.
NOT_RUNS = (".eval.rrd",)


class RunsError(RolloError):
    """Arguments that name no recording."""


def default_jobs() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _is_run(path: Path) -> bool:
    return path.suffix == ".rrd" and not path.name.endswith(NOT_RUNS) and not is_partial(path)


def expand_runs(arguments: Iterable[str | Path]) -> list[Path]:
    """Recordings named by files, folders (every ``.rrd`` below them, sorted; eval's series and
    partial files left out) and globs (``runs/*.rrd``, ``**`` included), each once, in order."""
    found: list[Path] = []
    for argument in arguments:
        text = str(argument)
        path = Path(text)
        if path.is_dir():
            below = sorted(p for p in path.rglob("*.rrd") if p.is_file() and _is_run(p))
            if not below:
                raise RunsError(f"{text}: no .rrd recordings in this folder")
            found.extend(below)
        elif path.exists():
            found.append(path)
        elif glob.has_magic(text):
            matched = sorted(Path(p) for p in glob.glob(text, recursive=True) if _is_run(Path(p)))
            if not matched:
                raise RunsError(f"{text}: no .rrd recordings match")
            found.extend(matched)
        else:
            raise RunsError(f"{text}: no such file or folder")
    unique: dict[Path, None] = {}
    for path in found:
        unique.setdefault(path, None)
    return list(unique)


class SchedulerError(RolloError):
    """A Dask scheduler that cannot be used."""


def check_scheduler(address: str) -> str:
    """``tcp://HOST:PORT`` (or ``tls://``), as Dask takes it; a one-line error otherwise."""
    scheme, sep, rest = address.partition("://")
    host, _, port = rest.rpartition(":")
    if not sep or scheme not in ("tcp", "tls") or not host or not port.isdigit():
        raise SchedulerError(f"--scheduler {address!r}: expected tcp://HOST:PORT, the address of a Dask scheduler")
    if not 1 <= int(port) <= 65535:
        raise SchedulerError(f"--scheduler {address!r}: port {port} is not a port (1..65535)")
    return address


#: How long to wait for a scheduler to answer (s).
CONNECT_TIMEOUT_S = 10.0
#: How long a cluster may have no worker before the command gives up (s), by default.
DEFAULT_NO_WORKER_S = 60.0
#: How often a command waiting on a cluster looks at its workers (s).
_CLUSTER_POLL_S = 0.5


@dataclass(frozen=True, slots=True)
class Cluster:
    """A Dask cluster to work on: its scheduler's address, how long it may have no worker before
    the command gives up (s), and where to say what the command waits for."""

    address: str
    no_worker_s: float = DEFAULT_NO_WORKER_S
    tell: Callable[[str], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        check_scheduler(self.address)
        if not math.isfinite(self.no_worker_s) or self.no_worker_s <= 0:
            raise SchedulerError(f"--cluster-timeout must be a positive number of seconds, got {self.no_worker_s:g}")


class _Workerless:
    """How long the cluster has had no worker, told once when it starts waiting."""

    def __init__(self, client: Any, cluster: Cluster) -> None:
        self.client = client
        self.cluster = cluster
        self.since: float | None = None

    def check(self, done: int, total: int) -> None:
        """Raise :class:`SchedulerError` once the cluster has had no worker for too long."""
        workers = self.client.scheduler_info(n_workers=-1).get("workers", {})
        now = time.monotonic()
        if workers:
            self.since = None
            return
        if self.since is None:
            self.since = now
            if self.cluster.tell is not None:
                self.cluster.tell(
                    f"waiting for a worker: the Dask scheduler at {self.cluster.address} has none"
                    f" ({done} of {total} done; giving up after {self.cluster.no_worker_s:g} s, --cluster-timeout)"
                )
        elif now - self.since >= self.cluster.no_worker_s:
            raise SchedulerError(
                f"the Dask scheduler at {self.cluster.address} has had no worker for"
                f" {self.cluster.no_worker_s:g} s: gave up with {done} of {total} done"
            )


def _on_cluster(
    work: Callable[[T], R], items: Sequence[T], cluster: Cluster, progress: Callable[[int, int], None] | None
) -> list[R]:
    try:
        from distributed import Client
    except ImportError:
        raise SchedulerError("--scheduler needs Dask's client: pip install 'rollo[cluster]'") from None
    address = cluster.address
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)  # type: ignore[no-untyped-call]
    except (OSError, TimeoutError) as exc:
        raise SchedulerError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    with client:
        workerless = _Workerless(client, cluster)
        futures = client.map(work, list(items), pure=False)
        total = len(futures)

        def results() -> Iterator[R]:
            for done, future in enumerate(futures):
                while True:
                    try:
                        yield future.result(timeout=_CLUSTER_POLL_S)
                        break
                    except TimeoutError:
                        workerless.check(done, total)

        return in_order(results(), total, progress)


def run_many(
    work: Callable[[T], R],
    items: Sequence[T],
    jobs: int,
    progress: Callable[[int, int], None] | None = None,
    scheduler: Cluster | None = None,
    pool: WorkerPool | None = None,
) -> list[R]:
    """``work`` of every item, on ``jobs`` local processes (1: here; ``pool``: those, started
    before) or on the Dask cluster at ``scheduler``, in the items' order. ``work`` must be a
    module-level function (it is sent to the workers by name) and catch its own errors into its
    result: one bad recording must not end the others."""
    if scheduler is not None:
        return _on_cluster(work, items, scheduler, progress)
    if pool is not None:
        return pool.map(work, items, progress)
    total = len(items)
    if jobs <= 1 or total <= 1:
        return in_order((work(item) for item in items), total, progress)
    with WorkerPool(min(jobs, total)) as started:
        return started.map(work, items, progress)


__all__ = [
    "Cluster",
    "RunsError",
    "SchedulerError",
    "check_scheduler",
    "default_jobs",
    "expand_runs",
    "run_many",
]

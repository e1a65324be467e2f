"""Many recordings per command: the arguments expanded into recordings, and the work per
recording run on local processes or on a Dask cluster, the results in the order of the arguments
(so ``--jobs 1``, ``--jobs N`` and ``--scheduler`` print the same).

On a cluster each worker reads the recordings itself, by the path given here: the files must be
where every worker sees them under that path (a shared folder), and rollo must be installed on
the workers (``pip install 'rollo[cluster]'``). Only the results travel back."""

from __future__ import annotations

import glob
import math
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

from rollo.allocator import keep_freed_memory
from rollo.errors import RolloError
from rollo.files import is_partial, remove_open_partials
from rollo.forked import die_with_parent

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

        return _in_order(results(), total, progress)


def _in_order(results: Iterable[R], total: int, progress: Callable[[int, int], None] | None) -> list[R]:
    """The results as they come (in the items' order), ``progress(done, total)`` told after each."""
    gathered: list[R] = []
    for done, result in enumerate(results, start=1):
        gathered.append(result)
        if progress is not None:
            progress(done, total)
    return gathered


def gathered(futures: Sequence[Future[R]], progress: Callable[[int, int], None] | None = None) -> list[R]:
    """The results of :meth:`WorkerPool.start`'s work, in the items' order, ``progress(done,
    total)`` told after each."""
    return _in_order((future.result() for future in futures), len(futures), progress)


@contextmanager
def _interrupts_left_to_this_process() -> Iterator[None]:
    """Processes started inside ignore SIGINT (an ignored signal stays ignored across ``exec``):
    a Ctrl-C, which the terminal sends to every process of the command, is this process's to
    handle (it stops the pool), instead of each worker printing its own traceback. A SIGINT that
    comes meanwhile waits, blocked, for the handler's return."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    blocked = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    handler = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, handler)
        signal.pthread_sigmask(signal.SIG_SETMASK, blocked)


def _start_worker(initializer: Callable[[], object] | None, parent_pid: int) -> None:
    """A spawned worker's start: it dies with the command (:func:`rollo.forked.die_with_parent`:
    a SIGKILL of the command leaves no worker holding its outputs), the allocator as in the
    command (:mod:`rollo.allocator`), then the pool's own initializer."""
    die_with_parent(parent_pid)
    signal.signal(signal.SIGTERM, _stopped)
    keep_freed_memory()
    if initializer is not None:
        initializer()


def _stopped(_signum: int, _frame: object) -> None:
    """A worker stopped by its command (an interruption, an error): the outputs it was writing
    are removed, and it ends at once (its task's result is no one's)."""
    remove_open_partials()
    os._exit(128 + signal.SIGTERM)


#: How long a worker stopped at once has to remove its partial outputs before it is killed (s).
STOP_GRACE_S = 0.5


def _ready() -> None:
    """A task that makes the pool start a worker (it starts one per task while none is idle)."""


class WorkerPool:
    """``workers`` local processes (spawned), started at once, each running ``initializer`` (the
    filter's kernels: :func:`rollo.filter.batch.warm_up`) as it starts; with ``here``, this
    process is one more worker (``--jobs N``: this one and N − 1 started, so that on N cores no
    core starts a process it then waits on). Opened before a command reads its inputs, the workers
    start while it reads and are ready when the work comes, instead of each paying its start
    (about 1 s) then."""

    def __init__(self, workers: int, initializer: Callable[[], object] | None = None, *, here: bool = False) -> None:
        # spawn, not fork: the parent may hold threads (Rerun's) that a forked child must not inherit
        context = multiprocessing.get_context("spawn")
        self.here = here
        self._executor = ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=partial(_start_worker, initializer, os.getpid())
        )
        with _interrupts_left_to_this_process():
            for _ in range(workers):
                self._executor.submit(_ready)  # each submit starts a worker, here and now

    def map(
        self, work: Callable[[T], R], items: Sequence[T], progress: Callable[[int, int], None] | None = None
    ) -> list[R]:
        """``work`` of every item, in the items' order: on the workers, and the last item here
        while they work when this process is a worker too."""
        local = self.here and len(items) > 1
        futures = [self._executor.submit(work, item) for item in (items[:-1] if local else items)]
        last = [work(items[-1])] if local else []
        results = _in_order((future.result() for future in futures), len(items), progress)
        if local and progress is not None:
            progress(len(items), len(items))
        return results + last

    def start(self, work: Callable[[T], R], items: Sequence[T]) -> list[Future[R]]:
        """``work`` of every item on the workers, started; :func:`gathered` takes the results."""
        return [self._executor.submit(work, item) for item in items]

    def close(self, *, now: bool = False) -> None:
        """Stop the workers: after their running tasks, or ``now`` (an interruption, an error:
        the command must end within a second, and leave no worker behind)."""
        # the executor has no public way to stop a running task (Python 3.14 adds one)
        running = list((getattr(self._executor, "_processes", None) or {}).values()) if now else []
        for process in running:
            process.terminate()  # SIGTERM: it removes what it was writing and ends (_stopped)
        deadline = time.monotonic() + STOP_GRACE_S
        for process in running:
            process.join(timeout=max(0.0, deadline - time.monotonic()))
            if process.exitcode is None:
                process.kill()
        self._executor.shutdown(wait=not now, cancel_futures=True)
        for process in running:
            process.join(timeout=1.0)  # reaped: none is left behind

    def __enter__(self) -> WorkerPool:
        return self

    def __exit__(self, error: type[BaseException] | None, *_: object) -> None:
        self.close(now=error is not None)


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
        return _in_order((work(item) for item in items), total, progress)
    with WorkerPool(min(jobs, total)) as started:
        return started.map(work, items, progress)


__all__ = [
    "Cluster",
    "RunsError",
    "SchedulerError",
    "WorkerPool",
    "check_scheduler",
    "default_jobs",
    "expand_runs",
    "gathered",
    "run_many",
]

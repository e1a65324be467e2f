"""The process machinery (:mod:`rollo.process`): forked children and workers (a replay's filter
runs in one, numba loaded there), what they write and raise, and the one switch that runs it all
in one process (issue 24, item 4)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np
import pytest

from benchmarks.filter_speed import CONFIG, inputs
from rollo.errors import RecordingError
from rollo.filter.batch import warm_up
from rollo.filter.smoother import offline_run
from rollo.process import (
    ONE_PROCESS_ENV,
    Child,
    ChildTraceback,
    EndedError,
    Worker,
    keep_freed_memory,
    without_unused_packages,
)
from rollo.process import child as forked
from rollo.process.pool import WorkerPool
from rollo.run.replay import ReplayError


def _ended(pid: int, within_s: float) -> bool:
    """Whether process ``pid`` is gone (or a zombie nobody reaps) within ``within_s``."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except FileNotFoundError:
            return True
        if state == "Z":
            return True
        time.sleep(0.02)
    return False


def _open_fds() -> int:
    return len(os.listdir("/proc/self/fd"))


def _refuse() -> None:
    raise ReplayError("hour.rrd: no measurements to filter")


class _OddError(RecordingError):  # its own __init__: it does not come back from a pickle as itself
    def __init__(self, what: str, where: int) -> None:
        super().__init__(f"{what} at byte {where}")


def _odd() -> None:
    raise _OddError("a bad chunk", 12)


def _divide() -> float:
    return 1 / 0


@pytest.mark.wallclock
def test_a_worker_prepares_at_once_and_runs_its_call_later_elsewhere(tmp_path: Path) -> None:
    fds = _open_fds()
    marker = tmp_path / "prepared"
    with Worker(lambda: marker.write_text(str(os.getpid()))) as worker:
        deadline = time.monotonic() + 10.0
        while not marker.exists() and time.monotonic() < deadline:  # prepared before any call
            time.sleep(0.01)
        assert marker.exists()
        pid = worker.run(os.getpid)
    assert pid == int(marker.read_text()) and pid != os.getpid()
    assert _ended(pid, 5.0)
    assert _open_fds() == fds


def test_a_child_that_answered_is_reaped_later_not_waited_for() -> None:
    child = Child(os.getpid)
    pid = child.answer(10.0)
    assert pid != os.getpid() and child.pid is None
    # not waited for: reaped by the next fork or at exit (here, at once)
    assert pid in forked._answered or not Path(f"/proc/{pid}").exists()
    forked._reap_answered(wait=True)
    assert pid not in forked._answered and not Path(f"/proc/{pid}").exists()
    child.stop()  # a no-op now


def _sleep_then_pid(seconds: float) -> tuple[float, int]:
    time.sleep(seconds)
    return time.monotonic(), os.getpid()


def _pid_once_there(path: Path) -> int:
    deadline = time.monotonic() + 60.0
    while not path.exists():
        if time.monotonic() > deadline:
            raise TimeoutError(f"{path} never came")
        time.sleep(0.005)
    return os.getpid()


@pytest.mark.wallclock
def test_a_worker_works_while_its_caller_does_and_leaving_it_stops_it(tmp_path: Path) -> None:
    flag = tmp_path / "flag"
    with Worker(lambda: None) as worker:
        worker.start(_pid_once_there, flag)
        flag.write_text("")  # made here after the start, while the worker waits for it
        assert worker.result() != os.getpid()
    with Worker(lambda: None) as worker:
        worker.start(_sleep_then_pid, 30.0)
        assert worker._child is not None
        sleeping = worker._child.pid
        assert sleeping is not None
    assert _ended(sleeping, 2.0)  # closed at once, not after its 30 s


def test_the_filter_run_in_its_worker_is_the_one_run_here() -> None:
    odometry, meas = inputs(2000, seed=3)
    with Worker(warm_up) as worker:
        there = worker.run(offline_run, odometry, meas, CONFIG, None, True)
    here = offline_run(odometry, meas, CONFIG, None, True)
    for name in ("t_s", "x", "P", "z", "innovation", "nis", "accepted", "status"):
        assert np.array_equal(getattr(there[0], name), getattr(here[0], name)), name
    assert there[1] == here[1]
    assert there[2] is not None and here[2] is not None
    assert np.array_equal(there[2].pose, here[2].pose) and np.array_equal(there[2].covariances, here[2].covariances)
    assert len(here[0]) == 501


def test_a_workers_errors_come_back_as_raised() -> None:
    with Worker(lambda: None) as worker, pytest.raises(ReplayError, match=r"^hour.rrd: no measurements to filter$"):
        worker.run(_refuse)
    with Worker(lambda: None) as worker, pytest.raises(ZeroDivisionError):
        worker.run(_divide)
    # one that cannot be rebuilt from a pickle comes back as the nearest class that can (as
    # itself where tblib's pickling is on: dask turns it on for the error classes it carries)
    with Worker(lambda: None) as worker, pytest.raises(RecordingError, match=r"^a bad chunk at byte 12$"):
        worker.run(_odd)


def test_a_worker_that_dies_is_an_error_that_names_the_signal() -> None:
    with Worker(lambda: None) as worker, pytest.raises(EndedError, match="ended by SIGABRT"):
        worker.run(os.abort)
    with Worker(os.abort) as worker, pytest.raises(EndedError, match="ended by SIGABRT"):
        worker.run(os.getpid)  # died preparing: its job finds no reader


@pytest.mark.wallclock
def test_closing_a_worker_that_was_not_used_kills_it_at_once() -> None:
    fds = _open_fds()
    start = time.monotonic()
    worker = Worker(lambda: time.sleep(30))
    assert worker._child is not None
    pid = worker._child.pid
    assert pid is not None
    worker.close()
    worker.close()  # twice is fine
    assert time.monotonic() - start < 5.0
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # killed and reaped
    assert _open_fds() == fds


@pytest.mark.wallclock
def test_a_worker_whose_parent_dies_ends_after_its_preparation() -> None:
    code = (
        "import os, sys, time\n"
        "from rollo.process import Worker\n"
        "worker = Worker(lambda: time.sleep(0.3))\n"
        "print(worker._child.pid, flush=True)\n"
        "os._exit(0)\n"  # no close: as if the parent were killed
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert _ended(int(done.stdout), 10.0)


def test_the_filters_worker_holds_numba_and_the_command_rerun() -> None:
    """Forked before the command imports Rerun, the filter's worker loads numba (warm_up) and
    never Rerun; the command never loads numba (a replay: 110 MB less at its peak)."""
    code = (
        "import sys\n"
        "from rollo.filter.batch import warm_up\nfrom rollo.process import Worker\n"
        "def loaded():\n"
        "    return sorted(m for m in ('numba', 'rerun') if m in sys.modules)\n"
        "worker = Worker(warm_up)\n"
        "import rollo.run.recording\n"
        "print(worker.run(loaded), loaded())\n"
        "worker.close()\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "['numba'] ['rerun']\n"


@pytest.mark.wallclock
def test_ctrl_c_in_a_replay_ends_its_worker(tmp_path: Path) -> None:
    """SIGINT to the command's group (a terminal's Ctrl-C) while the worker prepares: the
    command ends on one line, the worker with it."""
    code = (
        "import os, signal, sys, time\n"
        "from rollo.robot.safety import install_process_handlers\n"
        "from rollo.process import Worker\n"
        "install_process_handlers()\n"
        "worker = Worker(lambda: time.sleep(30))\n"
        "print(worker._child.pid, flush=True)\n"
        "try:\n"
        "    worker.run(os.getpid)\n"
        "finally:\n"
        "    worker.close()\n"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        assert process.stdout is not None
        pid = int(process.stdout.readline())
        os.killpg(process.pid, signal.SIGINT)
        process.wait(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode != 0
    assert _ended(pid, 5.0)


def _deep_in_the_child() -> None:
    raise ValueError("a bad value")


def _writes_and_answers() -> int:
    os.write(2, b"a warning of the child's\n")
    return 7


def _writes_and_aborts() -> None:
    os.write(2, b"a native panic message\n")
    os.abort()


def test_a_child_s_error_carries_its_own_traceback_and_its_stderr_reaches_ours(
    capfd: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    child: Child[None] = Child(_deep_in_the_child)
    with pytest.raises(ValueError, match="a bad value") as raised:
        child.answer()
    assert isinstance(raised.value.__cause__, ChildTraceback)
    shown = "".join(traceback.format_exception(raised.value))  # what ROLLO_DEBUG=1 prints
    assert "_deep_in_the_child" in shown and 'raise ValueError("a bad value")' in shown
    assert Child(_writes_and_answers).answer() == 7
    assert capfd.readouterr().err == "a warning of the child's\n"
    # a child that died unanswered (a native abort): one line of rollo's, its own words only on debug
    with pytest.raises(EndedError, match="SIGABRT"):
        Child(_writes_and_aborts).answer()
    assert capfd.readouterr().err == ""
    monkeypatch.setenv("ROLLO_DEBUG", "1")
    with pytest.raises(EndedError, match="SIGABRT"):
        Child(_writes_and_aborts).answer()
    assert capfd.readouterr().err == "a native panic message\n"


def _pid(item: int) -> tuple[int, int]:
    return item, os.getpid()


def test_one_switch_runs_everything_in_this_process(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ONE_PROCESS_ENV, "1")
    here = os.getpid()
    assert Child(os.getpid).answer() == here
    with Worker(lambda: None) as worker:
        assert worker.run(os.getpid) == here
    with WorkerPool(2, with_this_process=True) as pool:
        assert pool.map(_pid, [1, 2, 3]) == [(1, here), (2, here), (3, here)]
        assert [future.result() for future in pool.start(_pid, [4])] == [(4, here)]
    assert keep_freed_memory() is False
    with pytest.raises(ValueError, match="a bad value"):
        Child(_deep_in_the_child).answer()
    monkeypatch.setenv(ONE_PROCESS_ENV, "0")
    assert Child(os.getpid).answer() != here


_AUDITED = """
import sys
seen = []
def audit(event, args):
    if event in ("os.fork", "os.posix_spawn", "subprocess.Popen", "os.exec", "os.system"):
        seen.append((event, "rerun" in sys.modules, "numba" in sys.modules))
sys.addaudithook(audit)
from rollo.cli.main import main
sys.argv = ["rollo", *sys.argv[1:]]
try:
    main()
finally:
    print("SEEN", seen, file=sys.stderr)
"""


def _audited(tmp_path: Path, *args: str) -> list[tuple[str, bool, bool]]:
    done = subprocess.run(
        [sys.executable, "-c", _AUDITED, *args], capture_output=True, text=True, timeout=120, cwd=tmp_path, check=False
    )
    assert done.returncode == 0, done.stderr
    seen: list[tuple[str, bool, bool]] = eval(done.stderr.rsplit("SEEN ", 1)[1])
    return seen


@pytest.mark.slow
def test_nothing_is_started_at_start_up_and_the_filter_forks_before_rerun_loads(tmp_path: Path) -> None:
    assert _audited(tmp_path, "--help") == []  # no ldconfig (ctypes.util.find_library), no child
    assert _audited(tmp_path, "replay", "--help") == []
    from benchmarks.filter_speed import write_hour

    write_hour(tmp_path / "run.rrd", *inputs(400))
    forks = _audited(tmp_path, "replay", "run.rrd", "--format", "rrd", "-o", "out.rrd")
    # the filter's worker first, before Rerun or numba are imported here; then the two readers
    assert forks == [("os.fork", False, False), ("os.fork", True, False), ("os.fork", True, False)]


_IMPORTED = """
import sys
from rollo.cli.main import main
sys.argv = ["rollo", *sys.argv[1:]]
try:
    main()
finally:
    print("HELD", *(name in sys.modules for name in ("pandas", "scipy", "numba.np.arraymath")), file=sys.stderr)
"""


def _held(tmp_path: Path, *args: str, one_process: str = "0") -> str:
    """Which of pandas, scipy and numba's module that looks for scipy's BLAS the command imported."""
    done = subprocess.run(
        [sys.executable, "-c", _IMPORTED, *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        check=False,
        env={**os.environ, ONE_PROCESS_ENV: one_process},
    )
    assert done.returncode == 0, done.stderr
    return done.stderr.rsplit("HELD ", 1)[1].strip()


@pytest.mark.slow
def test_a_command_runs_without_pandas_and_scipy_as_rollos_install_has_it(tmp_path: Path) -> None:
    """pyarrow (Rerun's logging of a string) and numba (its BLAS check) import them where they
    are installed; a command's imports of them fail, as where they are not."""
    pytest.importorskip("pandas", reason="the test extra installs pandas (evo's)")
    pytest.importorskip("scipy", reason="the test extra installs scipy (FilterPy's)")
    assert _held(tmp_path, "square", "--order", "1", "-o", "run.rrd").startswith("False False")
    assert _held(tmp_path, "eval", "run.rrd", "--no-series") == "False False True"  # numba's kernels here
    # the switch turns it off, as it turns off every trick
    assert _held(tmp_path, "eval", "run.rrd", "--no-series", one_process="1") == "True True True"


def test_the_packages_imported_already_or_the_switch_leave_imports_as_they_are(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(sys, "meta_path", list(sys.meta_path))  # whatever it adds goes with the test
    monkeypatch.setenv(ONE_PROCESS_ENV, "1")
    assert without_unused_packages() is False
    monkeypatch.setenv(ONE_PROCESS_ENV, "0")
    monkeypatch.setitem(sys.modules, "pandas", sys.modules.get("pandas", object()))
    assert without_unused_packages() is False  # imported already: someone uses it
    monkeypatch.delitem(sys.modules, "pandas")
    monkeypatch.delitem(sys.modules, "scipy", raising=False)
    assert without_unused_packages() is True and without_unused_packages() is True
    finders = [f for f in sys.meta_path if type(f).__name__ == "_NotInstalled"]
    assert len(finders) == 1  # once, however often it is asked
    for name in ("pandas", "pandas.core.api", "scipy.linalg"):
        with pytest.raises(ModuleNotFoundError, match="a rollo command runs without it"):
            finders[0].find_spec(name, None)
    assert finders[0].find_spec("pandasx", None) is None and finders[0].find_spec("numpy", None) is None


def _unused_imported(_item: int) -> tuple[bool, bool]:
    import numba  # noqa: F401  # looks for scipy's BLAS where it has not been imported yet

    return "pandas" in sys.modules, "scipy" in sys.modules


def test_a_pool_worker_runs_without_them_too() -> None:
    with WorkerPool(1) as pool:
        assert pool.map(_unused_imported, [1]) == [(False, False)]

"""Unit-level proofs of issue 11: the pieces that keep a run from losing data or stalling."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb
import rerun_bindings

from rollo.errors import Interrupted, RecordingError
from rollo.filter.live import LiveLocalizer
from rollo.filter.types import FilterConfig
from rollo.io.tally import RejectTally
from rollo.mocap.client import RESYNC_FRAMES, ClockJump, ClockMap
from rollo.mocap.natnet import Frame, RigidBody
from rollo.record.reader import contained, started_both
from rollo.record.rrd_file import MESSAGE_HEADER_BYTES, STREAM_HEADER_BYTES, whole_length
from rollo.record.sink import RecordingSink
from rollo.run.replay import ReplayError
from rollo.run.target import EstimateWatch

CLOCK_HZ = 10_000_000
BODY = RigidBody(1, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), 0.0, True)


def frame(number: int, transmit_s: float) -> Frame:
    ticks = round(transmit_s * CLOCK_HZ)
    return Frame(number, (BODY,), transmit_s, ticks, ticks, ticks, 0)


def test_one_forged_frame_is_rejected_and_the_map_holds() -> None:
    clock = ClockMap()
    host0 = 1000.0
    for k in range(5):  # mocap clock = host − 1000 s, 1 ms on the wire
        stamp = clock.host_time_s(frame(k, k / 120), CLOCK_HZ, host0 + k / 120 + 0.001)
        assert stamp == pytest.approx(host0 + k / 120 + 0.001, abs=1e-6)
    with pytest.raises(ClockJump, match="jumped"):  # transmit ticks 1e10: 1000 s in the future
        clock.host_time_s(Frame(99, (BODY,), 0.0, 10**10, 10**10, 10**10, 0), CLOCK_HZ, host0 + 0.05)
    later = clock.host_time_s(frame(6, 6 / 120), CLOCK_HZ, host0 + 6 / 120 + 0.001)
    assert later == pytest.approx(host0 + 6 / 120 + 0.001, abs=1e-6)  # not 1000 s in the past


def test_a_real_clock_jump_resyncs_after_agreeing_frames() -> None:
    clock = ClockMap()
    clock.host_time_s(frame(0, 50.0), CLOCK_HZ, 1050.001)
    # Motive restarted: its clock is back at zero; the stamps jump 50 s against the host clock
    for k in range(RESYNC_FRAMES - 1):
        with pytest.raises(ClockJump):
            clock.host_time_s(frame(k, k / 120), CLOCK_HZ, 1060.0 + k / 120 + 0.001)
    k = RESYNC_FRAMES - 1
    assert clock.host_time_s(frame(k, k / 120), CLOCK_HZ, 1060.0 + k / 120 + 0.001) == pytest.approx(
        1060.0 + k / 120 + 0.001, abs=1e-6
    )
    assert clock.resyncs == 1


def test_a_mid_exposure_stamp_far_off_its_transmit_stamp_is_rejected() -> None:
    # issue 23, item 2: the pose is stamped at mid-exposure; a frame whose transmit stamp is right
    # can carry any other, and a mid-exposure 1e6 s ahead hung localize's preprocessor
    clock = ClockMap()
    host0 = 1000.0
    for k in range(5):
        clock.host_time_s(frame(k, k / 120), CLOCK_HZ, host0 + k / 120 + 0.001)
    transmit = round(5 / 120 * CLOCK_HZ)
    for mid in (transmit + 10**6 * CLOCK_HZ, transmit - 10**6 * CLOCK_HZ, transmit + 1):
        forged = Frame(5, (BODY,), 5 / 120, mid, transmit, transmit, 0)
        with pytest.raises(ClockJump, match="disagree"):
            clock.host_time_s(forged, CLOCK_HZ, host0 + 5 / 120 + 0.001)
    # camera data received outside mid-exposure..transmit, a timestamp that is not a time
    with pytest.raises(ClockJump, match="disagree"):
        clock.host_time_s(Frame(6, (BODY,), 0.05, transmit, transmit + 5, transmit, 0), CLOCK_HZ, host0 + 0.05)
    with pytest.raises(ClockJump, match="not a time"):
        clock.host_time_s(Frame(6, (BODY,), float("nan"), transmit, transmit, transmit, 0), CLOCK_HZ, host0)


def test_agreeing_forged_frames_resync_only_within_the_host_clock() -> None:
    # ten agreeing frames re-sync the map (a restarted Motive), but no re-sync can put a stamp
    # off the frame's arrival: a mid-exposure a day before its transmit is refused every time
    clock = ClockMap()
    clock.host_time_s(frame(0, 50.0), CLOCK_HZ, 1050.001)
    day = 86_400 * CLOCK_HZ
    for k in range(2 * RESYNC_FRAMES):
        transmit = round((9e5 + k / 120) * CLOCK_HZ)
        with pytest.raises(ClockJump):
            clock.host_time_s(Frame(k, (BODY,), 0.0, transmit - day, transmit, transmit, 0), CLOCK_HZ, 1060.0 + k / 120)
    assert clock.resyncs == 0
    for k in range(RESYNC_FRAMES):  # frames that agree with each other in every stamp: re-synced
        try:
            stamp = clock.host_time_s(frame(k, 9e5 + k / 120), CLOCK_HZ, 1061.0 + k / 120 + 0.001)
        except ClockJump:
            continue
        assert 1061.0 + k / 120 - 1.5 <= stamp <= 1061.0 + k / 120 + 0.001
    assert clock.resyncs == 1


def test_a_sample_far_ahead_costs_the_preprocessor_no_loop_over_the_ticks_between(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from rollo.filter.live import LivePreprocessor

    pre = LivePreprocessor(25.0)
    calls: list[int] = []
    real = LivePreprocessor._tick_s

    def counted(self: LivePreprocessor, k: int) -> float:
        calls.append(k)
        return real(self, k)

    monkeypatch.setattr(LivePreprocessor, "_tick_s", counted)
    pose = np.array([0.0, 0.0, 0.0])
    assert [t for t, _ in pre.add(100.0, pose)] == [100.0]  # on its tick
    assert pre.add(100.01, pose) == []
    calls.clear()
    far = 100.0 + 1e5 + 0.013  # 2.5 million ticks later, between two
    due = pre.add(far, pose)
    assert [t for t, _ in due] == [100.01]  # the latest sample before the ticks that passed, once
    assert len(calls) < 10, len(calls)
    calls.clear()
    assert pre._tick_s(pre._tick - 1) < far - 1e-6 <= pre._tick_s(pre._tick)  # the next tick after it
    assert pre.add(99.0, pose) == []  # out of order: dropped


def test_dead_reckoning_never_goes_back_in_time() -> None:
    # the NatNet thread shows a held pose at "now"; the main thread then adds odometry stamped
    # before that now: the next poses must still come after what was shown
    localizer = LiveLocalizer(FilterConfig())
    for k in range(5):
        localizer.odometry_sample(100 + k * 0.1, 9.5, 9.5)
    localizer.mocap_samples(np.array([100.0, 100.04, 100.08]), np.zeros((3, 3)), np.ones(3, dtype=bool))
    first = localizer.dead_reckoning(100.65)
    assert first is not None and first.t_s[-1] == pytest.approx(100.65)
    localizer.odometry_sample(100.5, 9.5, 9.5)  # stamped before the pose shown at 100.65
    second = localizer.dead_reckoning(100.7)
    assert second is not None
    assert second.t_s.tolist() == [pytest.approx(100.7)]


def test_whole_length_cuts_a_file_at_its_last_whole_message(tmp_path: Path) -> None:
    header = b"RRF2" + bytes(8)

    def message(payload: bytes) -> bytes:
        return (1).to_bytes(8, "little") + len(payload).to_bytes(8, "little") + payload

    def whole(data: bytes) -> int:
        path = tmp_path / "x.rrd"
        path.write_bytes(data + b"after the end")  # only the first len(data) bytes are asked about
        fd = os.open(path, os.O_RDONLY)
        try:
            return whole_length(fd, len(data))
        finally:
            os.close(fd)

    stream = header + message(b"abc") + message(b"defgh")
    assert whole(stream) == len(stream)
    assert whole(stream[:-2]) == STREAM_HEADER_BYTES + MESSAGE_HEADER_BYTES + 3
    assert whole(stream[: STREAM_HEADER_BYTES + 10]) == STREAM_HEADER_BYTES  # a message header cut
    assert whole(header[:5]) == 0
    assert whole(b"not an rrd stream") == 17  # unknown format: not cut


def test_a_reader_that_aborts_is_an_error_not_the_end(tmp_path: Path) -> None:
    path = tmp_path / "x.rrd"
    path.write_bytes(b"RRF2")
    fds = len(os.listdir("/proc/self/fd"))
    with pytest.raises(RecordingError, match=r"x.rrd: the file is corrupt .*SIGABRT"):
        contained(lambda _: os.abort(), path)
    assert contained(lambda p: p.read_bytes(), path) == b"RRF2"
    with pytest.raises(RecordingError, match="no such file"):
        contained(lambda p: p.read_bytes(), tmp_path / "missing.rrd")
    assert len(os.listdir("/proc/self/fd")) == fds  # each read's pipe closed


def _write_whole(path: Path, text: str) -> None:
    """``text`` into ``path`` at once (a rename): a reader that sees the file sees all of it."""
    path.with_suffix(".part").write_text(text)
    path.with_suffix(".part").rename(path)


@pytest.mark.wallclock
def test_a_reader_answers_streamed_and_its_parent_works_meanwhile(tmp_path: Path) -> None:
    """The reading child's answer streams back whole (32 MB, more than a pipe holds); the parent
    works while its children read; rollo's own errors come back as they were raised; an error
    of the parent's while they read leaves no child behind."""
    path = tmp_path / "x.rrd"
    path.write_bytes(b"RRF2")
    parent = os.getpid()
    calls: list[int] = []
    big = np.arange(4_000_000, dtype=np.float64)

    def child_read(_: Path) -> tuple[int, np.ndarray]:
        return os.getpid(), big

    with started_both(child_read, child_read, path) as answers:
        calls.append(os.getpid())  # here, while the children read
        (pid, answer), (other_pid, _) = answers()
    assert parent not in (pid, other_pid) and pid != other_pid and calls == [parent]
    assert np.array_equal(answer, big)

    def refuse(_: Path) -> None:
        raise ReplayError("x.rrd: the recording has no plots/wheel_speed_rad_s/left_right to filter")

    no_speeds = r"^x.rrd: the recording has no plots/wheel_speed_rad_s/left_right to filter$"
    with pytest.raises(ReplayError, match=no_speeds):
        contained(refuse, path)

    class OddError(RecordingError):  # its own __init__: it does not come back from a pickle as itself
        def __init__(self, what: str, where: int) -> None:
            super().__init__(f"{what} at byte {where}")

    def odd(_: Path) -> None:
        raise OddError("a bad chunk", 12)

    with pytest.raises(RecordingError, match=r"^a bad chunk at byte 12$"):
        contained(odd, path)

    pid_file = tmp_path / "child.pid"

    def sleep(_: Path) -> None:
        _write_whole(pid_file, str(os.getpid()))
        time.sleep(30)

    start = time.monotonic()
    with pytest.raises(RuntimeError, match="failed here"), started_both(sleep, sleep, path):
        deadline = time.monotonic() + 10.0
        while not pid_file.exists() and time.monotonic() < deadline:
            time.sleep(0.01)
        raise RuntimeError("failed here")  # while the children read
    assert time.monotonic() - start < 10.0
    with pytest.raises(ProcessLookupError):
        os.kill(int(pid_file.read_text()), 0)  # the sleeping child was killed and reaped


@pytest.mark.wallclock
def test_a_reader_that_hangs_is_stopped_at_its_deadline(tmp_path: Path) -> None:
    path = tmp_path / "x.rrd"
    path.write_bytes(b"RRF2")
    pid_file = tmp_path / "child.pid"

    def hang(_: Path) -> None:
        _write_whole(pid_file, str(os.getpid()))
        time.sleep(30)

    start = time.monotonic()
    with pytest.raises(RecordingError, match=r"^cannot read .*x.rrd: no answer from the reader within 0.5 s$"):
        contained(hang, path, timeout_s=0.5)
    assert time.monotonic() - start < 5.0
    with pytest.raises(ProcessLookupError):
        os.kill(int(pid_file.read_text()), 0)  # killed and reaped


def test_rejections_are_told_once_a_second() -> None:
    tally = RejectTally()
    lines = [tally.add(t / 1000, f"bad {t}") for t in range(2500)]  # 2.5 s of 1000/s
    told = [line for line in lines if line is not None]
    assert told[0] == "bad 0"
    assert told[1].startswith("999 more rejected in 1.0 s (last: bad 999); bad 1000")
    assert len(told) == 3
    assert tally.flush(2.6) == "499 more rejected in 0.6 s (last: bad 2499)"
    assert tally.total == 2500


class _Events:
    def __init__(self) -> None:
        self.rows: list[tuple[float, str, str | None]] = []

    def event(self, t_s: float, text: str, level: str | None = "INFO") -> None:
        self.rows.append((t_s, text, level))


def test_a_stopped_estimate_is_an_event_and_so_is_its_return() -> None:
    events = _Events()
    told: list[str] = []
    watch = EstimateWatch(events, told.append)  # type: ignore[arg-type]
    watch.rows(10.0, 3)
    watch.check(10.9)
    assert told == []
    watch.check(11.2)  # no estimate for 1.2 s
    watch.check(12.0)  # told once
    watch.rows(12.5, 1)
    assert told == ["filter: no estimate for 1.2 s (mocap stamps or odometry not usable)", "filter: estimate back"]
    assert [(t, level) for t, _, level in events.rows] == [(11.2, "WARN"), (12.5, "WARN")]


def test_packets_count_as_the_servers_only_from_its_host() -> None:
    from rollo.mocap.client import _same_host

    assert _same_host("127.0.0.1", "127.0.0.1")
    assert _same_host("::ffff:127.0.0.1", "127.0.0.1")  # a dual-stack socket's view of the same host
    assert _same_host("fe80::1%lo", "fe80::1")
    assert not _same_host("127.0.0.2", "127.0.0.1")
    assert not _same_host("::1", "127.0.0.1")


def test_a_signal_is_not_swallowed_where_rerun_turns_errors_into_warnings() -> None:
    # Rerun catches Exceptions while it builds a log call (outside strict mode) and warns: a
    # SIGTERM raised there must still end the run
    from rerun.error_utils import catch_and_log_exceptions

    from rollo.errors import Interrupted

    rr.set_strict_mode(False)
    with pytest.raises(Interrupted), catch_and_log_exceptions("building a log call"):
        raise Interrupted("SIGTERM")


LATCH_SCRIPT = """
import os, signal, weakref
from rollo.errors import Interrupted
from rollo.robot.safety import SignalGuard, install_process_handlers

install_process_handlers()
class Thing: pass
thing = Thing()
# the handler runs inside the weakref callback, where Python drops the exception ("ignored")
ref = weakref.ref(thing, lambda _ref: os.kill(os.getpid(), signal.SIGTERM))
del thing
print("went on")
guard = SignalGuard()
with guard:
    try:
        for tick in range(3):
            with guard.critical():
                print("tick", tick)
    except Interrupted as exc:
        print("stopped:", exc)
"""


def test_a_signal_swallowed_where_python_drops_exceptions_ends_the_run_at_the_next_tick() -> None:
    # seen in CI: SIGTERM landed in the import system's weakref callback, and a square ran 8 s on
    done = subprocess.run([sys.executable, "-c", LATCH_SCRIPT], capture_output=True, text=True, timeout=60, check=False)
    assert done.stdout.splitlines() == ["went on", "tick 0", "stopped: interrupted by SIGTERM"]
    assert done.stderr == ""  # not "Exception ignored in … Traceback"
    assert done.returncode == 0


def _interrupt_after(real: Callable[..., object]) -> Callable[..., object]:
    """``real``, then SIGTERM's exception: a signal that lands as ``real`` returns."""

    def call(*args: object, **kwargs: object) -> object:
        real(*args, **kwargs)
        raise Interrupted("SIGTERM")

    return call


def _opening_interrupted(path: Path) -> float:
    """Open a recording of ``path`` that a signal interrupts; how long the opening took (s)."""
    started = time.monotonic()
    with pytest.raises(Interrupted):
        RecordingSink(path, "rollo_square", rrb.Blueprint(rrb.Spatial3DView(origin="/world")))
    return time.monotonic() - started


def test_a_signal_inside_the_blueprint_save_ends_the_opening_at_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the blueprint's stream has opened the pipe and lives on in the traceback: the opening waited
    # 10 s for the pipe's end (the CI failure of test_during_start_up[0.9])
    (tmp_path / "x.rrd").write_bytes(b"an older run")
    monkeypatch.setattr(rerun_bindings, "save_blueprint", _interrupt_after(rerun_bindings.save_blueprint))
    assert _opening_interrupted(tmp_path / "x.rrd") < 0.5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.rrd"]
    assert (tmp_path / "x.rrd").read_bytes() == b"an older run"


def test_a_signal_after_the_sinks_opened_leaves_no_partial_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # the stream is open on the pipe when the first log call is interrupted: the partial recording
    # and its blueprint were left beside the target, the stream was never closed
    (tmp_path / "x.rrd").write_bytes(b"an older run")
    monkeypatch.setattr(rr.RecordingStream, "set_sinks", _interrupt_after(rr.RecordingStream.set_sinks))
    assert _opening_interrupted(tmp_path / "x.rrd") < 0.5
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.rrd"]
    assert (tmp_path / "x.rrd").read_bytes() == b"an older run"


NATNET_PACKETS = (
    Path(__file__).resolve().parents[1].parent / "shared" / "datasets" / "NatNet_real_packets_python_natnet"
)


@pytest.mark.skipif(not (NATNET_PACKETS / "mocapframe_packet_v3.bin").exists(), reason="the dataset is not there")
def test_no_corruption_of_a_real_frame_maps_a_stamp_off_its_arrival() -> None:
    # issue 23, item 2: 4 % of random 1-6-byte corruptions of a real frame passed the old check
    # with a stamp over an hour off
    from rollo.mocap.natnet import NatNetError, ServerInfo, decode_packet

    frame_bytes = (NATNET_PACKETS / "mocapframe_packet_v3.bin").read_bytes()
    info = decode_packet((NATNET_PACKETS / "serverinfo_packet_v3.bin").read_bytes()).body
    assert isinstance(info, ServerInfo)
    real = decode_packet(frame_bytes, (3, 0)).body
    assert isinstance(real, Frame)
    rng = np.random.default_rng(2)
    passed = 0
    for _ in range(3000):
        data = bytearray(frame_bytes)
        for _ in range(int(rng.integers(1, 7))):
            data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
        try:
            corrupt = decode_packet(bytes(data), (3, 0)).body
        except NatNetError:
            continue
        if not isinstance(corrupt, Frame):
            continue
        clock = ClockMap()
        arrival = 5000.0
        clock.host_time_s(real, info.clock_frequency_hz, arrival)
        try:
            stamp = clock.host_time_s(corrupt, info.clock_frequency_hz, arrival + 0.001)
        except ClockJump:
            continue
        passed += 1
        assert arrival + 0.001 - 1.5 <= stamp <= arrival + 0.001, stamp
    print(f"{passed} corrupt frames of 3000 passed, each stamped within 1.5 s of its arrival")

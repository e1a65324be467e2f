"""The robot end of a run: every part is closed, in order, even when one fails."""

from __future__ import annotations

from pathlib import Path

import pytest

from rollo.io.clock import VirtualClock
from rollo.record import paths
from rollo.run.recording import ViewerOptions, open_recorder
from rollo.run.target import Target
from rollo.sim.robot import SimConfig


class BrokenHarnessError(RuntimeError):
    pass


def test_a_part_that_fails_to_close_does_not_keep_the_others_open(tmp_path: Path) -> None:
    clock = VirtualClock(start_s=100.0)
    recorder = open_recorder(tmp_path / "t.rrd", paths.APP_SQUARE, ViewerOptions(), 0.0)
    target = Target(None, SimConfig(), clock, recorder)
    assert target.description.startswith("simulator (virtual clock, 127.0.0.1:")
    assert target.localizer is not None and target.natnet_server is None  # a virtual clock: no NatNet
    link_socket = target.link._socket
    server = target.server
    assert server is not None
    calls: list[str] = []

    class FailingHarness:
        def settle(self, t_s: float) -> None:
            calls.append(f"settle {t_s:g}")
            raise BrokenHarnessError("harness")

    target.harness = FailingHarness()  # type: ignore[assignment]
    with pytest.raises(BrokenHarnessError):
        target.close(clock, recorder)
    assert calls == ["settle 100.5"]  # the robot is let come to rest, SETTLE_S after the end
    assert link_socket.fileno() == -1 and server._socket.fileno() == -1  # both closed all the same
    with pytest.raises(RuntimeError, match="the target is closed"):
        _ = target.link
    target.close(clock, recorder)  # twice: nothing left to close
    recorder.close()


@pytest.mark.parametrize("wall_clock", [True, False])
def test_a_run_on_the_wall_clock_writes_no_footer(tmp_path: Path, wall_clock: bool) -> None:
    # issue 23, item 13: Rerun holds every chunk's footer entry until the file closes (2 GB an
    # hour of a live run); a run that may last hours writes none, a virtual-clock run keeps it
    import rerun_bindings

    recorder = open_recorder(tmp_path / "r.rrd", paths.APP_DRIVE, ViewerOptions(), 0.0, wall_clock=wall_clock)
    for k in range(50):
        recorder.event(float(k), f"event {k}")
    recorder.close()
    assert rerun_bindings.check_for_rrd_footer(str(tmp_path / "r.rrd")) is not wall_clock
    from rollo.record.reader import read_recording

    assert read_recording(tmp_path / "r.rrd").rows(paths.EVENTS) == 50  # read back either way


def test_the_filter_on_the_simulator_takes_its_noise_unless_the_user_chose_one() -> None:
    import math

    from rollo.filter.types import FilterConfig, QMode
    from rollo.run.target import LiveFilterSettings, simulator_filter
    from rollo.sim.robot import SimConfig

    sim = SimConfig(wheel_noise=0.02, mocap_position_noise_m=0.0005, mocap_heading_noise_rad=math.radians(0.2))
    config = simulator_filter(FilterConfig(), sim)
    assert config.noise.r == (0.0005, 0.0005, math.radians(0.2))
    assert config.noise.q == pytest.approx((0.001, 0.001, 0.01))  # what calibrate fits on a default square
    assert config.q_mode == QMode.TIME and config.q_turn == pytest.approx(0.1)
    quiet = simulator_filter(FilterConfig(), SimConfig())  # noise-free: the least noise, never 0
    assert min(quiet.noise.q) > 0 and min(quiet.noise.r) > 0
    chosen = LiveFilterSettings(noise_given=True)
    assert chosen.on_simulator(sim) is chosen
    assert LiveFilterSettings().on_simulator(sim).config.noise == config.noise

"""The fast batch filter equals the step-by-step reference, and FilterPy on the same model."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from rollo.filter.batch import run_batch
from rollo.filter.model import Noise
from rollo.filter.ordered import run_ordered
from rollo.filter.types import FilterConfig, QMode
from rollo.robot.protocol import Mode, encode
from tests.filter.test_ordered import mocap, simulate

CONFIGS = [
    FilterConfig(noise=Noise.uniform(0.05, 0.01)),
    FilterConfig(noise=Noise((0.05, 0.04, 0.02), (0.01, 0.02, 0.005)), q_mode=QMode.TIME, joseph=False),
    FilterConfig(noise=Noise.uniform(0.05, 0.01), wrap=False, gate_probability=None, timeout_s=0.2),
    FilterConfig(noise=Noise.uniform(0.01, 0.01), q_mode=QMode.TIME, q_drive=0.02, q_turn=0.05),
]


@pytest.mark.slow
@pytest.mark.parametrize("config", CONFIGS)
def test_batch_equals_the_reference(config: FilterConfig) -> None:
    commands = [
        (encode(Mode.FORWARD, 25, 25), 5.0),
        (encode(Mode.ROTATE_LEFT, 6, 6), 4.0),
        (encode(Mode.FORWARD, 12, 19), 5.0),
        (encode(Mode.STOP, 6, 6), 1.0),
    ]
    odometry, truth = simulate(commands, seed=7, theta0=2.9)
    keep = (truth.mocap.t_s < 4.0) | (truth.mocap.t_s >= 6.5)
    stream = mocap(truth, keep)
    stream.pose[700, 0] += 1.0  # an outlier for the gate
    reference, ref_events = run_ordered(odometry, stream, config)
    fast, events = run_batch(odometry, stream, config)
    assert np.array_equal(fast.t_s, reference.t_s)
    assert np.array_equal(fast.status, reference.status)
    assert np.abs(fast.x - reference.x).max() < 1e-12
    assert np.abs(fast.P - reference.P).max() < 1e-12
    assert [e.text for e in events] == [e.text for e in ref_events]
    init = (3.0, reference.x[50] + 0.01, np.diag([0.01, 0.02, 0.03]))
    ref_init, _ = run_ordered(odometry, stream, config, init)
    fast_init, _ = run_batch(odometry, stream, config, init)
    assert np.abs(fast_init.x - ref_init.x).max() < 1e-12


@pytest.mark.slow
def test_batch_agrees_with_filterpy() -> None:
    pytest.importorskip("filterpy")
    from benchmarks.filter_speed import CONFIG, filterpy_loop, inputs

    odometry, meas = inputs(4000)
    fast, _ = run_batch(odometry, meas, CONFIG)
    assert np.abs(fast.x - filterpy_loop(odometry, meas)).max() < 1e-9


def test_runs_on_prepared_inputs_equal_whole_runs() -> None:
    """calibrate's noise grid prepares the inputs once and runs the kernel per configuration:
    bit for bit the runs :func:`run_batch` makes, whatever the noise, gate and motion terms."""
    from dataclasses import replace

    from rollo.filter.batch import prepare_batch, run_batch_predicted, run_prepared, run_prepared_predicted

    commands = [(encode(Mode.FORWARD, 25, 25), 5.0), (encode(Mode.ROTATE_LEFT, 6, 6), 4.0)]
    odometry, truth = simulate(commands, seed=3)
    keep = (truth.mocap.t_s < 4.0) | (truth.mocap.t_s >= 6.5)
    stream = mocap(truth, keep)
    base = FilterConfig(noise=Noise.uniform(0.05, 0.01), q_mode=QMode.TIME, grid_s=0.1)
    prepared = prepare_batch(odometry, stream, base)
    assert prepared is not None
    variants = [
        base,
        replace(base, noise=Noise((0.001, 0.002, 0.03), (0.02, 0.01, 0.004))),
        replace(base, q_turn=0.1, q_drive=0.05, gate_probability=0.9),
    ]
    for config in variants:
        whole, _ = run_batch(odometry, stream, config)
        part = run_prepared(prepared, config)
        # the predictions (the smoother's) are kept only when asked for; the run is the same
        predicted_whole, _, prediction_whole = run_batch_predicted(odometry, stream, config)
        predicted, prediction = run_prepared_predicted(prepared, config)
        for name in ("t_s", "x", "P", "z", "innovation", "nis", "status"):
            for other in (part, predicted_whole, predicted):
                assert np.array_equal(getattr(whole, name), getattr(other, name), equal_nan=name != "status"), name
        assert len(prediction.x) == len(whole)
        for name in ("x", "P", "transition"):
            assert np.array_equal(getattr(prediction, name), getattr(prediction_whole, name)), name
    with pytest.raises(ValueError, match="q_mode or timing differs"):
        run_prepared(prepared, replace(base, q_mode=QMode.STEP))
    with pytest.raises(ValueError, match="q_mode or timing differs"):
        run_prepared(prepared, replace(base, timeout_s=1.0))


@pytest.mark.slow
def test_numba_loads_when_a_filter_first_runs_not_on_import() -> None:
    """Importing the commands' modules leaves numba out (0.3 s, 100 MB); :func:`warm_up` loads
    the compiled kernels, which the runs then use (a replay calls it while its input is read)."""
    code = (
        "import sys\n"
        "import rollo.run.replay, rollo.run.calibrate, rollo.run.eval, rollo.filter.smoother\n"
        "assert 'numba' not in sys.modules, 'numba imported'\n"
        "from rollo.filter.batch import kernels, warm_up\n"
        "warm_up()\n"
        "import numba\n"
        "compiled = kernels()\n"
        "assert all(isinstance(getattr(compiled, name), numba.core.dispatcher.Dispatcher)\n"
        "           for name in ('_kernel', '_segment_kernel', 'inverse_sym3')), 'not compiled'\n"
        "print('ok')\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout == "ok\n"


def test_status_arrays_are_compared_without_running_python_code() -> None:
    """An IntEnum operand makes numpy look ``__array_ufunc__`` up through enum's Python-level
    ``EnumType.__getattr__`` and drop what that raises: a Ctrl-C landing there was lost (a whole
    calibrate grid ran on). The filter's runs, their row views, events and the smoother's re-start
    search compare status arrays with plain ints: no Python frame of enum's runs in them."""
    from benchmarks.filter_speed import inputs
    from rollo.filter.smoother import offline_run

    odometry, meas = inputs(2000, seed=5)
    meas.pose[100:110] += 0.5  # rejections and a re-start
    config = FilterConfig(noise=Noise.uniform(0.05, 0.01), reset_after=3)
    offline_run(odometry, meas, config, None, True)  # compiled (or loaded) before it is watched
    frames: list[str] = []

    def profile(frame: object, event: str, _: object) -> None:
        if event == "call":
            frames.append(frame.f_code.co_qualname)  # type: ignore[attr-defined]

    sys.setprofile(profile)
    try:
        result, events, smoothed = offline_run(odometry, meas, config, None, True)
        views = (result.measured, result.rejected, result.restarted, result.accepted)
    finally:
        sys.setprofile(None)
    assert smoothed is not None and views[1].any() and views[2].any() and events
    assert "offline_run" in frames  # the profile saw the run
    assert [name for name in frames if name.startswith("EnumType")] == []


def test_a_first_compile_is_told_once_and_a_cached_one_is_not(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Issue 26, item 4: the first filter run after install compiles for seconds; it says so on
    one line. Kernels whose numba cache index is there load quietly."""
    from types import SimpleNamespace

    from rollo.filter import jit

    told: list[str] = []
    monkeypatch.setattr(jit, "notice", told.append)
    monkeypatch.setattr(jit, "_TOLD", [])
    monkeypatch.setattr(jit, "_DISPATCHERS", {})  # the real kernels' stay as they are
    (tmp_path / "kept.nbi").write_text("")

    def dispatcher(index: str) -> SimpleNamespace:
        return SimpleNamespace(_cache=SimpleNamespace(_cache_file=SimpleNamespace(_index_path=str(tmp_path / index))))

    assert jit.cached(dispatcher("kept.nbi")) and not jit.cached(dispatcher("missing.nbi"))
    assert jit.cached(SimpleNamespace())  # a numba whose cache layout changed: says nothing

    def made(index: str) -> Callable[..., object]:
        return lambda function: dispatcher(index)

    def kernel() -> None: ...

    import numba

    monkeypatch.setattr(numba, "njit", lambda **_: made("kept.nbi"))
    jit.compile_in_place({"kernel": kernel}, ["kernel"])
    assert told == []
    monkeypatch.setattr(numba, "njit", lambda **_: made("missing.nbi"))
    for _ in range(2):  # told once a process
        monkeypatch.setattr(jit, "_DISPATCHERS", {})
        jit.compile_in_place({"kernel": kernel}, ["kernel"])
    assert told == ["compiling the filter's kernels with numba: once after install, a few seconds (then cached)"]


def test_a_grid_row_a_float_rounding_from_a_measurement_is_that_measurement_s_row() -> None:
    """MRCLAM's stamps are 2009's, 1.2e9 s: a 0.1 s grid time and a measurement stamp that are the
    same instant differ by 0.24 µs, and were two rows (evo: a zero time step)."""
    from rollo.filter.batch import SAME_ROW_S, _event_times

    t0 = 1.248e9
    t_meas = t0 + np.array([0.0, 0.2, 0.4, 0.6])
    t_meas[1] = np.nextafter(t_meas[1], np.inf)  # 0.24 µs off the grid's 0.2
    times, is_meas = _event_times(t_meas, float(t_meas[-1]), FilterConfig(grid_s=0.1))
    assert np.all(np.diff(times) >= SAME_ROW_S)
    assert times[is_meas].tolist() == t_meas.tolist()  # every measurement a row of its own
    grid = times[~is_meas]
    assert len(grid) == 3 and np.allclose(grid - t0, [0.1, 0.3, 0.5], atol=1e-6)  # 0.2 and 0.4 are the measurements'

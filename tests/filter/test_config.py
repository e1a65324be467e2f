"""One filter configuration (issue 24, item 5): every command's filter is built by
:func:`rollo.filter.params.filter_config`, with one merge rule and each default written once."""

from __future__ import annotations

import ast
from pathlib import Path

from rollo.filter.model import DEFAULT_NOISE_STD, Noise
from rollo.filter.params import Params, filter_config
from rollo.filter.types import DEFAULT_Q_MODE, FilterConfig, QMode
from tests.conftest import ROOT

FITTED = Params(noise=Noise((0.01, 0.02, 0.03), (0.04, 0.05, 0.06)), q_mode=QMode.TIME, q_turn=0.06, q_drive=0.01)


def test_the_user_s_option_wins_then_the_fit_then_the_input_then_the_default() -> None:
    assert filter_config() == FilterConfig()
    assert FilterConfig().noise == Noise((DEFAULT_NOISE_STD,) * 3, (DEFAULT_NOISE_STD,) * 3)
    assert FilterConfig().q_mode == DEFAULT_Q_MODE
    fitted = filter_config(FITTED)
    assert (fitted.noise, fitted.q_mode, fitted.q_turn, fitted.q_drive) == (FITTED.noise, QMode.TIME, 0.06, 0.01)
    given = filter_config(FITTED, q=(1.0, 1.0, 1.0), q_mode=QMode.STEP)
    assert given.noise == Noise((1.0, 1.0, 1.0), FITTED.noise.r) and given.q_mode == QMode.STEP  # type: ignore[union-attr]
    own = Noise((0.5, 0.5, 0.5), (0.7, 0.7, 0.7))  # a 2016 run's file name's
    assert filter_config(input_noise=own).noise == own
    assert filter_config(FITTED, input_noise=own).noise == FITTED.noise
    assert filter_config(Params(), input_noise=own, r=(2.0, 2.0, 2.0)).noise == Noise(own.q, (2.0, 2.0, 2.0))
    run = filter_config(gate_probability=None, timeout_s=2.0, grid_s=0.1)
    assert (run.gate_probability, run.timeout_s, run.grid_s) == (None, 2.0, 0.1)


def _constructs_filter_config(path: Path) -> bool:
    tree = ast.parse(path.read_text(), str(path))
    return any(
        isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "FilterConfig"
        for node in ast.walk(tree)
    )


def test_no_command_assembles_a_filter_config_of_its_own() -> None:
    builders = {
        str(path.relative_to(ROOT))
        for folder in ("rollo", "cli")
        for path in (ROOT / folder).rglob("*.py")
        if _constructs_filter_config(path)
    }
    # the builder, and the kernels' warm-up run (a filter of no one's)
    assert builders == {"rollo/filter/params.py", "rollo/filter/batch.py"}


def _noise_literals(path: Path, literal: float) -> int:
    """Calls of ``Noise``/``Noise.uniform`` (and reads of a noise default) with ``literal`` in them."""
    count = 0
    for node in ast.walk(ast.parse(path.read_text())):
        called = getattr(node, "func", None)
        name = getattr(called, "attr", getattr(called, "id", ""))
        if isinstance(node, ast.Call) and name in ("Noise", "uniform", "get"):
            count += any(isinstance(a, ast.Constant) and a.value == literal for a in ast.walk(node))
    return count


def test_the_default_noise_is_written_once() -> None:
    holders = [
        str(path.relative_to(ROOT))
        for folder in ("rollo", "cli")
        for path in (ROOT / folder).rglob("*.py")
        if _noise_literals(path, DEFAULT_NOISE_STD)
    ]
    assert holders == []

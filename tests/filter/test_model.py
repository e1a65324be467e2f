"""The seed model: DESIGN.md's unit vector, steady state, wrapping, the Joseph form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rollo.filter.model import Noise, predict, steady_state_variance, update
from rollo.numerics.angles import wrap_angle
from rollo.robot.kinematics import control


def reference_unit_step() -> tuple[list[float], list[float]]:
    """The unit vector worked with plain floats, independently of rollo's matrices."""
    r, axle, dt = 0.0076, 0.0205, 0.1
    s_l, s_r = dt * 9.530818 * r, dt * 9.530586 * r
    ds, dth = (s_l + s_r) / 2, (s_l - s_r) / axle
    h = 0.0 - dth / 2
    xp = [ds * math.cos(h), ds * math.sin(h), -dth]
    f02, f12 = -ds * math.sin(h), ds * math.cos(h)
    q2 = r2 = 0.01
    # P⁻ = F·I·Fᵀ + Q
    p = [[1 + f02 * f02 + q2, f02 * f12, f02], [f02 * f12, 1 + f12 * f12 + q2, f12], [f02, f12, 1 + q2]]
    s = [[p[i][j] + (r2 if i == j else 0.0) for j in range(3)] for i in range(3)]
    s_inv = np.linalg.inv(np.array(s)).tolist()  # a 3×3 inverse: the one library call
    k = [[sum(p[i][m] * s_inv[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
    nu = [0.01 - xp[0], 0.0 - xp[1], 0.0 - xp[2]]
    x = [xp[i] + sum(k[i][j] * nu[j] for j in range(3)) for i in range(3)]
    p_post = [[p[i][j] - sum(k[i][m] * p[m][j] for m in range(3)) for j in range(3)] for i in range(3)]
    return x, [p_post[i][i] for i in range(3)]


def test_unit_vector_of_the_design() -> None:
    noise = Noise.uniform(0.1, 0.1)
    ds, dth = control(0.1, 9.530818, 9.530586)
    x, P = predict(np.zeros(3), np.eye(3), float(ds), float(dth), noise.Q, wrap=False)
    result = update(x, P, np.array([0.01, 0.0, 0.0]), noise.R, wrap=False, joseph=False)
    expected_x, expected_p = reference_unit_step()
    assert result.x == pytest.approx(expected_x, abs=1e-9, rel=1e-9)
    assert np.diag(result.P) == pytest.approx(expected_p, abs=1e-9)
    # and the figures DESIGN.md quotes, to the digits it prints
    assert result.x[0] == pytest.approx(0.00997297, abs=5e-9)
    assert result.x[1] == pytest.approx(2.93e-10, abs=5e-13)
    assert result.x[2] == pytest.approx(-8.43e-08, abs=5e-11)
    assert np.diag(result.P) == pytest.approx([0.00990196] * 3, abs=5e-9)
    # the Joseph form gives the same numbers here, symmetric by construction
    joseph = update(x, P, np.array([0.01, 0.0, 0.0]), noise.R, wrap=False, joseph=True)
    assert pytest.approx(result.P, abs=1e-12) == joseph.P
    assert np.array_equal(joseph.P, joseph.P.T)


def test_faster_left_wheel_turns_clockwise() -> None:
    ds, dth = control(1.0, 10.0, 9.0)
    x, _ = predict(np.zeros(3), np.eye(3), float(ds), float(dth), np.zeros((3, 3)))
    assert x[2] < 0


@pytest.mark.parametrize(("q", "r"), [(0.1, 0.1), (0.1, 100.0), (1.0, 10.0), (100.0, 10.0)])
def test_steady_state_is_a_fixed_point(q: float, r: float) -> None:
    p = steady_state_variance(q, r)
    prior = p + q * q
    assert prior * r * r / (prior + r * r) == pytest.approx(p, rel=1e-12)


def test_wrapping() -> None:
    assert wrap_angle(np.array([math.pi, -math.pi, 3 * math.pi, 0.1 - 2 * math.pi])) == pytest.approx(
        [math.pi, math.pi, math.pi, 0.1]
    )
    noise = Noise.uniform(0.1, 0.1)
    x = np.array([0.0, 0.0, math.pi - 0.01])
    z = np.array([0.0, 0.0, -math.pi + 0.01])
    wrapped = update(x, np.eye(3), z, noise.R, wrap=True)
    assert wrapped.innovation[2] == pytest.approx(0.02)
    assert abs(wrapped.x[2]) > math.pi - 0.01  # stayed near ±π
    seed = update(x, np.eye(3), z, noise.R, wrap=False)
    assert seed.innovation[2] == pytest.approx(-2 * math.pi + 0.02)  # the original's jump
    assert abs(seed.x[2] - x[2]) > math.pi  # went the long way round: the jump of the 2016 run

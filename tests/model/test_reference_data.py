"""The reference Lorenz data the model tests use, checked against the paper's formulas
written out independently here (so a wrong constant in crm_cosim.reference cannot make
every other test agree with itself)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crm_cosim import reference as ref


def schroeder(t: float, amplitude: float = 10.0, period: float = 0.5, m: int = 8) -> float:
    total = 0.0
    for i in range(1, m + 1):
        theta = 2.0 * math.pi / m * sum(range(1, i + 1))
        total += math.sqrt(2.0 / m) * math.cos(2.0 * math.pi * i * t / period + theta)
    return amplitude * total


def test_constants_are_design_md():
    assert (ref.SIGMA, ref.RHO, ref.BETA) == (10.0, 28.0, 8.0 / 3.0)
    np.testing.assert_array_equal(ref.X0, [-8.0, 8.0, 27.0])
    assert ref.DT == 0.001
    np.testing.assert_allclose(ref.FIXED_POINT, [-math.sqrt(72), -math.sqrt(72), 27.0])
    np.testing.assert_array_equal(ref.OFF_ATTRACTOR_POINT, [-15.58, -4.42, 25.41])


def test_signals_are_design_md(lorenz):
    for t in (0.0, 0.0137, 0.25, 3.3, 9.999):
        assert ref.TRAIN_SIGNAL(np.array([t]))[0] == pytest.approx(schroeder(t), rel=1e-12,
                                                                 abs=1e-12)
    t = lorenz.t_test[::997]
    np.testing.assert_allclose(ref.TEST_SIGNAL(t), (5.0 * np.sin(30.0 * t)) ** 3,
                               rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(lorenz.U_train[::1000],
                               [schroeder(t) for t in lorenz.t_train[::1000]], atol=1e-9)


def test_data_is_rk4_of_the_forced_lorenz_system(lorenz):
    assert lorenz.t_train[0] == 0.0 and lorenz.t_train[-1] == 10.0
    assert lorenz.t_test[0] == 10.0 and lorenz.t_test[-1] == 20.0
    np.testing.assert_array_equal(lorenz.X_train[0], [-8.0, 8.0, 27.0])
    x, u, h = lorenz.X_train[0], lorenz.U_train[0], 0.001

    def f(s: np.ndarray) -> np.ndarray:
        return np.array([10.0 * (s[1] - s[0]) + u, s[0] * (28.0 - s[2]) - s[1],
                         s[0] * s[1] - 8.0 / 3.0 * s[2]])

    k1 = f(x)
    k2 = f(x + h / 2 * k1)
    k3 = f(x + h / 2 * k2)
    k4 = f(x + h * k3)
    np.testing.assert_allclose(lorenz.X_train[1], x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4),
                               rtol=1e-12)
    np.testing.assert_allclose(lorenz.X_test[0], lorenz.X_train[-1])


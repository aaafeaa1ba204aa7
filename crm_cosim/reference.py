"""Constants of the paper's reference Lorenz experiment and a plain RK4 simulator.

The simulator integrates the forced Lorenz system with the input held constant over each
step (zero-order hold, the FMI Co-Simulation semantics), so that data made here and data
recorded from the Lorenz FMU at the same step are the same.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from crm_cosim.control.excitation import CubicSine, SchroederSweep

SIGMA, RHO, BETA = 10.0, 28.0, 8.0 / 3.0
X0 = np.array([-8.0, 8.0, 27.0])
DT = 0.001
TRAIN_SIGNAL = SchroederSweep(period=0.5, n_harmonics=8, amplitude=10.0)
TEST_SIGNAL = CubicSine(amplitude=5.0, omega=30.0)
FIXED_POINT = np.array([-np.sqrt(72.0), -np.sqrt(72.0), 27.0])
OFF_ATTRACTOR_POINT = np.array([-15.58, -4.42, 25.41])


def lorenz_rhs(x: np.ndarray, u: float, sigma: float = SIGMA, rho: float = RHO,
               beta: float = BETA) -> np.ndarray:
    """Forced Lorenz vector field ``[σ(y−x)+u, x(ρ−z)−y, xy−βz]``."""
    return np.array([sigma * (x[1] - x[0]) + u, x[0] * (rho - x[2]) - x[1],
                     x[0] * x[1] - beta * x[2]])


def simulate_lorenz(x0: np.ndarray, t: np.ndarray, u: Callable[[np.ndarray], np.ndarray],
                    dt: float = DT) -> np.ndarray:
    """States at times ``t`` (uniform, spacing ``dt``) from ``x0`` at ``t[0]``; RK4, ZOH input."""
    t = np.asarray(t, dtype=float)
    inputs = np.asarray(u(t), dtype=float)
    X = np.empty((t.size, 3))
    x = np.asarray(x0, dtype=float).copy()
    X[0] = x
    for k in range(t.size - 1):
        uk = inputs[k]
        k1 = lorenz_rhs(x, uk)
        k2 = lorenz_rhs(x + 0.5 * dt * k1, uk)
        k3 = lorenz_rhs(x + 0.5 * dt * k2, uk)
        k4 = lorenz_rhs(x + dt * k3, uk)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        X[k + 1] = x
    return X


@dataclass(frozen=True)
class LorenzData:
    """Reference training and testing data: times, states, inputs."""

    t_train: np.ndarray
    X_train: np.ndarray
    U_train: np.ndarray
    t_test: np.ndarray
    X_test: np.ndarray
    U_test: np.ndarray


def lorenz_reference_data(train_time: float = 10.0, test_time: float = 10.0) -> LorenzData:
    """Training t∈[0,10] under Schroeder forcing, testing t∈[10,20] under (5 sin 30t)³."""
    n_train = int(round(train_time / DT))
    n_test = int(round(test_time / DT))
    t_train = np.arange(n_train + 1) * DT
    X_train = simulate_lorenz(X0, t_train, TRAIN_SIGNAL)
    t_test = t_train[-1] + np.arange(n_test + 1) * DT
    X_test = simulate_lorenz(X_train[-1], t_test, TEST_SIGNAL)
    return LorenzData(t_train, X_train, TRAIN_SIGNAL(t_train), t_test, X_test,
                      TEST_SIGNAL(t_test))

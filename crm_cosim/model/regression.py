"""Numerical derivatives and the sparse regression ``Ẇ = Θ_m Ξ``."""

from __future__ import annotations

import warnings

import numpy as np

OPTIMIZERS = ("lstsq", "stlsq", "lasso")


def central_difference(A: np.ndarray, dt: float) -> np.ndarray:
    """Time derivative of the rows of ``A`` (T, d) by 4th-order finite differences.

    Interior samples use the central stencil ``(f₋₂ − 8f₋₁ + 8f₊₁ − f₊₂)/(12h)``; the first
    and last two samples use the one-sided (resp. off-centre) 4th-order stencils, so the
    derivative has the same length as the data and is 4th-order accurate everywhere.
    Needs at least 5 samples.
    """
    A = np.asarray(A, dtype=float)
    if A.shape[0] < 5:
        raise ValueError("4th-order differences need at least 5 samples")
    D = np.empty_like(A)
    D[2:-2] = A[:-4] - 8.0 * A[1:-3] + 8.0 * A[3:-1] - A[4:]
    D[0] = -25.0 * A[0] + 48.0 * A[1] - 36.0 * A[2] + 16.0 * A[3] - 3.0 * A[4]
    D[1] = -3.0 * A[0] - 10.0 * A[1] + 18.0 * A[2] - 6.0 * A[3] + A[4]
    D[-1] = 25.0 * A[-1] - 48.0 * A[-2] + 36.0 * A[-3] - 16.0 * A[-4] + 3.0 * A[-5]
    D[-2] = 3.0 * A[-1] + 10.0 * A[-2] - 18.0 * A[-3] + 6.0 * A[-4] - A[-5]
    return D / (12.0 * dt)


def second_order_difference(A: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time derivative of the rows of ``A`` (T, d) by 2nd-order central differences (2nd
    order one-sided at the ends; ``t`` may be non-uniform): the ``derivative =
    "central2"`` alternative to :func:`central_difference`."""
    return np.gradient(np.asarray(A, dtype=float), np.asarray(t, dtype=float), axis=0,
                       edge_order=2)


def fit_coefficients(Theta: np.ndarray, Y: np.ndarray, optimizer: str = "stlsq",
                     threshold: float = 0.0, max_iter: int = 20) -> np.ndarray:
    """Ξ (n_terms, n_targets) minimising ``½‖Y − Θ Ξ‖² + λ‖Ξ‖₁`` column by column.

    * ``lstsq``: plain least squares (λ ignored).
    * ``stlsq``: sequentially thresholded least squares (Brunton et al. 2016): zero the
      coefficients with ``|ξ| < λ`` and refit on the rest until nothing changes; λ = 0 is
      plain least squares.
    * ``lasso``: scikit-learn's coordinate descent Lasso with ``alpha = λ`` (sklearn scales
      the squared error by 1/T).
    """
    if optimizer == "lstsq" or (optimizer == "stlsq" and threshold == 0.0):
        return np.linalg.lstsq(Theta, Y, rcond=None)[0]
    if optimizer == "stlsq":
        return _stlsq(Theta, Y, threshold, max_iter)
    if optimizer == "lasso":
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.linear_model import Lasso

        solver = Lasso(alpha=threshold, fit_intercept=False, max_iter=50_000)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            solver.fit(Theta, Y)
        return np.atleast_2d(solver.coef_).reshape(Y.shape[1], Theta.shape[1]).T
    raise ValueError(f"unknown optimizer {optimizer!r}")


def _stlsq(Theta: np.ndarray, Y: np.ndarray, threshold: float, max_iter: int) -> np.ndarray:
    Xi = np.linalg.lstsq(Theta, Y, rcond=None)[0]
    support = np.ones_like(Xi, dtype=bool)
    for _ in range(max_iter):
        new_support = np.abs(Xi) >= threshold
        if np.array_equal(new_support, support):
            break
        support = new_support
        Xi = np.zeros_like(Xi)
        for j in range(Y.shape[1]):
            keep = support[:, j]
            if keep.any():
                Xi[keep, j] = np.linalg.lstsq(Theta[:, keep], Y[:, j], rcond=None)[0]
    return Xi

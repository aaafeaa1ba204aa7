"""The regression ``Y = Θ Ξ``: optimizers as objects, each with its own parameters.

* `LeastSquares` (``"lstsq"``) — plain least squares (``numpy.linalg.lstsq``).
* `STLSQ` (``"stlsq"``) — sequentially thresholded least squares (Brunton et al. 2016): zero the
  coefficients with ``|ξ| < threshold`` and refit on the rest until nothing changes; ``threshold =
  0`` is plain least squares.
* `Lasso` (``"lasso"``) — scikit-learn's coordinate-descent Lasso with ``alpha`` (which scales the
  squared error by 1/T).
* `TruncatedLeastSquares` (``"svd"``) — least squares through the SVD of Θ kept to ``rank`` singular
  values (DMDc's regression).

A new optimizer subclasses [`Optimizer`][crm_cosim.model.regression.Optimizer] and implements
[`Optimizer.solve`][crm_cosim.model.regression.Optimizer.solve].
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np

from crm_cosim.errors import ModelError
from crm_cosim.model.strategy import Strategy


class Optimizer(Strategy):
    """How the coefficients Ξ (n_terms, n_targets) of ``Y ≈ Θ Ξ`` are found."""

    label: ClassVar[str] = "optimizer"

    @abstractmethod
    def solve(self, Theta: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Ξ (n_terms, n_targets) for the library ``Theta`` (T, n_terms) and targets ``Y``
        (T, n_targets)."""


class LeastSquares(Optimizer):
    """Plain least squares (minimum-norm for a rank-deficient library)."""

    kind = "lstsq"

    def solve(self, Theta: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """``numpy.linalg.lstsq``."""
        return np.linalg.lstsq(Theta, Y, rcond=None)[0]


class STLSQ(Optimizer):
    """Sequentially thresholded least squares, column by column.

    Args:
        threshold: λ, coefficients with ``|ξ| < λ`` are zeroed (0: least squares).
        max_iter: thresholding rounds at most.
    """

    kind = "stlsq"

    def __init__(self, threshold: float = 0.05, max_iter: int = 20) -> None:
        self.threshold = threshold
        self.max_iter = max_iter

    def check(self) -> None:
        """``threshold`` a finite number >= 0, ``max_iter`` an integer >= 1."""
        _check_nonnegative("threshold", self.threshold)
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int | np.integer) \
                or self.max_iter < 1:
            raise ModelError(f"max_iter must be an integer >= 1, got {self.max_iter!r}")

    def solve(self, Theta: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """Least squares, then refits on the coefficients at or above the threshold."""
        if self.threshold == 0.0:
            return np.linalg.lstsq(Theta, Y, rcond=None)[0]
        Xi = np.linalg.lstsq(Theta, Y, rcond=None)[0]
        support = np.ones_like(Xi, dtype=bool)
        for _ in range(self.max_iter):
            new_support = np.abs(Xi) >= self.threshold
            if np.array_equal(new_support, support):
                break
            support = new_support
            Xi = np.zeros_like(Xi)
            for j in range(Y.shape[1]):
                keep = support[:, j]
                if keep.any():
                    Xi[keep, j] = np.linalg.lstsq(Theta[:, keep], Y[:, j], rcond=None)[0]
        return Xi


class Lasso(Optimizer):
    """``½‖Y − Θ Ξ‖²/T + α‖Ξ‖₁`` by scikit-learn's coordinate descent.

    Args:
        alpha: the L1 penalty α (a finite number >= 0).
    """

    kind = "lasso"

    def __init__(self, alpha: float = 1e-3) -> None:
        self.alpha = alpha

    def check(self) -> None:
        """``alpha`` must be a finite number >= 0."""
        _check_nonnegative("alpha", self.alpha)

    def solve(self, Theta: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """All targets at once (50 000 iterations at most, no intercept)."""
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.linear_model import Lasso as CoordinateDescentLasso

        solver = CoordinateDescentLasso(alpha=self.alpha, fit_intercept=False, max_iter=50_000)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            solver.fit(Theta, Y)
        return np.atleast_2d(solver.coef_).reshape(Y.shape[1], Theta.shape[1]).T


class TruncatedLeastSquares(Optimizer):
    """Least squares through the thin SVD ``Θ = U Σ Vᵀ`` kept to ``rank`` singular values:
    ``Ξ = V_r Σ_r⁻¹ U_rᵀ Y`` (DMDc's regression, Proctor et al. 2016).

    Args:
        rank: singular values kept (``None``: all), an integer in [1, columns of Θ].
    """

    kind = "svd"

    def __init__(self, rank: int | None = None) -> None:
        self.rank = rank

    def solve(self, Theta: np.ndarray, Y: np.ndarray) -> np.ndarray:
        """The truncated pseudo-inverse of Θ applied to Y."""
        full_rank = Theta.shape[1]
        rank = full_rank if self.rank is None else self.rank
        if isinstance(rank, bool) or not isinstance(rank, int | np.integer) \
                or not 1 <= rank <= full_rank:
            raise ModelError(f"rank must be an integer in [1, {full_rank}], got {self.rank!r}")
        U, s, Vt = np.linalg.svd(Theta, full_matrices=False)
        keep = slice(0, int(rank))
        return (Vt[keep].T / s[keep]) @ (U[:, keep].T @ Y)


def _check_nonnegative(name: str, value: float) -> None:
    if not np.isfinite(value) or value < 0:
        raise ModelError(f"{name} must be a finite number >= 0, got {value!r}")


# ---------------------------------------------------------------------- the flat keys
def to_flat(optimizer: Optimizer) -> dict[str, Any]:
    """The record's ``optimizer`` and ``threshold`` (written before optimizers were
    objects): the name and λ of a built-in least squares, STLSQ (at its default
    ``max_iter``) or Lasso, else the optimizer's table and ``threshold = 0``."""
    kind = type(optimizer)
    if kind is LeastSquares:
        return {"optimizer": "lstsq", "threshold": 0.0}
    if kind is STLSQ and optimizer.max_iter == 20:
        return {"optimizer": "stlsq", "threshold": _plain(optimizer.threshold)}
    if kind is Lasso:
        return {"optimizer": "lasso", "threshold": _plain(optimizer.alpha)}
    return {"optimizer": optimizer.to_record(), "threshold": 0.0}


def from_flat(optimizer: str | dict[str, Any], threshold: float = 0.0) -> Optimizer:
    """The optimizer of a record's (or a scenario's) ``optimizer`` and ``threshold``:
    ``"lstsq"``, ``"stlsq"`` with λ = threshold, ``"lasso"`` with α = threshold, or a
    table (then ``threshold`` is not used)."""
    if not isinstance(optimizer, str):
        return Optimizer.from_record(optimizer)
    if optimizer == "stlsq":
        return STLSQ(threshold=threshold)
    if optimizer == "lasso":
        return Lasso(alpha=threshold)
    return Optimizer.from_name(optimizer)


def _plain(value: Any) -> Any:
    return value.item() if isinstance(value, np.generic) else value

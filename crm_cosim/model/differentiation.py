"""Time derivatives of sampled data: the models' ``differentiation=`` strategies.

A model differentiates its *latent* training trajectory with this strategy when
``fit`` is given no ``X_dot``: the CRM its cluster coefficients ``W``, SINDYc its
(normalised) features.  `FiniteDifference` is the built-in member (names
``"central4"``, the default, and ``"central2"``); a new one subclasses
[`Differentiation`][crm_cosim.model.differentiation.Differentiation] and implements
[`Differentiation.differentiate`][crm_cosim.model.differentiation.Differentiation.differentiate].
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np

from crm_cosim.errors import ModelError
from crm_cosim.model._checks import uniform_step
from crm_cosim.model.strategy import Strategy


class Differentiation(Strategy):
    """How ``dA/dt`` is estimated from samples ``A`` (T, d) at times ``t`` (T,)."""

    label: ClassVar[str] = "differentiation"
    aliases: ClassVar[dict[str, dict[str, Any]]] = {
        "central4": {"kind": "finite_difference", "order": 4},
        "central2": {"kind": "finite_difference", "order": 2},
    }

    @property
    def min_samples(self) -> int:
        """The fewest samples the estimate needs."""
        return 2

    @abstractmethod
    def differentiate(self, A: np.ndarray, t: np.ndarray) -> np.ndarray:
        """``dA/dt`` (T, d) of the rows of ``A`` (T, d) sampled at ``t`` (T,)."""


class FiniteDifference(Differentiation):
    """Finite differences that keep every sample.

    ``order = 4`` (``"central4"``): the central stencil ``(f₋₂ − 8f₋₁ + 8f₊₁ − f₊₂)/(12h)``
    inside and the 4th-order one-sided (resp. off-centre) stencils for the first and last
    two samples (uniform steps, at least 5 samples).  ``order = 2`` (``"central2"``):
    ``numpy.gradient``, central 2nd order inside and one-sided 2nd order at the ends (any
    increasing ``t``, at least 3 samples).

    Args:
        order: 4 or 2.
    """

    kind = "finite_difference"

    def __init__(self, order: int = 4) -> None:
        self.order = order

    def check(self) -> None:
        """``order`` must be 2 or 4."""
        if isinstance(self.order, bool) or self.order not in (2, 4):
            raise ModelError(f"order must be 2 or 4, got {self.order!r}")

    @property
    def min_samples(self) -> int:
        """5 samples for the 4th-order stencils, 3 for the 2nd-order ones."""
        return 5 if self.order == 4 else 3

    def differentiate(self, A: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The derivative of the rows of ``A``, of the same length."""
        if self.order == 4:
            return central_difference(A, uniform_step(t, np.shape(A)[0]))
        return second_order_difference(A, t)


def central_difference(A: np.ndarray, dt: float) -> np.ndarray:
    """Time derivative of the rows of ``A`` (T, d) by 4th-order finite differences of step
    ``dt`` (`FiniteDifference` of order 4); needs at least 5 samples."""
    A = np.asarray(A, dtype=float)
    if A.shape[0] < 5:
        raise ModelError("4th-order differences need at least 5 samples")
    D = np.empty_like(A)
    D[2:-2] = A[:-4] - 8.0 * A[1:-3] + 8.0 * A[3:-1] - A[4:]
    D[0] = -25.0 * A[0] + 48.0 * A[1] - 36.0 * A[2] + 16.0 * A[3] - 3.0 * A[4]
    D[1] = -3.0 * A[0] - 10.0 * A[1] + 18.0 * A[2] - 6.0 * A[3] + A[4]
    D[-1] = 25.0 * A[-1] - 48.0 * A[-2] + 36.0 * A[-3] - 16.0 * A[-4] + 3.0 * A[-5]
    D[-2] = 3.0 * A[-1] + 10.0 * A[-2] - 18.0 * A[-3] + 6.0 * A[-4] - A[-5]
    return D / (12.0 * dt)


def second_order_difference(A: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Time derivative of the rows of ``A`` (T, d) by 2nd-order central differences (2nd
    order one-sided at the ends; ``t`` may be non-uniform): `FiniteDifference` of
    order 2."""
    return np.gradient(np.asarray(A, dtype=float), np.asarray(t, dtype=float), axis=0,
                       edge_order=2)

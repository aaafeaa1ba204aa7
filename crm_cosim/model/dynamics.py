"""The contract between identified models and the controller.

Every model the MPC can use (the CRM and the SINDYc/DMDc baselines) describes its dynamics
as a [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics]: a polynomial vector field
(or map) in a latent state ``z`` and a scaled input ``v = input_scale * u + input_offset``, with an
affine read-out ``x = output_matrix @ z + output_offset`` back to features in original units.  The
controller builds its own symbolic copy from these arrays; the model code never imports
CasADi.  Pure numpy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class PolynomialDynamics:
    """``dz/dt = Θ(z, v) Ξ`` (continuous) or ``z⁺ = Θ(z, v) Ξ`` (discrete, step ``dt``).

    Args:
        exponents: (n_terms, n_state + n_inputs) integer powers; row ``j`` is the monomial
            ``Π_i s_i ** exponents[j, i]`` of ``s = [z, v]``.
        coefficients: (n_terms, n_state) regression coefficients Ξ.
        input_scale: (n_inputs,) scale of the affine input map into model units,
            ``v = input_scale * u + input_offset``.
        input_offset: (n_inputs,) offset of that map.
        output_matrix: (n_features, n_state) map from the state to the features,
            ``x = output_matrix @ z + output_offset``.
        output_offset: (n_features,) offset of that map.
        dt: ``None`` for continuous-time dynamics, else the step of a discrete map.
        term_names: readable names of the monomials (e.g. ``"w_x3*u"``).
    """

    exponents: np.ndarray
    coefficients: np.ndarray
    input_scale: np.ndarray
    input_offset: np.ndarray
    output_matrix: np.ndarray
    output_offset: np.ndarray
    dt: float | None = None
    term_names: tuple[str, ...] = ()

    @property
    def n_state(self) -> int:
        """Dimension of the latent state ``z``."""
        return int(self.coefficients.shape[1])

    @property
    def n_inputs(self) -> int:
        """Number of inputs ``u``."""
        return int(self.exponents.shape[1] - self.n_state)

    def library(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Θ(z, v) for one state (n_state,) or a batch (T, n_state); returns (…, n_terms)."""
        z = np.asarray(z, dtype=float)
        u = np.asarray(u, dtype=float).reshape(z.shape[:-1] + (self.n_inputs,))
        s = np.concatenate([z, u * self.input_scale + self.input_offset], axis=-1)
        return np.prod(s[..., None, :] ** self.exponents, axis=-1)

    def rhs(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The vector field (continuous) or next state (discrete) at ``z`` under ``u``."""
        return self.library(z, u) @ self.coefficients

    def output(self, z: np.ndarray) -> np.ndarray:
        """Features in original units from latent states."""
        return np.asarray(z) @ self.output_matrix.T + self.output_offset


@runtime_checkable
class ControlModel(Protocol):
    """What the MPC needs from a fitted model."""

    def dynamics(self) -> PolynomialDynamics:
        """The fitted dynamics as polynomial arrays."""
        ...

    def encode(self, X: np.ndarray) -> np.ndarray:
        """Latent state(s) of feature vector(s) ``X`` (n_features,) or (T, n_features)."""
        ...


def _term_indices(exponents: np.ndarray) -> np.ndarray:
    """Each monomial as a row of variable indices (with multiplicity), padded with ``d``.

    Index ``d`` points at a constant 1 appended to ``s = [z, v]``, so that the monomial is
    the product of the row's entries of ``[s, 1]``.
    """
    exponents = np.asarray(exponents, dtype=int)
    n_terms, d = exponents.shape
    degree = int(exponents.sum(axis=1).max()) if n_terms else 0
    index = np.full((n_terms, max(degree, 1)), d, dtype=np.intp)
    for j, row in enumerate(exponents):
        powers = np.repeat(np.arange(d), row)
        index[j, : powers.size] = powers
    return index


class CompiledDynamics:
    """A fast evaluator of a [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] for
    single states.

    Gives the same values as
    [`PolynomialDynamics.rhs`][crm_cosim.model.dynamics.PolynomialDynamics.rhs] (up to rounding) but
    avoids the general power evaluation: each monomial is a product of at most ``degree`` entries of
    ``[z, v, 1]``.  Used by the models' ``predict`` so that prediction and the arrays handed to the
    controller cannot disagree.
    """

    def __init__(self, dynamics: PolynomialDynamics) -> None:
        self.dynamics = dynamics
        self._index = _term_indices(dynamics.exponents)
        self._columns = [self._index[:, q].copy() for q in range(self._index.shape[1])]
        self._coefficients = np.ascontiguousarray(dynamics.coefficients, dtype=float)
        self._n_state = dynamics.n_state
        self._n_inputs = dynamics.n_inputs
        self._scale = np.asarray(dynamics.input_scale, dtype=float).reshape(-1)
        self._offset = np.asarray(dynamics.input_offset, dtype=float).reshape(-1)
        self._buffer = np.ones(self._n_state + self._n_inputs + 1)

    def scaled_input(self, u: np.ndarray) -> np.ndarray:
        """``v = input_scale * u + input_offset`` for inputs (…, n_inputs)."""
        return np.asarray(u, dtype=float) * self._scale + self._offset

    def rhs_scaled(self, z: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The vector field (or next state) at state ``z`` (n_state,) and scaled input ``v``."""
        s = self._buffer
        s[: self._n_state] = z
        s[self._n_state: self._n_state + self._n_inputs] = v
        theta = s[self._columns[0]]
        for column in self._columns[1:]:
            theta = theta * s[column]
        return theta @ self._coefficients

    def simulate(self, z0: np.ndarray, U: np.ndarray, dt: float | None = None) -> np.ndarray:
        """Latent trajectory (T, n_state) from ``z0`` under inputs ``U`` (T, n_inputs).

        The input ``U[k]`` is held over step ``k`` (zero-order hold, as in the data); the last
        input is not used.  A trajectory that overflows is cut: the remaining rows are NaN.
        Continuous dynamics are integrated by classical RK4 with step
        ``dt`` (required); a discrete map is iterated (``dt`` must be ``None`` or its step).
        """
        U = np.asarray(U, dtype=float)
        if U.ndim == 1 and self._n_inputs == 1:
            U = U[:, None]
        if U.ndim != 2 or U.shape[1] != self._n_inputs:
            raise ValueError(f"U must have shape (T, {self._n_inputs}), got {U.shape}")
        V = self.scaled_input(U)
        Z = np.empty((U.shape[0], self._n_state))
        z = np.asarray(z0, dtype=float).reshape(self._n_state).copy()
        Z[0] = z
        f = self.rhs_scaled
        with np.errstate(over="ignore", invalid="ignore"):
            return self._simulate(f, z, Z, V, dt)

    def _simulate(self, f, z: np.ndarray, Z: np.ndarray, V: np.ndarray,
                  dt: float | None) -> np.ndarray:
        # A diverging trajectory is not an error of the caller: it stops, the rest is NaN.
        if self.dynamics.dt is not None:
            if dt is not None and not np.isclose(dt, self.dynamics.dt, rtol=1e-9, atol=0.0):
                raise ValueError(f"a discrete map of step {self.dynamics.dt} cannot be "
                                 f"simulated with step {dt}")
            for k in range(V.shape[0] - 1):
                z = f(z, V[k])
                if not np.isfinite(z).all():
                    Z[k + 1:] = np.nan
                    break
                Z[k + 1] = z
            return Z
        if dt is None or not dt > 0:
            raise ValueError("continuous dynamics need a positive step dt to be simulated")
        half, sixth = 0.5 * dt, dt / 6.0
        for k in range(V.shape[0] - 1):
            v = V[k]
            k1 = f(z, v)
            k2 = f(z + half * k1, v)
            k3 = f(z + half * k2, v)
            k4 = f(z + dt * k3, v)
            z = z + sixth * (k1 + 2.0 * (k2 + k3) + k4)
            if not np.isfinite(z).all():
                Z[k + 1:] = np.nan
                break
            Z[k + 1] = z
        return Z


def simulate(dynamics: PolynomialDynamics, z0: np.ndarray, U: np.ndarray,
             dt: float | None = None) -> np.ndarray:
    """Latent trajectory of ``dynamics`` from ``z0`` under ``U`` (see `CompiledDynamics`)."""
    return CompiledDynamics(dynamics).simulate(z0, U, dt)

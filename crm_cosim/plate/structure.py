"""An inextensible, geometrically nonlinear Euler–Bernoulli filament (the flexible plate).

The plate is a chain of ``n_segments`` rigid segments of length ``ds`` whose angles
``theta`` are the degrees of freedom, so the filament is exactly inextensible and any
deflection and rotation is allowed (the discrete elastica).  Its energy is the bending
energy ``EI/2 ∫ kappa² ds`` with the curvature at an interior node
``(theta_k - theta_{k-1}) / ds``; the leading edge is either

* ``"clamped"``: its tangent is held at the clamp angle (the root curvature over the
  half segment next to it), or
* ``"hinged"``: pinned, with a torsional spring of stiffness ``hinge_stiffness`` towards
  the clamp angle (0: a free hinge).

Mass ``m`` per unit length is lumped at the nodes (the tip node carries half a segment).
The equations of motion are Lagrange's for the angles,
``M(theta) theta'' = Q(forces) - K theta + b + centripetal(theta, theta')``, integrated
by BDF2 with the bending stiffness (and a surrounding flow's immediate reaction, see
`Filament.step`) implicit and the configuration-dependent terms extrapolated:
second order, and stable for the stiff high bending modes that the lattice step cannot
resolve.

Everything is in consistent units of the caller's choice (the flow solver uses lattice
units); the module needs only numpy (scipy's LAPACK when present): it runs inside the
stand-alone plate FMU too.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

try:  # scipy's LAPACK bindings: small solves without numpy's overhead
    from scipy.linalg.lapack import dgesv as _gesv
    from scipy.linalg.lapack import dposv as _posv
except ImportError:  # pragma: no cover - a stand-alone FMU host without scipy
    def _posv(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        return a, np.linalg.solve(a, b), 0

    def _gesv(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, None, np.ndarray, int]:
        return a, None, np.linalg.solve(a, b), 0

SUPPORTS = ("clamped", "hinged")


class Filament:
    """A planar inextensible elastic filament anchored at its leading node.

    Args:
        length: filament length.
        n_segments: number of rigid segments (nodes ``0..n_segments``).
        bending_stiffness: ``EI``.
        mass_per_length: ``m`` (``rho_s h`` per unit span).
        anchor: position of node 0 (the leading edge), fixed.
        angle: clamp angle in radians (the undeformed tangent, measured from +x).
        support: ``"clamped"`` or ``"hinged"``.
        hinge_stiffness: torsional spring of a hinged leading edge (moment per radian).
    """

    def __init__(self, length: float, n_segments: int, bending_stiffness: float,
                 mass_per_length: float, anchor: tuple[float, float] = (0.0, 0.0),
                 angle: float = 0.0, support: str = "clamped",
                 hinge_stiffness: float = 0.0) -> None:
        if support not in SUPPORTS:
            raise ValueError(f"filament support must be one of {SUPPORTS}, got {support!r}")
        if not (length > 0 and bending_stiffness > 0 and mass_per_length > 0):
            raise ValueError("filament length, stiffness and mass must be positive")
        if int(n_segments) != n_segments or n_segments < 2:
            raise ValueError(f"filament needs at least 2 segments, got {n_segments}")
        if hinge_stiffness < 0:
            raise ValueError(f"hinge stiffness must be >= 0, got {hinge_stiffness}")
        self.length = float(length)
        self.n_segments = n = int(n_segments)
        self.ds = ds = self.length / n
        self.bending_stiffness = float(bending_stiffness)
        self.mass_per_length = float(mass_per_length)
        self.anchor = np.array(anchor, dtype=float)
        self.angle = float(angle)
        self.support = support
        self.hinge_stiffness = float(hinge_stiffness)
        masses = np.full(n, self.mass_per_length * ds)  # nodes 1..n
        masses[-1] *= 0.5
        self.node_masses = masses
        # S[i, j] = mass of the nodes beyond both segments i and j (moved by both angles).
        tail = np.cumsum(masses[::-1])[::-1]  # tail[j] = sum of masses of nodes j+1..n
        self._tail_mass = tail[np.maximum.outer(np.arange(n), np.arange(n))] * ds * ds
        # Bending stiffness matrix K (constant: the energy is quadratic in the angles).
        k = self.bending_stiffness / ds
        K = np.zeros((n, n))
        for i in range(1, n):
            K[i - 1:i + 1, i - 1:i + 1] += k * np.array([[1.0, -1.0], [-1.0, 1.0]])
        root = 2.0 * k if support == "clamped" else self.hinge_stiffness
        K[0, 0] += root
        self.stiffness_matrix = K
        self._root_stiffness = root
        # Gather matrix: lower-triangular ones, node k = anchor + ds * sum_{j<k} t_j.
        self._prefix = np.tril(np.ones((n + 1, n)), -1)
        self._reach_key: np.ndarray | None = None
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, theta: np.ndarray | None = None) -> None:
        """Straight along the clamp angle (or ``theta``), at rest."""
        self.theta = np.full(self.n_segments, self.angle) if theta is None \
            else np.array(theta, dtype=float)
        self.omega = np.zeros(self.n_segments)
        self._previous: tuple[np.ndarray, np.ndarray] | None = None

    def get_state(self) -> dict[str, Any]:
        """Copies of the angles, rates and the previous step (restores bit-exactly)."""
        state = {"theta": self.theta.copy(), "omega": self.omega.copy()}
        if self._previous is not None:
            state["theta_prev"], state["omega_prev"] = (a.copy() for a in self._previous)
        return state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from `get_state`."""
        self.theta = np.array(state["theta"], dtype=float)
        self.omega = np.array(state["omega"], dtype=float)
        if "theta_prev" in state:
            self._previous = (np.array(state["theta_prev"], dtype=float),
                              np.array(state["omega_prev"], dtype=float))
        else:
            self._previous = None

    # ------------------------------------------------------------------ geometry
    def nodes(self, theta: np.ndarray | None = None) -> np.ndarray:
        """Node positions, shape (n_segments + 1, 2); node 0 is the anchor."""
        theta = self.theta if theta is None else theta
        t = np.stack([np.cos(theta), np.sin(theta)], axis=1) * self.ds
        return self.anchor + self._prefix @ t

    def node_velocities(self) -> np.ndarray:
        """Node velocities, shape (n_segments + 1, 2)."""
        v = np.stack([-np.sin(self.theta), np.cos(self.theta)], axis=1) * (self.ds * self.omega
                                                                            )[:, None]
        return self._prefix @ v

    def tip_angle(self) -> float:
        """Tangent angle of the last segment relative to the clamp angle (radians)."""
        return float(self.theta[-1] - self.angle)

    # ------------------------------------------------------------------ mechanics
    def _mass_matrix(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``M``, the matrix ``S_ij sin(theta_j - theta_i)`` of the centripetal terms, and
        ``cos(theta_i - theta_j)``."""
        e = np.exp(1j * theta)
        phase = e[:, None] * e.conj()[None, :]  # exp(i (theta_i - theta_j))
        return self._tail_mass * phase.real, self._tail_mass * -phase.imag, phase.real

    def generalized_forces(self, forces: np.ndarray, theta: np.ndarray | None = None
                           ) -> np.ndarray:
        """``Q_i = sum_{k>i} (d x_k / d theta_i) . F_k`` of nodal forces ``(n+1, 2)``."""
        theta = self.theta if theta is None else theta
        beyond = np.cumsum(forces[:0:-1], axis=0)[::-1]  # beyond[i] = sum_{k>i} F_k
        return self.ds * (-np.sin(theta) * beyond[:, 0] + np.cos(theta) * beyond[:, 1])

    def _elastic(self, theta: np.ndarray) -> np.ndarray:
        """``-dV/dtheta``: the bending (and root) moments."""
        elastic = -(self.stiffness_matrix @ theta)
        elastic[0] += self._root_stiffness * self.angle
        return elastic

    def step(self, dt: float, forces: np.ndarray, damping: np.ndarray | None = None,
             damping_map: np.ndarray | None = None) -> None:
        """Advance by ``dt`` under nodal forces ``(n_segments + 1, 2)`` (node 0's goes to
        the anchor), held over the step, minus ``B^T damping B v`` of the new node
        velocities ``v`` with ``B = damping_map`` (points × nodes, default the identity;
        both components; implicit: a surrounding flow's immediate reaction, which an
        explicit coupling makes unstable for a light or soft filament).
        BDF2 after a first backward-Euler step."""
        K = self.stiffness_matrix
        if self._previous is None:
            theta_star, a, b, h = self.theta, self.theta, self.omega, dt
        else:
            theta_prev, omega_prev = self._previous
            theta_star = 2.0 * self.theta - theta_prev
            a = (4.0 * self.theta - theta_prev) / 3.0
            b = (4.0 * self.omega - omega_prev) / 3.0
            h = 2.0 * dt / 3.0
        omega_star = self.omega if self._previous is None else 2.0 * self.omega - omega_prev
        mass, centripetal, cosines = self._mass_matrix(theta_star)
        load = self.generalized_forces(forces, theta_star) + centripetal @ (omega_star ** 2)
        # theta' = a + h omega',  M (omega' - b) = h (load - K theta' + root - H omega')
        rhs = mass @ b + h * (load + self._elastic(a))
        system = mass + (h * h) * K
        if damping is None:
            _, omega_new, info = _posv(system, rhs)
        else:  # v = J omega with J = prefix * (ds t_j): the generalized damping J^T D J of
            # both components is (P^T D P)_ij ds^2 cos(theta_i - theta_j), P = B prefix
            if damping_map is None:
                reach = self._prefix
            else:
                if self._reach_key is not damping_map:
                    self._reach, self._reach_key = damping_map @ self._prefix, damping_map
                reach = self._reach
            reduced = reach.T @ damping @ reach
            system = system + h * reduced * cosines * (self.ds * self.ds)
            _, _, omega_new, info = _gesv(system, rhs)
        if info != 0:
            raise ValueError(f"filament step: the system matrix is singular (LAPACK info {info})")
        self._previous = (self.theta, self.omega)
        self.theta = a + h * omega_new
        self.omega = omega_new

    def static_solution(self, forces: np.ndarray, tol: float = 1e-12, max_iter: int = 100
                        ) -> np.ndarray:
        """The equilibrium angles under dead nodal ``forces`` (Newton, from the current
        shape); sets and returns ``theta``."""
        theta = self.theta.copy()
        K = self.stiffness_matrix
        beyond = np.cumsum(forces[:0:-1], axis=0)[::-1]  # sum of the forces beyond each
        for _ in range(max_iter):
            residual = self.generalized_forces(forces, theta) + self._elastic(theta)
            dq = -self.ds * (np.cos(theta) * beyond[:, 0] + np.sin(theta) * beyond[:, 1])
            delta = np.linalg.solve(-K + np.diag(dq), -residual)
            step = 1.0
            while step > 1e-4 and np.max(np.abs(step * delta)) > 0.5:  # damp large steps
                step *= 0.5
            theta = theta + step * delta
            if np.max(np.abs(delta)) < tol:
                break
        else:
            raise ValueError("filament static solution did not converge")
        self.theta = theta
        self.omega[:] = 0.0
        self._previous = None
        return theta

    def natural_frequencies(self, count: int = 3) -> np.ndarray:
        """Angular frequencies of the small oscillations about the straight shape."""
        mass, _, _ = self._mass_matrix(np.full(self.n_segments, self.angle))
        values = np.linalg.eigvals(np.linalg.solve(mass, self.stiffness_matrix))
        return np.sort(np.sqrt(np.abs(values.real)))[:count]

    def energy(self) -> float:
        """Kinetic plus bending energy (zero straight at rest along the clamp angle)."""
        mass, _, _ = self._mass_matrix(self.theta)
        kinetic = 0.5 * float(self.omega @ mass @ self.omega)
        d = self.theta - self.angle
        return kinetic + 0.5 * float(d @ self.stiffness_matrix @ d)


def cantilever_frequency_factors() -> tuple[float, ...]:
    """``beta_n L`` of a clamped-free Euler–Bernoulli beam: roots of cos x cosh x = -1."""
    roots = []
    for guess in (1.875, 4.694, 7.855):
        x = guess
        for _ in range(50):
            f = math.cos(x) * math.cosh(x) + 1.0
            df = -math.sin(x) * math.cosh(x) + math.cos(x) * math.sinh(x)
            x -= f / df
        roots.append(x)
    return tuple(roots)

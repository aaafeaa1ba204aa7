"""Admissible steady states of an identified model: the steady-state target calculation
that comes before tracking (Muske & Rawlings 1993), and the feasibility verdict of a target.

A point or a cluster's centroid is not, in general, a state the plant can be held at: a
centroid is an average of states the plant passes through.  `admissible_steady_state`
asks the identified model alone which states it *can* hold with an input inside the
bounds, and returns the one nearest to the requested target::

    min_{x, u} ‖x − x_target‖²   s.t.   f(x, u) = 0,   u_min ≤ u ≤ u_max
                                        [G x ≤ h: x inside the cluster's cell]

``f`` is the model's prediction of the feature rate, ``ẋ = C Θ(A x + b, v(u)) Ξ``, for
a model whose encoding of the features into its latent state is affine, ``z = A x + b``
(the CRM with the ``pinv`` decomposition, SINDYc, DMDc, a bare
[`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics]); for a discrete map it is
the step's change ``C Θ(A x + b, v) Ξ + d − x``.  A steady state of ``f`` is one of the MPC's
discretised prediction too (an RK4 step of a vanishing field is the identity).

For a cluster target the state is also kept inside the cluster's Voronoi cell, a polyhedron in
the normalised feature space the clustering uses (`voronoi_cell`): ``x`` belongs to cell ``k``
exactly when ``2(c_j − c_k)·x_n ≤ ‖c_j‖² − ‖c_k‖²`` for every other centroid ``c_j``, linear in
``x``.

The NLP is small (features + inputs as variables) and solved with IPOPT from several starts (the
target, every centroid, optionally the nearest training samples), each start's input the best of
a grid over the bounds; the verdict keeps the nearest solution that satisfies the constraints.
Pure: numpy in, numpy out (CasADi inside).
"""

from __future__ import annotations

import contextlib
import io
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from crm_cosim.errors import ControllerError
from crm_cosim.model.dynamics import PolynomialDynamics

#: a steady state's feature rate may be this large, relative to ``1 + max |x_s|``
RESIDUAL_TOLERANCE = 1e-6
#: how far outside a bound or a cell (in its own units) a solution may be
CONSTRAINT_TOLERANCE = 1e-7
#: grid points per input of the initial-input search
INPUT_GRID = 21


@dataclass(frozen=True)
class SteadyStateVerdict:
    """Whether a target can be held by the model, and where the nearest state it can hold is
    (what `admissible_steady_state` returns).

    Args:
        feasible: whether the model has a steady state within the input bounds (inside
            the cluster's cell for a cluster target).
        requested: (n_features,) the requested point (a cluster target: its centroid).
        state: (n_features,) the nearest admissible steady state ``x_s`` (``None`` when
            not feasible).
        input: (n_inputs,) its steady input ``u_s`` (``None`` when not feasible).
        distance: ``‖x_s − requested‖`` in the features' own units (``inf`` when not
            feasible).
        cluster: the target cluster (``None`` for a point target).
        solve_time: wall-clock seconds of all the starts' solves together.
        starts: how many starts were solved.
        residual: ``max |f(x_s, u_s)|`` at the returned state (``nan`` when not feasible).
        message: one line in words: ``"point target: nearest admissible steady state
            5.05 away at (-11.4, -6.41, 27.4), u = (-50)"`` or ``"cluster 3: no steady
            state of the model inside its cell within |u| ≤ 5"``.
    """

    feasible: bool
    requested: np.ndarray
    state: np.ndarray | None
    input: np.ndarray | None
    distance: float
    cluster: int | None
    solve_time: float
    starts: int
    residual: float
    message: str

    def to_record(self) -> dict[str, Any]:
        """JSON-friendly dict of this verdict (lists and floats; ``None`` for an
        infinite distance)."""
        return {
            "feasible": bool(self.feasible),
            "requested": [float(v) for v in self.requested],
            "state": None if self.state is None else [float(v) for v in self.state],
            "input": None if self.input is None else [float(v) for v in self.input],
            "distance": float(self.distance) if math.isfinite(self.distance) else None,
            "cluster": None if self.cluster is None else int(self.cluster),
            "solve_time": float(self.solve_time),
            "starts": int(self.starts),
            "residual": float(self.residual) if math.isfinite(self.residual) else None,
            "message": self.message,
        }


def affine_encoding(model: Any, n_features: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A, b)`` with ``model.encode(x) = A x + b`` for every ``x``.

    Args:
        model: a model with ``encode`` (a bare
            [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] has the identity).
        n_features: the number of features.

    Returns:
        ``A`` (n_state, n_features) and ``b`` (n_state,).

    Raises:
        ControllerError: when the encoding is not affine (the ``idw``, ``knn`` and
            ``lasso`` decompositions of the CRM): the steady states are then not a
            polynomial system in ``x``.
    """
    if isinstance(model, PolynomialDynamics) or not hasattr(model, "encode"):
        return np.eye(n_features), np.zeros(n_features)
    low = np.asarray(getattr(model, "feature_min_", np.zeros(n_features)), float).reshape(-1)
    high = np.asarray(getattr(model, "feature_max_", np.ones(n_features)), float).reshape(-1)
    span = np.where(high - low > 0, high - low, 1.0)
    centre = 0.5 * (low + high)

    def encode(x: np.ndarray) -> np.ndarray:
        return np.asarray(model.encode(np.atleast_2d(x)), dtype=float).reshape(len(x), -1)

    probes = centre + np.vstack([np.zeros(n_features), np.diag(span)])
    Z = encode(probes)
    A = ((Z[1:] - Z[0]) / span[:, None]).T
    b = Z[0] - A @ centre
    check = centre + span * np.random.default_rng(0).uniform(-1.0, 1.0, (4, n_features))
    expected = check @ A.T + b
    scale = 1.0 + np.abs(expected).max()
    if not np.allclose(encode(check), expected, rtol=0.0, atol=1e-8 * scale):
        raise ControllerError(
            f"the steady states need an affine encoding of the features; "
            f"{type(model).__name__}'s is not (a CRM with decomposition 'pinv' has one)")
    return A, b


def voronoi_cell(centroids_normalized: np.ndarray, cluster: int,
                 x_min: np.ndarray | None = None, x_range: np.ndarray | None = None,
                 margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The cell of ``cluster`` as ``G x ≤ h`` in original units.

    In the normalised space ``x_n = (x − x_min) / x_range`` the cell is
    ``2(c_j − c_k)·x_n ≤ ‖c_j‖² − ‖c_k‖²`` for every ``j ≠ k``; with ``margin`` the state
    keeps that normalised distance from every face (``margin = 0``: the cell itself).

    Args:
        centroids_normalized: (K, n) the centroids in the clustering's normalised space.
        cluster: the cell's cluster ``k``.
        x_min: (n,) the normalisation's offset (default zeros: no normalisation).
        x_range: (n,) its scale (default ones).
        margin: normalised distance kept from the faces (>= 0).

    Returns:
        ``G`` (K − 1, n) and ``h`` (K − 1,).
    """
    C = np.atleast_2d(np.asarray(centroids_normalized, dtype=float))
    n = C.shape[1]
    x_min = np.zeros(n) if x_min is None else np.asarray(x_min, dtype=float).reshape(n)
    x_range = np.ones(n) if x_range is None else np.asarray(x_range, dtype=float).reshape(n)
    others = np.delete(np.arange(C.shape[0]), cluster)
    difference = C[others] - C[cluster]
    Gn = 2.0 * difference
    hn = np.sum(C[others] ** 2, axis=1) - np.sum(C[cluster] ** 2) \
        - 2.0 * margin * np.linalg.norm(difference, axis=1)
    # x_n = (x - x_min) / x_range  =>  Gn x_n = (Gn / x_range) x - (Gn / x_range) x_min
    G = Gn / x_range
    return G, hn + G @ x_min


def model_cell(model: Any, cluster: int, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The Voronoi cell of a fitted cluster model's ``cluster`` (`voronoi_cell` with the
    model's normalisation: ``centroids_normalized_``, ``x_min_``, ``x_range_``; without
    them, plain distances between ``centroids_``).

    Args:
        model: a fitted cluster model.
        cluster: the cluster index.
        margin: normalised distance kept from the faces.

    Returns:
        ``G`` and ``h`` with the cell ``G x ≤ h`` in original units.
    """
    if hasattr(model, "centroids_normalized_") and hasattr(model, "x_min_"):
        return voronoi_cell(model.centroids_normalized_, cluster, model.x_min_,
                            model.x_range_, margin)
    return voronoi_cell(np.asarray(model.centroids_), cluster, margin=margin)


def _symbolic_monomials(s: ca.SX, exponents: np.ndarray) -> ca.SX:
    terms = []
    for row in np.asarray(exponents, dtype=int):
        term = ca.SX(1.0)
        for i, power in enumerate(row):
            if power:
                term = term * (s[i] if power == 1 else s[i] ** int(power))
        terms.append(term)
    return ca.vertcat(*terms)


def feature_rate(dynamics: PolynomialDynamics, A: np.ndarray, b: np.ndarray, x: ca.SX,
                 u: ca.SX) -> ca.SX:
    """The model's feature rate ``C Θ(A x + b, v(u)) Ξ`` (continuous) or its step's change
    ``C Θ(A x + b, v) Ξ + d − x`` (a discrete map), symbolically.

    Args:
        dynamics: the model's arrays.
        A: (n_state, n_features) the affine encoding's matrix (`affine_encoding`).
        b: (n_state,) its offset.
        x: (n_features,) symbolic features.
        u: (n_inputs,) symbolic inputs.

    Returns:
        (n_features,) the symbolic residual whose zeros are the steady states.
    """
    z = ca.mtimes(ca.DM(A), x) + ca.DM(b)
    v = u * ca.DM(np.asarray(dynamics.input_scale, float)) \
        + ca.DM(np.asarray(dynamics.input_offset, float))
    theta = _symbolic_monomials(ca.vertcat(z, v), dynamics.exponents)
    change = ca.mtimes(ca.DM(np.asarray(dynamics.coefficients, float).T), theta)
    C = ca.DM(np.asarray(dynamics.output_matrix, float))
    if dynamics.dt is None:
        return ca.mtimes(C, change)
    return ca.mtimes(C, change) + ca.DM(np.asarray(dynamics.output_offset, float)) - x


def bounds_text(u_min: np.ndarray, u_max: np.ndarray, names: Sequence[str] = ()) -> str:
    """The input bounds in words: ``|u| ≤ 5``, ``-1 ≤ u ≤ 3``, one per input joined by
    commas.

    Args:
        u_min: (n_inputs,) lower bounds.
        u_max: (n_inputs,) upper bounds.
        names: the inputs' names (default ``u``, or ``u1 … um``).

    Returns:
        The text.
    """
    m = len(u_min)
    names = list(names) if len(names) == m else (["u"] if m == 1 else
                                                 [f"u{i + 1}" for i in range(m)])
    parts = []
    for name, low, high in zip(names, u_min, u_max, strict=True):
        if math.isfinite(low) and low == -high:
            parts.append(f"|{name}| ≤ {high:g}")
        else:
            parts.append(f"{low:g} ≤ {name} ≤ {high:g}")
    return ", ".join(parts)


def _point_text(values: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.3g}" for v in values) + ")"


@dataclass
class _Problem:
    solver: ca.Function
    residual: ca.Function
    n: int
    m: int


def _problem(dynamics: PolynomialDynamics, A: np.ndarray, b: np.ndarray,
             cell: tuple[np.ndarray, np.ndarray] | None, max_iter: int) -> _Problem:
    n, m = A.shape[1], dynamics.n_inputs
    x, u = ca.SX.sym("x", n), ca.SX.sym("u", m)
    target = ca.SX.sym("target", n)
    f = feature_rate(dynamics, A, b, x, u)
    g = [f]
    if cell is not None:
        g.append(ca.mtimes(ca.DM(cell[0]), x))
    nlp = {"x": ca.vertcat(x, u), "p": target, "f": ca.sumsqr(x - target),
           "g": ca.vertcat(*g)}
    options = {"print_time": False, "error_on_fail": False,
               "ipopt": {"print_level": 0, "sb": "yes", "max_iter": int(max_iter),
                         "tol": 1e-10, "constr_viol_tol": 1e-10}}
    solver = ca.nlpsol("steady_state", "ipopt", nlp, options)
    return _Problem(solver, ca.Function("residual", [x, u], [f]), n, m)


def _initial_inputs(dynamics: PolynomialDynamics, A: np.ndarray, b: np.ndarray,
                    X0: np.ndarray, u_min: np.ndarray, u_max: np.ndarray) -> np.ndarray:
    """For each start (rows of ``X0``), the input of a grid over the bounds with the smallest
    feature rate (infinite bounds are searched over ±10; more than two inputs: the bounds'
    midpoint, else zero)."""
    m = len(u_min)
    low = np.where(np.isfinite(u_min), u_min, -10.0)
    high = np.where(np.isfinite(u_max), u_max, 10.0)
    high = np.maximum(high, low)
    if m > 2:
        return np.tile(np.clip(0.5 * (low + high), u_min, u_max), (len(X0), 1))
    axes = [np.linspace(lo, hi, INPUT_GRID) for lo, hi in zip(low, high, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, m)
    C = np.asarray(dynamics.output_matrix, float)
    starts = []
    for x0 in X0:
        z = np.tile(A @ x0 + b, (len(grid), 1))
        with np.errstate(all="ignore"):
            rate = dynamics.rhs(z, grid) @ C.T
            if dynamics.dt is not None:
                rate = rate + dynamics.output_offset - x0
            size = np.nan_to_num(np.sum(rate ** 2, axis=1), nan=np.inf)
        starts.append(grid[int(np.argmin(size))])
    return np.asarray(starts)


def admissible_steady_state(model: Any, target: np.ndarray | Sequence[float],
                            u_min: np.ndarray | Sequence[float] | float,
                            u_max: np.ndarray | Sequence[float] | float, *,
                            cluster: int | None = None, cell_margin: float = 0.0,
                            samples: np.ndarray | None = None, n_samples: int = 5,
                            max_iter: int = 200) -> SteadyStateVerdict:
    """The steady state of the model nearest to ``target`` that an input within the bounds
    holds (inside ``cluster``'s cell when given), and the verdict in one line.

    Args:
        model: a fitted model with ``dynamics()`` and an affine ``encode`` (the CRM with
            ``pinv``, SINDYc, DMDc) or a
            [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] (identity
            encoding).
        target: (n_features,) the requested point (a cluster target: its centroid).
        u_min: lower input bounds (one value, or one per input).
        u_max: upper input bounds.
        cluster: the target cluster: the state must lie in its Voronoi cell
            (`model_cell`; the model must have clusters).
        cell_margin: normalised distance the state keeps from the cell's faces.
        samples: (T, n_features) states to start from as well (e.g. the training data);
            the ``n_samples`` nearest to ``target`` are used.
        n_samples: how many of ``samples`` to start from.
        max_iter: IPOPT's iteration cap per start.

    Returns:
        The [`SteadyStateVerdict`][crm_cosim.control.steady_state.SteadyStateVerdict].

    Raises:
        ControllerError: for a model the steady states cannot be computed for (no
            ``dynamics()``, an encoding that is not affine), a target of the wrong size or
            a cluster the model lacks.
    """
    dynamics = model if isinstance(model, PolynomialDynamics) else model.dynamics()
    n = int(np.asarray(dynamics.output_matrix).shape[0])
    m = dynamics.n_inputs
    target = np.asarray(target, dtype=float).reshape(-1)
    if target.size != n:
        raise ControllerError(f"steady state: the target has {target.size} entries, the model "
                              f"{n} features")
    lower = np.broadcast_to(np.asarray(u_min, dtype=float), (m,)).copy()
    upper = np.broadcast_to(np.asarray(u_max, dtype=float), (m,)).copy()
    A, b = affine_encoding(model, n)
    cell = None
    centroids = np.asarray(getattr(model, "centroids_", np.empty((0, n))), dtype=float)
    if cluster is not None:
        if not 0 <= int(cluster) < len(centroids):
            raise ControllerError(f"steady state: the model has no cluster {cluster}")
        cell = model_cell(model, int(cluster), cell_margin)
    problem = _problem(dynamics, A, b, cell, max_iter)

    starts = [target] + list(centroids)
    if samples is not None and len(samples):
        samples = np.asarray(samples, dtype=float).reshape(-1, n)
        nearest = np.argsort(np.linalg.norm(samples - target, axis=1))[:n_samples]
        starts += list(samples[nearest])
    X0 = np.asarray(starts)
    U0 = _initial_inputs(dynamics, A, b, X0, lower, upper)

    n_g = n + (0 if cell is None else len(cell[1]))
    lbg = np.concatenate([np.zeros(n), np.full(n_g - n, -np.inf)])
    ubg = np.concatenate([np.zeros(n), np.full(0, 0.0) if cell is None else cell[1]])
    lbx = np.concatenate([np.full(n, -np.inf), lower])
    ubx = np.concatenate([np.full(n, np.inf), upper])
    best: tuple[float, np.ndarray, np.ndarray, float] | None = None
    start_time = time.perf_counter()
    for x0, u0 in zip(X0, U0, strict=True):
        with contextlib.redirect_stdout(io.StringIO()), \
                contextlib.redirect_stderr(io.StringIO()):
            try:
                solution = problem.solver(x0=np.concatenate([x0, u0]), p=target, lbx=lbx,
                                          ubx=ubx, lbg=lbg, ubg=ubg)
            except RuntimeError:
                continue
        w = np.asarray(solution["x"], dtype=float).ravel()
        if not np.all(np.isfinite(w)):
            continue
        x, u = w[:n], w[n:]
        found = _admissible(problem, x, u, lower, upper, cell)
        if found is None:
            continue
        distance = float(np.linalg.norm(x - target))
        if best is None or distance < best[0]:
            best = (distance, x, u, found)
    elapsed = time.perf_counter() - start_time

    names = list(getattr(model, "input_names_", ()) or ())
    within = bounds_text(lower, upper, names)
    subject = "point target" if cluster is None else f"cluster {int(cluster)}"
    if best is None:
        where = "" if cluster is None else " inside its cell"
        return SteadyStateVerdict(
            False, target, None, None, math.inf, cluster, elapsed, len(X0), math.nan,
            f"{subject}: no steady state of the model{where} within {within}")
    distance, x, u, residual = best
    away = f"{distance:.3g} away" if cluster is None \
        else f"inside its cell {distance:.3g} away from its centroid"
    return SteadyStateVerdict(
        True, target, x, u, distance, cluster, elapsed, len(X0), residual,
        f"{subject}: nearest admissible steady state {away} at {_point_text(x)}, "
        f"u = {_point_text(u)}")


def _admissible(problem: _Problem, x: np.ndarray, u: np.ndarray, lower: np.ndarray,
                upper: np.ndarray, cell: tuple[np.ndarray, np.ndarray] | None
                ) -> float | None:
    """The residual ``max |f(x, u)|`` when ``(x, u)`` is a steady state within the bounds
    (and the cell), else ``None``."""
    residual = float(np.max(np.abs(np.asarray(problem.residual(x, u), dtype=float))))
    if not residual <= RESIDUAL_TOLERANCE * (1.0 + float(np.max(np.abs(x)))):
        return None
    slack = CONSTRAINT_TOLERANCE * np.maximum(1.0, np.abs(np.concatenate([lower, upper])))
    if np.any(u < lower - slack[: len(u)]) or np.any(u > upper + slack[len(u):]):
        return None
    if cell is not None:
        G, h = cell
        if np.any(G @ x > h + CONSTRAINT_TOLERANCE * (1.0 + np.abs(h))):
            return None
    return residual

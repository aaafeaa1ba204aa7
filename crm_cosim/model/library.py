"""Polynomial libraries: monomial terms, their names, evaluation and QR pruning.

Two prunings give the same kept columns: `qr_prune` factorises the whole library Θ
(the reference), `factored_prune` the small matrix ``R_Φ M`` of a factorisation
``Θ = Φ M`` when every latent variable is a multiple of one of a few base variables (see
its docstring, and the model page for when the two can differ in principle).
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations_with_replacement

import numpy as np
from scipy.linalg import qr


def monomial_exponents(n_variables: int, order: int, include_constant: bool = True
                       ) -> np.ndarray:
    """All monomials of ``n_variables`` up to total degree ``order`` as exponent rows.

    Order: the constant, then degree 1, 2, … with variables in lexicographic order, so
    there are ``C(n_variables + order, order)`` rows (with the constant).
    """
    rows = []
    for degree in range(0 if include_constant else 1, order + 1):
        for combo in combinations_with_replacement(range(n_variables), degree):
            row = np.zeros(n_variables, dtype=int)
            for i in combo:
                row[i] += 1
            rows.append(row)
    return np.array(rows, dtype=int).reshape(-1, n_variables)


def term_names(exponents: np.ndarray, variable_names: Sequence[str]) -> tuple[str, ...]:
    """Readable monomial names such as ``"1"``, ``"x"``, ``"y*u"``, ``"z^2"``."""
    names = []
    for row in np.asarray(exponents, dtype=int):
        parts = [name if p == 1 else f"{name}^{p}"
                 for name, p in zip(variable_names, row, strict=True) if p > 0]
        names.append("*".join(parts) if parts else "1")
    return tuple(names)


def evaluate(exponents: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Θ(S): (T, n_terms) monomials of the variables ``S`` (T, n_variables).

    Built degree by degree (each monomial of degree ``q`` is a monomial of degree ``q-1``
    times one variable), which is much cheaper than general powers for large libraries.
    """
    exponents = np.asarray(exponents, dtype=int)
    S = np.asarray(S, dtype=float)
    cache: dict[tuple[int, ...], np.ndarray] = {(): np.ones(S.shape[0])}

    def column(key: tuple[int, ...]) -> np.ndarray:
        if key not in cache:
            cache[key] = column(key[:-1]) * S[:, key[-1]]
        return cache[key]

    Theta = np.empty((S.shape[0], exponents.shape[0]))
    for j, row in enumerate(exponents):
        Theta[:, j] = column(tuple(np.repeat(np.arange(row.size), row)))
    return Theta


def qr_prune(Theta: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """Indices (ascending) of the linearly independent columns of ``Theta``.

    QR factorisation with column pivoting; the pivots with ``|R_jj| >= tol * |R_11|`` are
    kept (the authors' rule).  Returned in library order for readable models.  Exact
    duplicate columns (many, for decompositions whose weights are shared by all features)
    are dropped before the factorisation; pivoting would never keep both copies anyway.
    """
    distinct = _distinct_columns(Theta)
    return np.sort(distinct[_pivoted_keep(Theta[:, distinct], tol)])


def factored_prune(Z: np.ndarray, source: np.ndarray, scale: np.ndarray,
                   exponents: np.ndarray, tol: float = 1e-10) -> np.ndarray:
    """The columns `qr_prune` keeps of ``Θ = evaluate(exponents, S)``, without Θ.

    For variables ``S[:, j] = scale[j] · Z[:, source[j]]`` (multiples of a few base
    variables ``Z`` (T, r)), each library column is a multiple of one monomial of ``Z``:
    ``Θ_j = c_j Φ_{g(j)}`` with ``Φ`` the library of ``Z`` up to the same degree, i.e.
    ``Θ = Φ M`` with one nonzero ``c_j`` per column of ``M``.  With ``Φ = Q_Φ R_Φ``,
    ``Θ = Q_Φ (R_Φ M)`` and ``Q_Φ`` has orthonormal columns, so the pivoted QR of the small
    ``R_Φ M`` (at most C(r+p, p) rows) has the same pivots and ``R`` as that of Θ in exact
    arithmetic; the same duplicate removal and ``|R_jj| >= tol·|R_11|`` rule are applied
    to it.  Cost: the library of ``Z`` and one small QR instead of a T × C pivoted QR.
    """
    Z = np.asarray(Z, dtype=float)
    exponents = np.asarray(exponents, dtype=int)
    source = np.asarray(source, dtype=int)
    scale = np.asarray(scale, dtype=float)
    onehot = np.zeros((source.size, Z.shape[1]), dtype=int)
    onehot[np.arange(source.size), source] = 1
    base, group = np.unique(exponents @ onehot, axis=0, return_inverse=True)
    coefficient = np.prod(scale[None, :] ** exponents, axis=1)
    R = np.linalg.qr(evaluate(base, Z), mode="r")
    G = R[:, np.ravel(group)] * coefficient
    distinct = _distinct_columns(G)
    return np.sort(distinct[_pivoted_keep(G[:, distinct], tol)])


def _distinct_columns(A: np.ndarray) -> np.ndarray:
    """Ascending indices of the first of each set of bitwise-equal columns of ``A``."""
    first: dict[bytes, int] = {}
    for j in range(A.shape[1]):
        first.setdefault(np.ascontiguousarray(A[:, j]).tobytes(), j)
    return np.array(sorted(first.values()), dtype=int)


def _pivoted_keep(A: np.ndarray, tol: float) -> np.ndarray:
    """Columns of ``A`` whose pivot of the column-pivoted QR has ``|R_jj| >= tol·|R_11|``."""
    R, pivots = qr(A, mode="r", pivoting=True)
    diagonal = np.abs(np.diag(R))
    if diagonal.size == 0 or diagonal[0] == 0.0:
        return np.zeros(0, dtype=int)
    # With fewer rows than columns only min(rows, columns) pivots exist.
    pivots = pivots[: diagonal.size]
    return pivots[diagonal >= tol * diagonal[0]]

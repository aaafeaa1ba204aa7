"""Cluster coefficients ``w_{i,k}``: how a feature vector is written over the centroids.

All strategies return ``W`` of shape (T, n·K), feature-major: column ``i*K + k`` holds
``w_{i,k}`` (feature ``i``, cluster ``k``), and reconstruction is always linear,
``x_i = Σ_k w_{i,k} c_{i,k}``.  They work on normalised features and centroids.

* ``pinv`` — the authors' choice: per feature, ``w_{i,:} = x_i · pinv(c_{i,:})``, the
  minimum-norm solution of ``x_i = Σ_k w_{i,k} c_{i,k}``.  Linear in ``x`` and exact.
* ``idw`` — inverse-distance weights ``w_k ∝ ‖x − c_k‖^{−power}`` (normalised to sum 1),
  shared by all features; smooth, a convex combination, but lossy.
* ``knn`` — inverse-distance weights over the ``n_neighbors`` nearest centroids only (zero
  for the others); local, lossy and discontinuous where the neighbour set changes.
* ``lasso`` — sparse regression of the whole vector onto the centroids,
  ``argmin_w (1/2n)‖x − Cᵀw‖² + α‖w‖₁`` (weights shared by all features); lossy by the
  shrinkage, piecewise smooth.
"""

from __future__ import annotations

import warnings

import numpy as np

STRATEGIES = ("pinv", "idw", "knn", "lasso")


def encode(Xn: np.ndarray, Cn: np.ndarray, strategy: str, *, power: float = 2.0,
           n_neighbors: int = 3, alpha: float = 1e-3) -> np.ndarray:
    """Cluster coefficients (T, n·K) of normalised features ``Xn`` (T, n) over ``Cn`` (K, n)."""
    Xn = np.atleast_2d(np.asarray(Xn, dtype=float))
    if strategy == "pinv":
        return _pinv(Xn, Cn)
    if strategy == "idw":
        weights = _inverse_distance(Xn, Cn, power, n_neighbors=None)
    elif strategy == "knn":
        weights = _inverse_distance(Xn, Cn, power, n_neighbors=n_neighbors)
    elif strategy == "lasso":
        weights = _lasso(Xn, Cn, alpha)
    else:
        raise ValueError(f"unknown decomposition {strategy!r}")
    return np.tile(weights, (1, Cn.shape[1]))


def reconstruction_matrix(Cn: np.ndarray) -> np.ndarray:
    """M (n, n·K) with ``Xn = W @ M.T``: row ``i`` holds ``c_{i,:}`` in block ``i``."""
    K, n = Cn.shape
    M = np.zeros((n, n * K))
    for i in range(n):
        M[i, i * K:(i + 1) * K] = Cn[:, i]
    return M


def is_linear(strategy: str) -> bool:
    """Whether the encoding is a linear map of the normalised features (only ``pinv``)."""
    return strategy == "pinv"


def factors(W: np.ndarray, Xn: np.ndarray, Cn: np.ndarray, strategy: str
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Base variables ``Z`` (T, r) and ``source``, ``scale`` (n·K,) with
    ``W[:, j] = scale[j] · Z[:, source[j]]`` for the coefficients ``W = encode(Xn, Cn, …)``.

    ``pinv``: ``w_{i,k} = x_i · pinv(c_{i,:})_k``, so ``Z`` is the n features.  The other
    strategies share K weights by all features, so ``Z`` is those K weights.
    """
    K, n = Cn.shape
    if strategy == "pinv":
        return Xn, np.repeat(np.arange(n), K), _pinv_inverse(Cn).T.ravel()
    return W[:, :K], np.tile(np.arange(K), n), np.ones(n * K)


def _pinv_inverse(Cn: np.ndarray) -> np.ndarray:
    """(K, n): column ``i`` is pinv of the row vector ``c_{i,:}``, ``c_{i,:}ᵀ / ‖c_{i,:}‖²``
    (zero if the row is zero)."""
    norms = np.sum(Cn**2, axis=0)  # (n,): ‖c_{i,:}‖²
    return np.divide(Cn, norms, out=np.zeros_like(Cn), where=norms > 0)


def _pinv(Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
    inverse = _pinv_inverse(Cn)
    return np.concatenate([Xn[:, [i]] * inverse[:, i] for i in range(Cn.shape[1])], axis=1)


def _inverse_distance(Xn: np.ndarray, Cn: np.ndarray, power: float,
                      n_neighbors: int | None) -> np.ndarray:
    distance = np.sqrt(np.sum((Xn[:, None, :] - Cn[None, :, :]) ** 2, axis=-1))  # (T, K)
    with np.errstate(divide="ignore"):
        weights = distance ** (-power)
    if n_neighbors is not None and n_neighbors < Cn.shape[0]:
        far = np.argsort(distance, axis=1, kind="stable")[:, n_neighbors:]
        np.put_along_axis(weights, far, 0.0, axis=1)
    exact = np.isinf(weights)
    rows = exact.any(axis=1)
    weights[rows] = exact[rows].astype(float)  # a point on a centroid is that centroid
    return weights / weights.sum(axis=1, keepdims=True)


def _lasso(Xn: np.ndarray, Cn: np.ndarray, alpha: float) -> np.ndarray:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.linear_model import Lasso

    # One small Lasso per sample: design Cnᵀ (n × K), target x (n,); sklearn solves all
    # samples at once as independent targets.
    solver = Lasso(alpha=alpha, fit_intercept=False, max_iter=10_000, tol=1e-8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        solver.fit(Cn.T, Xn.T)
    return np.atleast_2d(solver.coef_).reshape(Xn.shape[0], Cn.shape[0])

"""Baselines on the CRM's interface (``fit(X, U, t, X_dot=None)``, ``predict(x0, U, t)``).

* `SINDYc` — sparse identification of nonlinear dynamics with control (Brunton et al. 2016, Kaiser
  et al. 2018): polynomial library of ``[x, u]`` (raw features by default, or min–max normalised),
  STLSQ (any [`Optimizer`][crm_cosim.model.regression.Optimizer]). Continuous time, RK4 prediction.
* `DMDc` — dynamic mode decomposition with control (Proctor et al. 2016): the discrete map ``x_{k+1}
  = A x_k + B u_k`` by least squares on raw features through the SVD of ``[X; U]``, optionally
  truncated (``TruncatedLeastSquares(rank=...)``, or any other optimizer), and an optional constant
  term.
* `CROM` — the Markov cluster-based reduced-order model (Kaiser et al. 2014): ``p^{t+1} = P p^t``
  with the per-sample transition matrix (self-transitions included) and the expectation ``x = Σ_k
  p_k c_k``.  It has no input: ``U`` is accepted and ignored.

SINDYc and DMDc also provide `dynamics` and `encode`, so the MPC can use them.
Every baseline keeps, as the CRM does, the training data's per-feature ``feature_min_`` and
``feature_max_`` (the ranges of ``ClusterMPC(feature_scaling="minmax")``).  All are
[`IdentifiedModel`][crm_cosim.model.base.IdentifiedModel]: scikit-learn estimators with
``to_record``/``from_record``.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from crm_cosim.errors import ModelError
from crm_cosim.model import library as lib
from crm_cosim.model import regression as regr
from crm_cosim.model._checks import as_matrix, inputs_matrix, thread_limit, uniform_step
from crm_cosim.model.analysis import transition_matrix
from crm_cosim.model.base import ClusterModel, IdentifiedModel, check_shapes
from crm_cosim.model.crm import (
    _min_range,
    default_feature_names,
    default_input_names,
    first_visit_order,
)
from crm_cosim.model.differentiation import Differentiation, FiniteDifference
from crm_cosim.model.dynamics import CompiledDynamics, PolynomialDynamics
from crm_cosim.model.regression import Optimizer, TruncatedLeastSquares


class _Baseline(IdentifiedModel):
    """Shared input handling."""

    def _fit_data(self, X, U, t, feature_names=None, input_names=None
                  ) -> tuple[np.ndarray, np.ndarray, float]:
        X = as_matrix("X", X)
        U = inputs_matrix(U, X.shape[0])
        dt = uniform_step(t, X.shape[0])
        feature_names = list(feature_names or default_feature_names(X.shape[1]))
        input_names = list(input_names or default_input_names(U.shape[1]))
        if len(feature_names) != X.shape[1] or len(input_names) != U.shape[1]:
            raise ModelError("feature_names/input_names must have one name per column")
        self.n_features_in_, self.n_inputs_, self.dt_ = X.shape[1], U.shape[1], dt
        self.feature_names_, self.input_names_ = feature_names, input_names
        # the training data's per-feature range (ClusterMPC's feature_scaling="minmax")
        self.feature_min_, self.feature_max_ = X.min(axis=0), X.max(axis=0)
        return X, U, dt

    def _predict_data(self, x0, U, t) -> tuple[np.ndarray, np.ndarray, float]:
        self._check_fitted()
        x0 = as_matrix("x0", np.reshape(np.asarray(x0, dtype=float), (1, -1)),
                       n_columns=self.n_features_in_)[0]
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ModelError(f"t must be 1-D, got shape {t.shape}")
        U = inputs_matrix(U, t.size, self.n_inputs_)
        return x0, U, uniform_step(t, U.shape[0])

    def _check_step(self, dt: float) -> None:
        if not np.isclose(dt, self.dt_, rtol=1e-6, atol=0.0):
            raise ModelError(f"{type(self).__name__} is a discrete model of step {self.dt_:g}; "
                             f"it cannot predict with step {dt:g}")


class _PolynomialBaseline(_Baseline):
    """A fitted [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] with
    identity-like encoding (SINDYc, DMDc)."""

    def encode(self, X: np.ndarray) -> np.ndarray:
        """Latent state of features ``X``: the (normalised) features themselves."""
        self._check_fitted()
        single = np.ndim(X) == 1
        X = as_matrix("X", np.atleast_2d(np.asarray(X, dtype=float)),
                      n_columns=self.n_features_in_)
        Z = (X - self.x_min_) / self.x_range_
        return Z[0] if single else Z

    def _evaluator(self) -> CompiledDynamics:
        if getattr(self, "_compiled", None) is None:
            self._compiled = CompiledDynamics(self.dynamics())
        return self._compiled

    def predict(self, x0: np.ndarray, U: np.ndarray | None, t: np.ndarray) -> np.ndarray:
        """Features (T, n) in original units from ``x0`` at ``t[0]``, input held per step."""
        x0, U, dt = self._predict_data(x0, U, t)
        if self.dynamics().dt is not None:
            self._check_step(dt)
            dt = None
        evaluator = self._evaluator()
        Z = evaluator.simulate(self.encode(x0), U, dt)
        return evaluator.dynamics.output(Z)


class SINDYc(_PolynomialBaseline):
    """SINDy with control: ``ẋ = Θ(x, u) Ξ``, polynomial library with a constant.

    Args:
        poly_order: highest total degree of the library of ``[x, u]``.
        optimizer: the regression: an [`Optimizer`][crm_cosim.model.regression.Optimizer]
            (default ``STLSQ(threshold=0.05)``; ``STLSQ(threshold=0.0)`` or
            ``LeastSquares()`` is least squares), a name (``"stlsq"``, ``"lstsq"``,
            ``"lasso"``, ``"svd"``) or a table.
        normalize: fit on min–max normalised features and inputs instead of raw ones.
        differentiation: how ``ż`` is estimated when ``fit`` gets no ``X_dot``: a
            [`Differentiation`][crm_cosim.model.differentiation.Differentiation] (default
            ``FiniteDifference(order=4)``), a name (``"central4"``, ``"central2"``) or a
            table.
    """

    _RECORD_FIELDS = ("library_terms_", "feature_names_", "input_names_", "dt_", "x_min_",
                      "x_range_", "u_min_", "u_range_", "feature_min_", "feature_max_",
                      "exponents_", "coefficients_")

    def __init__(self, poly_order: int = 2,
                 optimizer: Optimizer | str | Mapping[str, Any] = "stlsq",
                 normalize: bool = False,
                 differentiation: Differentiation | str | Mapping[str, Any] = "central4") -> None:
        self.poly_order = poly_order
        self.optimizer = optimizer
        self.normalize = normalize
        self.differentiation = differentiation

    def _check_params(self) -> None:
        if isinstance(self.poly_order, bool) or not isinstance(self.poly_order, int) \
                or self.poly_order < 1:
            raise ModelError(f"poly_order must be an integer >= 1, got {self.poly_order!r}")
        self.optimizer_ = Optimizer.resolve(self.optimizer)
        self.differentiation_ = Differentiation.resolve(self.differentiation)

    def fit(self, X: np.ndarray, U: np.ndarray | None, t: np.ndarray,
            X_dot: np.ndarray | None = None, *, feature_names: list[str] | None = None,
            input_names: list[str] | None = None) -> SINDYc:
        """Fit from features ``X`` (T, n), inputs ``U`` and uniform times ``t``."""
        self._check_params()
        X, U, dt = self._fit_data(X, U, t, feature_names, input_names)
        if X_dot is not None:
            X_dot = as_matrix("X_dot", X_dot, n_columns=X.shape[1], n_rows=X.shape[0])
        elif X.shape[0] < self.differentiation_.min_samples:
            raise ModelError(f"numerical derivatives need at least "
                             f"{self.differentiation_.min_samples} samples, got {X.shape[0]}")
        self.x_min_, self.x_range_ = _min_range(X, self.normalize)
        self.u_min_, self.u_range_ = _min_range(U, self.normalize)
        Z = (X - self.x_min_) / self.x_range_
        V = (U - self.u_min_) / self.u_range_
        Z_dot = self.differentiation_.differentiate(Z, t) if X_dot is None \
            else X_dot / self.x_range_
        self.exponents_ = lib.monomial_exponents(Z.shape[1] + V.shape[1], self.poly_order)
        names = self.feature_names_ + self.input_names_
        self.library_terms_ = list(lib.term_names(self.exponents_, names))
        Theta = lib.evaluate(self.exponents_, np.concatenate([Z, V], axis=1))
        self.coefficients_ = self.optimizer_.solve(Theta, Z_dot)
        self._compiled = None
        return self

    def _record_params(self) -> dict[str, Any]:
        """``poly_order``, ``threshold``, ``normalize``, ``optimizer`` (the first version's
        flat keys); ``differentiation`` only when not the default."""
        flat = regr.to_flat(self.optimizer_)
        params = {"poly_order": self.poly_order, "threshold": flat["threshold"],
                  "normalize": self.normalize, "optimizer": flat["optimizer"]}
        if self.differentiation_ != FiniteDifference():
            params["differentiation"] = self.differentiation_.to_record()
        return params

    @classmethod
    def _params_from_record(cls, params: dict[str, Any]) -> dict[str, Any]:
        params = dict(params)
        optimizer = regr.from_flat(params.pop("optimizer", "stlsq"),
                                   params.pop("threshold", 0.05))
        differentiation = params.pop("differentiation", "central4")
        return {**params, "optimizer": optimizer,
                "differentiation": differentiation if isinstance(differentiation, str)
                else Differentiation.from_record(differentiation)}

    def _restore(self) -> None:
        self._check_params()
        self.n_features_in_ = len(self.feature_names_)
        self.n_inputs_ = len(self.input_names_)
        _check_polynomial(self, n_state=self.n_features_in_, n_scaled=self.n_inputs_)
        self._compiled = None

    def dynamics(self) -> PolynomialDynamics:
        """``ż = Θ(z, v) Ξ`` with ``z`` the (normalised) features."""
        self._check_fitted()
        return PolynomialDynamics(
            exponents=self.exponents_.copy(), coefficients=self.coefficients_.copy(),
            input_scale=1.0 / self.u_range_, input_offset=-self.u_min_ / self.u_range_,
            output_matrix=np.diag(self.x_range_), output_offset=self.x_min_.copy(),
            dt=None, term_names=tuple(self.library_terms_))

    def equations(self, precision: int = 3) -> list[str]:
        """The fitted right-hand sides as readable strings."""
        self._check_fitted()
        names = self.feature_names_
        out = []
        for i, name in enumerate(names):
            parts = [f"{c:.{precision}g}*{term}" if term != "1" else f"{c:.{precision}g}"
                     for c, term in zip(self.coefficients_[:, i], self.library_terms_,
                                        strict=True) if c != 0.0]
            out.append(f"d{name}/dt = " + (" + ".join(parts) if parts else "0"))
        return out


class DMDc(_PolynomialBaseline):
    """Dynamic mode decomposition with control: ``x_{k+1} = A x_k + B u_k (+ c)``.

    Args:
        optimizer: the regression of ``x_{k+1}`` on ``[x_k, u_k (, 1)]``: an
            [`Optimizer`][crm_cosim.model.regression.Optimizer] (default
            ``TruncatedLeastSquares(rank=None)``, the full-rank SVD; ``rank=r`` truncates
            it, the classic DMDc; ``STLSQ(...)`` gives a sparse map), a name or a table.
        affine: add a constant term ``c`` (not in classic DMDc; off by default).
    """

    _RECORD_FIELDS = ("library_terms_", "feature_names_", "input_names_", "dt_", "x_min_",
                      "x_range_", "feature_min_", "feature_max_", "exponents_",
                      "coefficients_")

    def __init__(self, optimizer: Optimizer | str | Mapping[str, Any] = "svd",
                 affine: bool = False) -> None:
        self.optimizer = optimizer
        self.affine = affine

    def fit(self, X: np.ndarray, U: np.ndarray | None, t: np.ndarray,
            X_dot: np.ndarray | None = None, *, feature_names: list[str] | None = None,
            input_names: list[str] | None = None) -> DMDc:
        """Fit the map from consecutive samples (``X_dot`` is not used by a discrete model)."""
        self.optimizer_ = Optimizer.resolve(self.optimizer)
        X, U, dt = self._fit_data(X, U, t, feature_names, input_names)
        n, m = X.shape[1], U.shape[1]
        Omega = np.concatenate([X[:-1], U[:-1]] + ([np.ones((X.shape[0] - 1, 1))]
                                                   if self.affine else []), axis=1)
        G = self.optimizer_.solve(Omega, X[1:])  # (n + m [+1], n)
        self.x_min_, self.x_range_ = np.zeros(n), np.ones(n)
        rows = [np.eye(n + m, dtype=int)] + ([np.zeros((1, n + m), dtype=int)]
                                             if self.affine else [])
        self.exponents_ = np.concatenate(rows, axis=0)
        self.coefficients_ = G.copy()
        names = self.feature_names_ + self.input_names_
        self.library_terms_ = list(lib.term_names(self.exponents_, names))
        self._set_matrices()
        return self

    def _set_matrices(self) -> None:
        n, m, G = self.n_features_in_, self.n_inputs_, self.coefficients_
        self.A_ = G[:n].T.copy()
        self.B_ = G[n:n + m].T.copy()
        self.c_ = G[n + m].copy() if self.affine else np.zeros(n)
        self._compiled = None

    def _record_params(self) -> dict[str, Any]:
        """``rank`` and ``affine`` (the first version's keys) for the SVD regression, else
        the optimizer's table and ``affine``."""
        if type(self.optimizer_) is TruncatedLeastSquares:
            return {"rank": self.optimizer_.rank, "affine": self.affine}
        return {"optimizer": self.optimizer_.to_record(), "affine": self.affine}

    @classmethod
    def _params_from_record(cls, params: dict[str, Any]) -> dict[str, Any]:
        params = dict(params)
        optimizer = params.pop("optimizer", None)
        rank = params.pop("rank", None)
        return {**params, "optimizer": TruncatedLeastSquares(rank=rank) if optimizer is None
                else Optimizer.from_record(optimizer)}

    def _restore(self) -> None:
        self.optimizer_ = Optimizer.resolve(self.optimizer)
        self.n_features_in_ = len(self.feature_names_)
        self.n_inputs_ = len(self.input_names_)
        _check_polynomial(self, n_state=self.n_features_in_,
                          n_scaled=self.n_inputs_ + int(bool(self.affine)))
        self._set_matrices()

    def dynamics(self) -> PolynomialDynamics:
        """The discrete map ``z⁺ = Θ(z, u) Ξ`` (``dt`` = the sampling step)."""
        self._check_fitted()
        n, m = self.n_features_in_, self.n_inputs_
        return PolynomialDynamics(
            exponents=self.exponents_.copy(), coefficients=self.coefficients_.copy(),
            input_scale=np.ones(m), input_offset=np.zeros(m), output_matrix=np.eye(n),
            output_offset=np.zeros(n), dt=self.dt_, term_names=tuple(self.library_terms_))


class CROM(_Baseline, ClusterModel):
    """Cluster-based reduced-order model: a Markov chain over k-means clusters.

    Args:
        n_clusters, normalize, random_state, n_init: as for the CRM's clustering (same
            min–max normalisation, k-means++, first-visit cluster numbering).
    """

    _RECORD_FIELDS = ("n_clusters", "feature_names_", "input_names_", "dt_", "x_min_",
                      "x_range_", "feature_min_", "feature_max_", "centroids_",
                      "centroids_normalized_", "labels_", "transition_matrix_")

    def __init__(self, n_clusters: int = 10, normalize: bool = True,
                 random_state: int | None = 0, n_init: int = 10) -> None:
        self.n_clusters = n_clusters
        self.normalize = normalize
        self.random_state = random_state
        self.n_init = n_init

    def _restore(self) -> None:
        n, K = len(self.feature_names_), int(self.n_clusters)
        self.n_features_in_, self.n_inputs_ = n, None
        check_shapes(self, {"x_min_": (n,), "x_range_": (n,), "centroids_": (K, n),
                            "centroids_normalized_": (K, n), "transition_matrix_": (K, K),
                            "feature_min_": (n,), "feature_max_": (n,)})

    def fit(self, X: np.ndarray, U: np.ndarray | None, t: np.ndarray,
            X_dot: np.ndarray | None = None, *, feature_names: list[str] | None = None,
            input_names: list[str] | None = None) -> CROM:
        """Cluster ``X`` and count per-sample transitions (``U`` and ``X_dot`` unused)."""
        from sklearn.cluster import KMeans

        X, _, _ = self._fit_data(X, U, t, feature_names, input_names)
        self.n_inputs_ = None  # the Markov model has no input: any U (or None) is accepted
        K = self.n_clusters
        if not isinstance(K, int | np.integer) or K < 1:
            raise ModelError(f"n_clusters must be an integer >= 1, got {K!r}")
        if K > X.shape[0]:
            raise ModelError(f"n_clusters={K} is larger than the number of samples "
                             f"({X.shape[0]})")
        self.x_min_, self.x_range_ = _min_range(X, self.normalize)
        Xn = (X - self.x_min_) / self.x_range_
        with warnings.catch_warnings(), thread_limit(1):
            warnings.simplefilter("ignore")
            km = KMeans(n_clusters=K, init="k-means++", n_init=self.n_init,
                        random_state=self.random_state).fit(Xn)
        order = first_visit_order(km.labels_, K)
        relabel = np.empty(K, dtype=int)
        relabel[order] = np.arange(K)
        self.centroids_normalized_ = km.cluster_centers_[order]
        self.centroids_ = self.x_min_ + self.x_range_ * self.centroids_normalized_
        self.labels_ = relabel[km.labels_]
        self.transition_matrix_ = transition_matrix(self.labels_, K, include_self=True)
        return self

    def assign(self, X: np.ndarray) -> np.ndarray:
        """Nearest-centroid cluster numbers of features ``X`` (T, n)."""
        self._check_fitted()
        X = as_matrix("X", np.atleast_2d(np.asarray(X, dtype=float)),
                      n_columns=self.n_features_in_)
        Xn = (X - self.x_min_) / self.x_range_
        return np.argmin(np.sum((Xn[:, None] - self.centroids_normalized_[None]) ** 2, -1), 1)

    def predict_proba(self, x0: np.ndarray, n_steps: int) -> np.ndarray:
        """State probabilities (n_steps, K) from the cluster of ``x0`` (one-hot start)."""
        self._check_fitted()
        p = np.zeros(self.n_clusters)
        p[int(self.assign(np.asarray(x0, dtype=float))[0])] = 1.0
        out = np.empty((n_steps, self.n_clusters))
        for k in range(n_steps):
            out[k] = p
            p = self.transition_matrix_ @ p
        return out

    def predict(self, x0: np.ndarray, U: np.ndarray | None, t: np.ndarray) -> np.ndarray:
        """Expected features ``Σ_k p_k c_k`` (T, n); the step of ``t`` must be the data's."""
        x0, U, dt = self._predict_data(x0, U, t)
        self._check_step(dt)
        return self.predict_proba(x0, U.shape[0]) @ self.centroids_


def _check_polynomial(model: _PolynomialBaseline, n_state: int, n_scaled: int) -> None:
    """The shapes of a rebuilt polynomial baseline's arrays (``n_scaled`` inputs, a
    constant counted as one)."""
    n_terms = np.shape(model.exponents_)[0]
    check_shapes(model, {"exponents_": (n_terms, n_state + model.n_inputs_),
                         "coefficients_": (n_terms, n_state),
                         "x_min_": (n_state,), "x_range_": (n_state,),
                         "u_min_": (model.n_inputs_,), "u_range_": (model.n_inputs_,),
                         "feature_min_": (n_state,), "feature_max_": (n_state,)})
    if len(model.library_terms_) != n_terms or n_terms < n_scaled:
        raise ModelError("library_terms does not match the number of terms")

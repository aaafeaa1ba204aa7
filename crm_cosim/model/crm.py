"""The cluster regression model (Arya & Nair, Section 2): clusters → coefficients → regression.

Pipeline of :meth:`ClusterRegressionModel.fit`:

1. min–max normalisation of the features and of the inputs (over the training data);
2. k-means (k-means++ seeding, ``n_init`` restarts, seeded) on the normalised features;
   clusters renumbered by first visit in the training sequence (see ``cluster numbering``);
3. cluster coefficients ``W`` (T, n·K) by the chosen decomposition (``pinv`` by default);
4. the polynomial library Θ of ``[W, v]`` (v the normalised input) with a constant, up to
   ``poly_order``, pruned to its linearly independent columns by QR with column pivoting
   (for ``pinv`` of a small factor of Θ by default, ``qr_method``; Θ is then never formed);
5. ``Ẇ`` from the given feature derivatives or by 4th-order finite differences;
6. the regression ``Ẇ = Θ_m Ξ`` (least squares, STLSQ or Lasso with λ = ``threshold``).

Prediction integrates ``Ẇ = Θ_m(W, v) Ξ`` with RK4, input held per step, and maps back with
``x = x_min + x_range ⊙ (reconstruct W)``.  :meth:`dynamics` exposes exactly these arrays
(a :class:`~crm_cosim.model.dynamics.PolynomialDynamics`), and :meth:`predict` integrates
that object, so the controller and the prediction use the same model.

Cluster numbering: k-means labels are arbitrary, so clusters are renumbered 0…K−1 in the
order in which the training trajectory first enters them (cluster 0 holds the first
sample).  The numbering is a function of the data and the partition only (not of k-means'
internal label order); it is 0-based, unlike the paper's 1-based figures.

Why this module is long: the estimator's fit, prediction, encoding, dynamics and its
JSON + npz persistence share its fitted attributes; split, each would need the others'.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crm_cosim.errors import ModelError
from crm_cosim.model import decomposition as decomp
from crm_cosim.model import library as lib
from crm_cosim.model._checks import as_matrix, inputs_matrix, thread_limit, uniform_step
from crm_cosim.model.base import ClusterModel
from crm_cosim.model.dynamics import CompiledDynamics, PolynomialDynamics
from crm_cosim.model.regression import OPTIMIZERS, central_difference, fit_coefficients

if TYPE_CHECKING:  # networkx is imported only when an analysis is asked for
    from crm_cosim.model.analysis import ClusterAnalysis

FORMAT = "crm-cosim/cluster-regression-model"
FORMAT_VERSION = 1
QR_METHODS = ("auto", "factored", "full")


def default_feature_names(n: int) -> list[str]:
    """``x, y, z`` for up to three features, else ``x1 … xn``."""
    return ["x", "y", "z"][:n] if n <= 3 else [f"x{i + 1}" for i in range(n)]


def default_input_names(m: int) -> list[str]:
    """``u`` for one input, else ``u1 … um``."""
    return ["u"] if m == 1 else [f"u{i + 1}" for i in range(m)]


def first_visit_order(labels: np.ndarray, n_clusters: int) -> np.ndarray:
    """Old label of each new cluster number: clusters sorted by first visit in ``labels``."""
    _, first = np.unique(labels, return_index=True)
    visited = np.unique(labels)[np.argsort(first, kind="stable")]
    unvisited = np.setdiff1d(np.arange(n_clusters), visited)
    return np.concatenate([visited, unvisited]).astype(int)


class ClusterRegressionModel(ClusterModel):
    """Cluster regression model of ``ẋ = f(x, u)`` from sampled trajectories.

    Args:
        n_clusters: K, the number of k-means clusters.
        poly_order: highest total degree p of the library of ``[W, u]``.
        threshold: λ of the regression (0: least squares; the STLSQ threshold, the Lasso
            penalty).
        decomposition: ``"pinv"`` (authors), ``"idw"``, ``"knn"`` or ``"lasso"``; see
            :mod:`crm_cosim.model.decomposition`.
        normalize: min–max normalise features and inputs (else use them as they are).
        random_state: seed of k-means.
        n_init: k-means restarts (the best inertia is kept).
        optimizer: ``"stlsq"`` (λ = 0 is least squares), ``"lstsq"`` or ``"lasso"``.
        qr_tol: keep library columns whose QR pivot ``|R_jj| >= qr_tol·|R_11|``.
        qr_method: ``"factored"``: the pivoted QR of the small factor ``R_Φ M`` of
            ``Θ = Φ M`` (:func:`~crm_cosim.model.library.factored_prune`; Θ is never
            formed); ``"full"``: the pivoted QR of the whole library (the reference,
            :func:`~crm_cosim.model.library.qr_prune`); ``"auto"`` (default): factored for
            ``pinv``, whose library has rank ≤ C(n+m+p, p), full for the others (whose
            libraries are rank-deficient with near ties: there the two keep different,
            equally valid columns).  On the reference data both keep the same columns for
            ``pinv``; the model page says when they can differ in principle.
        n_neighbors: number of centroids used by the ``knn`` decomposition.
        idw_power: exponent of the inverse distance in ``idw``/``knn``.
        lasso_alpha: α of the ``lasso`` decomposition.
        max_iter: k-means iterations per restart.
        n_threads: BLAS/OpenMP threads used while fitting (k-means, QR); ``None`` leaves
            the libraries' default.  One thread is faster on a loaded machine and makes
            refits bit-identical.

    Fitted attributes (after :meth:`fit`): ``centroids_`` (K, n) in original units,
    ``centroids_normalized_``, ``labels_`` (T,), ``inertia_``, ``n_library_terms_`` (size of
    Θ before pruning), ``kept_columns_`` (indices into Θ), ``exponents_`` (kept terms,
    n·K + m), ``library_terms_`` (names of the kept terms), ``coefficients_`` Ξ (kept terms,
    n·K), ``latent_names_``, ``feature_names_``, ``input_names_``, ``dt_``,
    ``x_min_``/``x_range_``, ``u_min_``/``u_range_`` (the normalisation),
    ``feature_min_``/``feature_max_`` (n,) (the training data's per-feature minimum and
    maximum in original units, whatever ``normalize``: the ranges
    ``ClusterMPC(feature_scaling="minmax")`` divides the tracking error by),
    ``n_features_in_``, ``n_inputs_``.
    """

    def __init__(self, n_clusters: int = 10, poly_order: int = 2, threshold: float = 0.0,
                 decomposition: str = "pinv", normalize: bool = True,
                 random_state: int | None = 0, n_init: int = 10, optimizer: str = "stlsq",
                 qr_tol: float = 1e-10, n_neighbors: int = 3, idw_power: float = 2.0,
                 lasso_alpha: float = 1e-3, max_iter: int = 300,
                 n_threads: int | None = 1, qr_method: str = "auto") -> None:
        self.n_clusters = n_clusters
        self.poly_order = poly_order
        self.threshold = threshold
        self.decomposition = decomposition
        self.normalize = normalize
        self.random_state = random_state
        self.n_init = n_init
        self.optimizer = optimizer
        self.qr_tol = qr_tol
        self.n_neighbors = n_neighbors
        self.idw_power = idw_power
        self.lasso_alpha = lasso_alpha
        self.max_iter = max_iter
        self.n_threads = n_threads
        self.qr_method = qr_method

    # ------------------------------------------------------------------ parameters
    _PARAMS = ("n_clusters", "poly_order", "threshold", "decomposition", "normalize",
               "random_state", "n_init", "optimizer", "qr_tol", "n_neighbors", "idw_power",
               "lasso_alpha", "max_iter", "n_threads", "qr_method")

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Hyper-parameters (scikit-learn convention)."""
        return {name: getattr(self, name) for name in self._PARAMS}

    def set_params(self, **params: Any) -> ClusterRegressionModel:
        """Set hyper-parameters (scikit-learn convention)."""
        for name, value in params.items():
            if name not in self._PARAMS:
                raise ModelError(f"unknown parameter {name!r} of ClusterRegressionModel")
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"ClusterRegressionModel({args})"

    def _check_params(self) -> None:
        def positive_int(name: str, minimum: int = 1) -> None:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) \
                    or value < minimum:
                raise ModelError(f"{name} must be an integer >= {minimum}, got {value!r}")

        positive_int("n_clusters")
        positive_int("poly_order")
        positive_int("n_init")
        positive_int("n_neighbors")
        positive_int("max_iter")
        if self.decomposition not in decomp.STRATEGIES:
            raise ModelError(f"decomposition must be one of {', '.join(decomp.STRATEGIES)}, "
                             f"got {self.decomposition!r}")
        if self.qr_method not in QR_METHODS:
            raise ModelError(f"qr_method must be one of {', '.join(QR_METHODS)}, "
                             f"got {self.qr_method!r}")
        if self.optimizer not in OPTIMIZERS:
            raise ModelError(f"optimizer must be one of {', '.join(OPTIMIZERS)}, "
                             f"got {self.optimizer!r}")
        for name in ("threshold", "lasso_alpha"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ModelError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (np.isfinite(self.qr_tol) and 0 < self.qr_tol < 1):
            raise ModelError(f"qr_tol must be in (0, 1), got {self.qr_tol!r}")
        if not (np.isfinite(self.idw_power) and self.idw_power > 0):
            raise ModelError(f"idw_power must be > 0, got {self.idw_power!r}")
        if self.n_threads is not None:
            positive_int("n_threads")

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, U: np.ndarray | None, t: np.ndarray,
            X_dot: np.ndarray | None = None, *, feature_names: list[str] | None = None,
            input_names: list[str] | None = None) -> ClusterRegressionModel:
        """Identify the model from features ``X`` (T, n), inputs ``U`` (T,) or (T, m) (or
        ``None`` for an autonomous system), uniform times ``t`` (T,), and optionally the
        feature derivatives ``X_dot`` (T, n) (else 4th-order finite differences)."""
        self._check_params()
        with thread_limit(self.n_threads):
            return self._fit(X, U, t, X_dot, feature_names, input_names)

    def _fit(self, X, U, t, X_dot, feature_names, input_names) -> ClusterRegressionModel:
        from sklearn.cluster import KMeans

        X = as_matrix("X", X)
        T, n = X.shape
        U = inputs_matrix(U, T)
        dt = uniform_step(t, T)
        if X_dot is not None:
            X_dot = as_matrix("X_dot", X_dot, n_columns=n, n_rows=T)
        K = self.n_clusters
        if K > T:
            raise ModelError(f"n_clusters={K} is larger than the number of samples ({T})")
        if X_dot is None and T < 5:
            raise ModelError(f"numerical derivatives need at least 5 samples, got {T}")
        feature_names = list(feature_names or default_feature_names(n))
        input_names = list(input_names or default_input_names(U.shape[1]))
        if len(feature_names) != n or len(input_names) != U.shape[1]:
            raise ModelError("feature_names/input_names must have one name per column")

        self.n_features_in_, self.n_inputs_, self.dt_ = n, U.shape[1], dt
        self.feature_names_, self.input_names_ = feature_names, input_names
        self.feature_min_, self.feature_max_ = X.min(axis=0), X.max(axis=0)
        self.x_min_, self.x_range_ = _min_range(X, self.normalize)
        self.u_min_, self.u_range_ = _min_range(U, self.normalize)
        Xn = (X - self.x_min_) / self.x_range_
        Vn = (U - self.u_min_) / self.u_range_

        n_distinct = np.unique(Xn, axis=0).shape[0]
        if K > n_distinct:
            raise ModelError(f"n_clusters={K} is larger than the number of distinct "
                             f"feature vectors ({n_distinct})")
        kmeans = KMeans(n_clusters=K, init="k-means++", n_init=self.n_init,
                        max_iter=self.max_iter, random_state=self.random_state)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            kmeans.fit(Xn)
        order = first_visit_order(kmeans.labels_, K)
        relabel = np.empty(K, dtype=int)
        relabel[order] = np.arange(K)
        self.centroids_normalized_ = kmeans.cluster_centers_[order].copy()
        self.centroids_ = self.x_min_ + self.x_range_ * self.centroids_normalized_
        self.labels_ = relabel[kmeans.labels_]
        self.inertia_ = float(kmeans.inertia_)
        self._reconstruction = decomp.reconstruction_matrix(self.centroids_normalized_)

        W = self._encode_normalized(Xn)
        if X_dot is None:
            W_dot = central_difference(W, dt)
        else:
            W_dot = self._encode_rate(Xn, X_dot / self.x_range_)

        self.latent_names_ = [f"w_{name}[{k}]" for name in feature_names for k in range(K)]
        full = lib.monomial_exponents(n * K + U.shape[1], self.poly_order)
        self.n_library_terms_ = int(full.shape[0])
        S = np.concatenate([W, Vn], axis=1)
        factored = self.qr_method == "factored" or (self.qr_method == "auto"
                                                    and decomp.is_linear(self.decomposition))
        if not factored:
            self.kept_columns_ = lib.qr_prune(lib.evaluate(full, S), self.qr_tol)
        else:
            Z, source, scale = decomp.factors(W, Xn, self.centroids_normalized_,
                                              self.decomposition)
            m = Vn.shape[1]
            self.kept_columns_ = lib.factored_prune(
                np.concatenate([Z, Vn], axis=1),
                np.concatenate([source, Z.shape[1] + np.arange(m)]),
                np.concatenate([scale, np.ones(m)]), full, self.qr_tol)
        if self.kept_columns_.size == 0:
            raise ModelError("the library has no linearly independent column "
                             "(are the features constant?)")
        self.exponents_ = full[self.kept_columns_]
        self.library_terms_ = list(lib.term_names(self.exponents_,
                                                  self.latent_names_ + input_names))
        # evaluate() builds every column by the same products, so these are bitwise the
        # kept columns of the whole library
        self.coefficients_ = fit_coefficients(lib.evaluate(self.exponents_, S), W_dot,
                                              self.optimizer, self.threshold)
        self._compiled = None
        return self

    # ------------------------------------------------------------------ encoding
    def _check_fitted(self) -> None:
        if not hasattr(self, "coefficients_"):
            raise ModelError("this ClusterRegressionModel is not fitted yet: call fit() "
                             "or load() first")

    def _encode_normalized(self, Xn: np.ndarray) -> np.ndarray:
        return decomp.encode(Xn, self.centroids_normalized_, self.decomposition,
                             power=self.idw_power, n_neighbors=self.n_neighbors,
                             alpha=self.lasso_alpha)

    def _encode_rate(self, Xn: np.ndarray, Xn_dot: np.ndarray) -> np.ndarray:
        """dW/dt along given feature rates: exact for linear encodings, else the
        directional central difference ``(w(x + hẋ) − w(x − hẋ)) / 2h``."""
        if decomp.is_linear(self.decomposition):
            return self._encode_normalized(Xn_dot)
        h = 1e-6
        return (self._encode_normalized(Xn + h * Xn_dot)
                - self._encode_normalized(Xn - h * Xn_dot)) / (2.0 * h)

    def _features(self, X: np.ndarray, name: str = "X") -> tuple[np.ndarray, bool]:
        self._check_fitted()
        single = np.ndim(X) == 1
        X = as_matrix(name, np.atleast_2d(X) if single else X, n_columns=self.n_features_in_)
        return X, single

    def decompose(self, X: np.ndarray) -> np.ndarray:
        """Cluster coefficients W (T, n·K) (or (n·K,) for one vector) of features ``X``."""
        X, single = self._features(X)
        W = self._encode_normalized((X - self.x_min_) / self.x_range_)
        return W[0] if single else W

    def encode(self, X: np.ndarray) -> np.ndarray:
        """Latent state of features ``X``: the cluster coefficients (same as decompose)."""
        return self.decompose(X)

    def reconstruct(self, W: np.ndarray) -> np.ndarray:
        """Features in original units from cluster coefficients W (T, n·K) or (n·K,)."""
        self._check_fitted()
        single = np.ndim(W) == 1
        W = as_matrix("W", np.atleast_2d(W), n_columns=self.coefficients_.shape[1])
        X = self.x_min_ + self.x_range_ * (W @ self._reconstruction.T)
        return X[0] if single else X

    def _nearest(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest centroid of each row (T, n) and its normalised distance."""
        Xn = (X - self.x_min_) / self.x_range_
        d2 = np.sum((Xn[:, None, :] - self.centroids_normalized_[None]) ** 2, axis=-1)
        labels = np.argmin(d2, axis=1)
        return labels, np.sqrt(d2[np.arange(len(X)), labels])

    def assign(self, X: np.ndarray) -> np.ndarray | int:
        """Nearest-centroid cluster number(s) of features ``X`` (normalised distance)."""
        X, single = self._features(X)
        labels, _ = self._nearest(X)
        return int(labels[0]) if single else labels

    def state(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cluster state of each row of ``X`` (T, n): labels (T,), cluster coefficients
        (T, n, K) and the normalised distance to the nearest centroid (T,) (what the log's
        ``/crm/state`` records)."""
        X, _ = self._features(X)
        labels, distance = self._nearest(X)
        W = self.decompose(X).reshape(len(X), X.shape[1], self.n_clusters_)
        return labels, W, distance

    # ------------------------------------------------------------------ dynamics
    def dynamics(self) -> PolynomialDynamics:
        """The fitted coefficient dynamics as arrays for the controller.

        Latent state ``z = W``; input scaling = the min–max normalisation of ``u``; read-out
        ``x = output_matrix @ W + output_offset`` = reconstruction and de-normalisation.
        """
        self._check_fitted()
        return PolynomialDynamics(
            exponents=self.exponents_.copy(),
            coefficients=self.coefficients_.copy(),
            input_scale=1.0 / self.u_range_,
            input_offset=-self.u_min_ / self.u_range_,
            output_matrix=self.x_range_[:, None] * self._reconstruction,
            output_offset=self.x_min_.copy(),
            dt=None,
            term_names=tuple(self.library_terms_),
        )

    def _evaluator(self) -> CompiledDynamics:
        if getattr(self, "_compiled", None) is None:
            self._compiled = CompiledDynamics(self.dynamics())
        return self._compiled

    def derivative(self, W: np.ndarray, u: np.ndarray | float | None = None) -> np.ndarray:
        """``Ẇ = Θ_m(W, v) Ξ`` at coefficients W (n·K,) or (T, n·K) and input(s) u."""
        self._check_fitted()
        single = np.ndim(W) == 1
        W = as_matrix("W", np.atleast_2d(W), n_columns=self.coefficients_.shape[1])
        U = inputs_matrix(None if u is None else np.reshape(u, (W.shape[0], -1)),
                          W.shape[0], self.n_inputs_, name="u")
        D = self._evaluator().dynamics.rhs(W, U)
        return D[0] if single else D

    def predict(self, x0: np.ndarray, U: np.ndarray | None, t: np.ndarray) -> np.ndarray:
        """Features (T, n) in original units predicted from ``x0`` at ``t[0]``.

        RK4 with step ``t[1] − t[0]``; ``U[k]`` (T,) or (T, m) is held over step k (ZOH, as
        in the data); row 0 is the reconstruction of ``x0`` (``x0`` itself for ``pinv``).
        If the model trajectory diverges (overflow), the rows from there on are NaN.
        """
        self._check_fitted()
        x0 = as_matrix("x0", np.reshape(np.asarray(x0, dtype=float), (1, -1)),
                       n_columns=self.n_features_in_)
        t = np.asarray(t, dtype=float)
        if t.ndim != 1:
            raise ModelError(f"t must be 1-D, got shape {t.shape}")
        U = inputs_matrix(U, t.size, self.n_inputs_)
        dt = uniform_step(t, U.shape[0])
        evaluator = self._evaluator()
        Z = evaluator.simulate(self.decompose(x0)[0], U, dt)
        return evaluator.dynamics.output(Z)

    def feature_coefficients(self) -> np.ndarray:
        """Ξ mapped to the features: (kept terms, n), ``ẋ = Θ_m(W, v) @ this`` (original
        units of ``x`` per second; the terms stay those of ``library_terms_``)."""
        self._check_fitted()
        dyn = self._evaluator().dynamics
        return self.coefficients_ @ dyn.output_matrix.T

    def equations(self, precision: int = 3, threshold: float = 0.0) -> list[str]:
        """``dx_i/dt = …`` in the kept library terms, one string per feature (terms with
        ``|coefficient| <= threshold`` left out)."""
        out = []
        for i, name in enumerate(self.feature_names_):
            column = self.feature_coefficients()[:, i]
            parts = [f"{c:+.{precision}g}" + ("" if term == "1" else f"*{term}")
                     for c, term in zip(column, self.library_terms_, strict=True)
                     if abs(c) > threshold]
            out.append(f"d{name}/dt = " + (" ".join(parts) if parts else "0"))
        return out

    def cluster_analysis(self, seed: int = 0) -> ClusterAnalysis:
        """Transition matrix, residence times, betweenness, flippers and communities of the
        training labels (:func:`crm_cosim.model.analysis.analyze_clusters`)."""
        from crm_cosim.model.analysis import analyze_clusters

        self._check_fitted()
        return analyze_clusters(self.labels_, self.n_clusters, seed=seed, dt=self.dt_)

    # ------------------------------------------------------------------ persistence
    _ARRAYS = ("x_min_", "x_range_", "u_min_", "u_range_", "centroids_normalized_",
               "centroids_", "labels_", "kept_columns_", "exponents_", "coefficients_",
               "feature_min_", "feature_max_")
    #: arrays a file written before they existed lacks (the model then has no such attribute)
    _OPTIONAL_ARRAYS = ("feature_min_", "feature_max_")

    def save(self, path: str | Path) -> Path:
        """Write ``<path>.json`` (parameters, names, checksum) and ``<path>.npz`` (arrays).

        Returns the JSON path.  No pickle: :meth:`load` reads plain arrays and JSON.
        """
        self._check_fitted()
        json_path, npz_path = _model_paths(path)
        arrays = {name: np.asarray(getattr(self, name)) for name in self._ARRAYS}
        try:
            np.savez(npz_path, **arrays)
        except OSError as exc:
            raise ModelError(f"{npz_path}: cannot write the model ({exc.strerror or exc})") \
                from None
        meta = {
            "format": FORMAT,
            "version": FORMAT_VERSION,
            "params": {k: v.item() if isinstance(v, np.generic) else v
                       for k, v in self.get_params().items()},
            "dt": self.dt_,
            "n_features": self.n_features_in_,
            "n_inputs": self.n_inputs_,
            "n_library_terms": self.n_library_terms_,
            "inertia": self.inertia_,
            "feature_names": self.feature_names_,
            "input_names": self.input_names_,
            "library_terms": self.library_terms_,
            "arrays": npz_path.name,
            "sha256": _sha256(npz_path),
        }
        try:
            json_path.write_text(json.dumps(meta, indent=2))
        except OSError as exc:
            raise ModelError(f"{json_path}: cannot write the model ({exc.strerror or exc})") \
                from None
        return json_path

    @classmethod
    def load(cls, path: str | Path) -> ClusterRegressionModel:
        """Read a model written by :meth:`save`; a corrupt or tampered file is a ModelError."""
        json_path, npz_path = _model_paths(path)
        try:
            meta = json.loads(json_path.read_text())
        except FileNotFoundError:
            raise ModelError(f"{json_path}: model file not found") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ModelError(f"{json_path}: not a readable model file ({exc})") from None
        try:
            if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                raise ModelError("not a cluster regression model file")
            if meta.get("version") != FORMAT_VERSION:
                raise ModelError(f"unsupported model file version {meta.get('version')!r}")
            npz_path = json_path.with_name(meta["arrays"])
            if not npz_path.is_file():
                raise ModelError(f"array file {npz_path.name} is missing")
            if _sha256(npz_path) != meta["sha256"]:
                raise ModelError(f"array file {npz_path.name} does not match its checksum "
                                 f"(modified or corrupt)")
            model = cls()
            params = dict(meta["params"])
            if "sparsity" in params:  # model files written before the rename
                params["threshold"] = params.pop("sparsity")
            model.set_params(**params)
            model._check_params()
            with np.load(npz_path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in cls._ARRAYS
                          if name in data.files or name not in cls._OPTIONAL_ARRAYS}
            for name, value in arrays.items():
                setattr(model, name, value)
            model.dt_ = float(meta["dt"])
            model.n_features_in_ = int(meta["n_features"])
            model.n_inputs_ = int(meta["n_inputs"])
            model.n_library_terms_ = int(meta["n_library_terms"])
            model.inertia_ = float(meta["inertia"])
            model.feature_names_ = [str(v) for v in meta["feature_names"]]
            model.input_names_ = [str(v) for v in meta["input_names"]]
            model.library_terms_ = [str(v) for v in meta["library_terms"]]
            model._validate_loaded()
        except ModelError as exc:
            raise ModelError(f"{json_path}: {exc}") from None
        except (KeyError, TypeError, ValueError, OSError) as exc:
            raise ModelError(f"{json_path}: invalid model file ({type(exc).__name__}: "
                             f"{exc})") from None
        model.latent_names_ = [f"w_{name}[{k}]" for name in model.feature_names_
                               for k in range(model.n_clusters)]
        model._reconstruction = decomp.reconstruction_matrix(model.centroids_normalized_)
        model._compiled = None
        return model

    def _validate_loaded(self) -> None:
        n, m, K = self.n_features_in_, self.n_inputs_, self.n_clusters
        expected = {"x_min_": (n,), "x_range_": (n,), "u_min_": (m,), "u_range_": (m,),
                    "centroids_normalized_": (K, n), "centroids_": (K, n),
                    "coefficients_": (self.kept_columns_.size, n * K),
                    "exponents_": (self.kept_columns_.size, n * K + m),
                    "feature_min_": (n,), "feature_max_": (n,)}
        for name, shape in expected.items():
            if name in self._OPTIONAL_ARRAYS and not hasattr(self, name):
                continue
            value = getattr(self, name)
            if value.shape != shape:
                raise ModelError(f"array {name} has shape {value.shape}, expected {shape}")
            kind = "iu" if name == "exponents_" else "f"
            if value.dtype.kind not in kind:
                raise ModelError(f"array {name} has dtype {value.dtype}")
            if kind == "f" and not np.all(np.isfinite(value)):
                raise ModelError(f"array {name} contains NaN or Inf")
        if np.any(self.exponents_ < 0) or np.any(self.x_range_ <= 0) \
                or np.any(self.u_range_ <= 0):
            raise ModelError("negative exponents or non-positive normalisation ranges")
        if hasattr(self, "feature_min_") != hasattr(self, "feature_max_") or (
                hasattr(self, "feature_min_") and np.any(self.feature_min_ > self.feature_max_)):
            raise ModelError("feature_min_ and feature_max_ are not a pair of ranges")
        if self.labels_.ndim != 1 or self.labels_.dtype.kind not in "iu" \
                or self.labels_.size and (self.labels_.min() < 0 or self.labels_.max() >= K):
            raise ModelError("array labels_ is not a sequence of cluster numbers")
        if len(self.library_terms_) != self.kept_columns_.size:
            raise ModelError("library_terms does not match the number of kept columns")


def _min_range(A: np.ndarray, normalize: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-column minimum and range (range 1 for constant columns); identity if not
    normalising."""
    if not normalize or A.shape[1] == 0:
        return np.zeros(A.shape[1]), np.ones(A.shape[1])
    low, high = A.min(axis=0), A.max(axis=0)
    span = high - low
    return low, np.where(span > 0, span, 1.0)


def _model_paths(path: str | Path) -> tuple[Path, Path]:
    path = Path(path)
    if path.suffix in (".json", ".npz"):
        path = path.with_suffix("")
    return path.with_name(path.name + ".json"), path.with_name(path.name + ".npz")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()

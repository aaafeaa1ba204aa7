"""The cluster regression model (Arya & Nair, Section 2): clusters → coefficients → regression.

Pipeline of `ClusterRegressionModel.fit`:

1. min–max normalisation of the features and of the inputs (over the training data);
2. k-means (k-means++ seeding, ``n_init`` restarts, seeded) on the normalised features;
   clusters renumbered by first visit in the training sequence (see ``cluster numbering``);
3. cluster coefficients ``W`` (T, n·K) by the ``decomposition`` strategy (`PseudoInverse`,
   ``"pinv"``, by default);
4. the polynomial library Θ of ``[W, v]`` (v the normalised input) with a constant, up to
   ``poly_order``, pruned to its linearly independent columns by QR with column pivoting
   (for ``pinv`` of a small factor of Θ by default, ``qr_method``; Θ is then never formed);
5. ``Ẇ`` from the given feature derivatives, else by the ``differentiation`` strategy
   (4th-order finite differences of ``W`` by default);
6. the regression ``Ẇ = Θ_m Ξ`` by the ``optimizer`` strategy (least squares by default,
   STLSQ, Lasso, ...).

Prediction integrates ``Ẇ = Θ_m(W, v) Ξ`` with RK4, input held per step, and maps back with
``x = x_min + x_range ⊙ (reconstruct W)``.  `dynamics` exposes exactly these arrays
(a [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics]), and `predict` integrates
that object, so the controller and the prediction use the same model.

Cluster numbering: k-means labels are arbitrary, so clusters are renumbered 0…K−1 in the
order in which the training trajectory first enters them (cluster 0 holds the first
sample).  The numbering is a function of the data and the partition only (not of k-means'
internal label order); it is 0-based, unlike the paper's 1-based figures.

The strategies are objects (`strategy`), each with its own
parameters; their names (``"knn"``, ``"stlsq"``, ...) are accepted too and resolved at
``fit`` into the fitted ``decomposition_``, ``optimizer_`` and ``differentiation_``.  The file
format and the log record are in `persistence`.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from crm_cosim.errors import ModelError
from crm_cosim.model import decomposition as decomp
from crm_cosim.model import library as lib
from crm_cosim.model import persistence
from crm_cosim.model import regression as regr
from crm_cosim.model._checks import as_matrix, inputs_matrix, thread_limit, uniform_step
from crm_cosim.model.base import ClusterModel
from crm_cosim.model.decomposition import Decomposition
from crm_cosim.model.differentiation import Differentiation, FiniteDifference
from crm_cosim.model.dynamics import CompiledDynamics, PolynomialDynamics
from crm_cosim.model.regression import Optimizer

if TYPE_CHECKING:  # networkx is imported only when an analysis is asked for
    from crm_cosim.model.analysis import ClusterAnalysis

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
        decomposition: how the cluster coefficients are computed: a
            [`Decomposition`][crm_cosim.model.decomposition.Decomposition] (``PseudoInverse()``,
            ``InverseDistance(power=2.0)``, ``NearestCentroids(n_neighbors=3, power=2.0)``,
            ``SparseCoding(alpha=1e-3)``, or one of your own), its name (``"pinv"``,
            ``"idw"``, ``"knn"``, ``"lasso"``) or its table (``{"kind": "knn",
            "n_neighbors": 5}``).
        optimizer: the regression: an [`Optimizer`][crm_cosim.model.regression.Optimizer]
            (``LeastSquares()``, ``STLSQ(threshold=0.05)``, ``Lasso(alpha=1e-3)``,
            ``TruncatedLeastSquares(rank=None)``, ...), a name (``"lstsq"``, ``"stlsq"``,
            ``"lasso"``, ``"svd"``) or a table.
        differentiation: how ``Ẇ`` is estimated from the coefficient trajectory when ``fit``
            gets no ``X_dot``: a
            [`Differentiation`][crm_cosim.model.differentiation.Differentiation]
            (``FiniteDifference(order=4)``), a name (``"central4"``, ``"central2"``) or a table.
        normalize: min–max normalise features and inputs (else use them as they are).
        random_state: seed of k-means.
        n_init: k-means restarts (the best inertia is kept).
        qr_tol: keep library columns whose QR pivot ``|R_jj| >= qr_tol·|R_11|``.
        qr_method: ``"factored"``: the pivoted QR of the small factor ``R_Φ M`` of
            ``Θ = Φ M`` (`factored_prune`; Θ is never
            formed); ``"full"``: the pivoted QR of the whole library (the reference,
            `qr_prune`); ``"auto"`` (default): factored for
            a linear decomposition (``pinv``), whose library has rank ≤ C(n+m+p, p), full
            for the others (whose libraries are rank-deficient with near ties: there the
            two keep different, equally valid columns).  On the reference data both keep
            the same columns for ``pinv``; the model page says when they can differ in
            principle.
        max_iter: k-means iterations per restart.
        n_threads: BLAS/OpenMP threads used while fitting (k-means, QR); ``None`` leaves
            the libraries' default.  One thread is faster on a loaded machine and makes
            refits bit-identical.

    Hyper-parameters are scikit-learn's: ``get_params``/``set_params`` (nested as
    ``decomposition__n_neighbors``), ``repr`` and ``sklearn.base.clone`` work.

    Fitted attributes (after `fit`): ``decomposition_``, ``optimizer_``,
    ``differentiation_`` (the strategy objects used), ``centroids_`` (K, n) in original units,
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

    _FITTED = "coefficients_"
    _RECORD_FIELDS = ("n_clusters", "n_library_terms_", "library_terms_", "latent_names_",
                      "feature_names_", "input_names_", "dt_", "inertia_", "x_min_",
                      "x_range_", "u_min_", "u_range_", "feature_min_", "feature_max_",
                      "centroids_", "centroids_normalized_", "kept_columns_", "exponents_",
                      "coefficients_")

    def __init__(self, n_clusters: int = 10, poly_order: int = 2,
                 decomposition: Decomposition | str | Mapping[str, Any] = "pinv",
                 optimizer: Optimizer | str | Mapping[str, Any] = "lstsq",
                 differentiation: Differentiation | str | Mapping[str, Any] = "central4",
                 normalize: bool = True, random_state: int | None = 0, n_init: int = 10,
                 qr_tol: float = 1e-10, max_iter: int = 300, n_threads: int | None = 1,
                 qr_method: str = "auto") -> None:
        self.n_clusters = n_clusters
        self.poly_order = poly_order
        self.decomposition = decomposition
        self.optimizer = optimizer
        self.differentiation = differentiation
        self.normalize = normalize
        self.random_state = random_state
        self.n_init = n_init
        self.qr_tol = qr_tol
        self.max_iter = max_iter
        self.n_threads = n_threads
        self.qr_method = qr_method

    # ------------------------------------------------------------------ parameters
    def _check_params(self) -> None:
        """Check the hyper-parameters and resolve the strategies (``decomposition_``,
        ``optimizer_``, ``differentiation_``)."""
        def positive_int(name: str, minimum: int = 1) -> None:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) \
                    or value < minimum:
                raise ModelError(f"{name} must be an integer >= {minimum}, got {value!r}")

        positive_int("n_clusters")
        positive_int("poly_order")
        positive_int("n_init")
        positive_int("max_iter")
        self.decomposition_ = Decomposition.resolve(self.decomposition)
        self.optimizer_ = Optimizer.resolve(self.optimizer)
        self.differentiation_ = Differentiation.resolve(self.differentiation)
        if self.qr_method not in QR_METHODS:
            raise ModelError(f"qr_method must be one of {', '.join(QR_METHODS)}, "
                             f"got {self.qr_method!r}")
        if not (np.isfinite(self.qr_tol) and 0 < self.qr_tol < 1):
            raise ModelError(f"qr_tol must be in (0, 1), got {self.qr_tol!r}")
        if self.n_threads is not None:
            positive_int("n_threads")

    def _record_params(self) -> dict[str, Any]:
        """The hyper-parameters with the first version's flat keys (see
        `persistence`); ``differentiation`` only when not the default."""
        flat = {**decomp.to_flat(self.decomposition_), **regr.to_flat(self.optimizer_)}
        params = {name: flat.get(name, getattr(self, name, None)) for name in (
            "n_clusters", "poly_order", "threshold", "decomposition", "normalize",
            "random_state", "n_init", "optimizer", "qr_tol", "n_neighbors", "idw_power",
            "lasso_alpha", "max_iter", "n_threads", "qr_method")}
        if self.differentiation_ != FiniteDifference():
            params["differentiation"] = self.differentiation_.to_record()
        return {k: v.item() if isinstance(v, np.generic) else v for k, v in params.items()}

    @classmethod
    def _params_from_record(cls, params: dict[str, Any]) -> dict[str, Any]:
        """The ``__init__`` arguments of saved or logged ``params`` (flat keys or tables)."""
        params = dict(params)
        decomposition = decomp.from_flat(params)
        optimizer = regr.from_flat(params.pop("optimizer", "lstsq"),
                                   params.pop("threshold", 0.0))
        for key in ("decomposition", *decomp.FLAT_KEYS):
            params.pop(key, None)
        differentiation = params.pop("differentiation", "central4")
        return {**params, "decomposition": decomposition, "optimizer": optimizer,
                "differentiation": differentiation if isinstance(differentiation, str)
                else Differentiation.from_record(differentiation)}

    # ------------------------------------------------------------------ fitting
    def fit(self, X: np.ndarray, U: np.ndarray | None, t: np.ndarray,
            X_dot: np.ndarray | None = None, *, feature_names: list[str] | None = None,
            input_names: list[str] | None = None) -> ClusterRegressionModel:
        """Identify the model from features ``X`` (T, n), inputs ``U`` (T,) or (T, m) (or
        ``None`` for an autonomous system), uniform times ``t`` (T,), and optionally the
        feature derivatives ``X_dot`` (T, n) (else ``Ẇ`` by the ``differentiation`` strategy)."""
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
        if X_dot is None and T < self.differentiation_.min_samples:
            raise ModelError(f"numerical derivatives need at least "
                             f"{self.differentiation_.min_samples} samples, got {T}")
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
            W_dot = self.differentiation_.differentiate(W, t)
        else:
            W_dot = self.decomposition_.rate(Xn, X_dot / self.x_range_,
                                             self.centroids_normalized_)

        self.latent_names_ = [f"w_{name}[{k}]" for name in feature_names for k in range(K)]
        full = lib.monomial_exponents(n * K + U.shape[1], self.poly_order)
        self.n_library_terms_ = int(full.shape[0])
        S = np.concatenate([W, Vn], axis=1)
        factors = None
        if self.qr_method == "factored" or (self.qr_method == "auto"
                                            and self.decomposition_.is_linear):
            factors = self.decomposition_.factors(W, Xn, self.centroids_normalized_)
            if factors is None and self.qr_method == "factored":
                raise ModelError(f"qr_method='factored': {type(self.decomposition_).__name__}"
                                 f" has no factorisation of its coefficients (use 'full')")
        if factors is None:
            self.kept_columns_ = lib.qr_prune(lib.evaluate(full, S), self.qr_tol)
        else:
            Z, source, scale = factors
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
        self.coefficients_ = self.optimizer_.solve(lib.evaluate(self.exponents_, S), W_dot)
        self._compiled = None
        return self

    # ------------------------------------------------------------------ encoding
    def _check_fitted(self) -> None:
        if not hasattr(self, "coefficients_"):
            raise ModelError("this ClusterRegressionModel is not fitted yet: call fit() "
                             "or load() first")

    def _encode_normalized(self, Xn: np.ndarray) -> np.ndarray:
        return self.decomposition_.encode(np.atleast_2d(np.asarray(Xn, dtype=float)),
                                          self.centroids_normalized_)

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
        training labels
        ([`crm_cosim.model.analysis.analyze_clusters`][crm_cosim.model.analysis.analyze_clusters])."""
        from crm_cosim.model.analysis import analyze_clusters

        self._check_fitted()
        return analyze_clusters(self.labels_, self.n_clusters, seed=seed, dt=self.dt_)

    # ------------------------------------------------------------------ persistence
    def save(self, path: str | Path) -> Path:
        """Write ``<path>.json`` (parameters, names, checksum) and ``<path>.npz`` (arrays).

        Returns the JSON path.  No pickle: `load` reads plain arrays and JSON.
        """
        self._check_fitted()
        return persistence.save(self, path)

    @classmethod
    def load(cls, path: str | Path) -> ClusterRegressionModel:
        """Read a model written by `save`; a corrupt or tampered file is a ModelError."""
        return persistence.load(cls, path)

    def to_record(self) -> dict[str, Any]:
        """The log record (see [`IdentifiedModel`][crm_cosim.model.base.IdentifiedModel]), with the
        model's two files inlined as ``saved`` (what `from_record` reads)."""
        record = super().to_record()
        record["saved"] = persistence.saved_record(self)
        return record

    @classmethod
    def from_record(cls, record: dict[str, Any]) -> ClusterRegressionModel:
        """The model of a `to_record` record, from its ``saved`` files (bit for bit
        the logged model)."""
        try:
            return persistence.from_saved_record(cls, record["saved"])
        except ModelError as error:
            raise ModelError(f"the logged ClusterRegressionModel: {error}") from None
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise ModelError(f"the logged ClusterRegressionModel is incomplete or invalid "
                             f"({type(error).__name__}: {error})") from None

    def _restore(self) -> None:
        self.latent_names_ = [f"w_{name}[{k}]" for name in self.feature_names_
                              for k in range(self.n_clusters)]
        self._reconstruction = decomp.reconstruction_matrix(self.centroids_normalized_)
        self._compiled = None


def _min_range(A: np.ndarray, normalize: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per-column minimum and range (range 1 for constant columns); identity if not
    normalising."""
    if not normalize or A.shape[1] == 0:
        return np.zeros(A.shape[1]), np.ones(A.shape[1])
    low, high = A.min(axis=0), A.max(axis=0)
    span = high - low
    return low, np.where(span > 0, span, 1.0)

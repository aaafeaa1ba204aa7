"""Cluster coefficients ``w_{i,k}``: how a feature vector is written over the centroids.

Every [`Decomposition`][crm_cosim.model.decomposition.Decomposition] returns ``W`` of shape (T,
n·K), feature-major: column ``i*K + k`` holds ``w_{i,k}`` (feature ``i``, cluster ``k``), and
reconstruction is always linear, ``x_i = Σ_k w_{i,k} c_{i,k}``.  They work on normalised features
and centroids.

* `PseudoInverse` (``"pinv"``) — the authors' choice: per feature, ``w_{i,:} = x_i ·
  pinv(c_{i,:})``, the minimum-norm solution of ``x_i = Σ_k w_{i,k} c_{i,k}``.  Linear in ``x`` and
  exact.
* `InverseDistance` (``"idw"``) — weights ``w_k ∝ ‖x − c_k‖^{−power}`` (normalised to sum 1), shared
  by all features; smooth, a convex combination, but lossy.
* `NearestCentroids` (``"knn"``) — inverse-distance weights over the ``n_neighbors`` nearest
  centroids only (zero for the others); local, lossy and discontinuous where the neighbour set
  changes.
* `SparseCoding` (``"lasso"``) — sparse regression of the whole vector onto the centroids,
  ``argmin_w (1/2n)‖x − Cᵀw‖² + α‖w‖₁`` (weights shared by all features); lossy by the shrinkage,
  piecewise smooth.

The last three are `SharedWeights`: K weights per sample, the same for every
feature.  A new decomposition subclasses
[`Decomposition`][crm_cosim.model.decomposition.Decomposition] (``encode``) or `SharedWeights`
(``weights``).
"""

from __future__ import annotations

import warnings
from abc import abstractmethod
from typing import Any, ClassVar

import numpy as np

from crm_cosim.errors import ModelError
from crm_cosim.model.strategy import Strategy


class Decomposition(Strategy):
    """How the cluster coefficients ``W`` (T, n·K) of normalised features are computed.

    Subclasses implement [`encode`][crm_cosim.model.decomposition.Decomposition.encode]; a linear
    one sets ``is_linear = True`` (its coefficient rates are then the encoding of the feature rates,
    and the library can be pruned by a factorisation, see
    [`factors`][crm_cosim.model.decomposition.Decomposition.factors]).
    """

    label: ClassVar[str] = "decomposition"
    #: whether ``encode`` is a linear map of the normalised features
    is_linear: ClassVar[bool] = False

    @abstractmethod
    def encode(self, Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """Cluster coefficients (T, n·K) of normalised features ``Xn`` (T, n) over the
        normalised centroids ``Cn`` (K, n)."""

    def rate(self, Xn: np.ndarray, Xn_dot: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """``dW/dt`` along given feature rates ``Xn_dot``: exact for a linear encoding, else
        the directional central difference ``(w(x + hẋ) − w(x − hẋ)) / 2h``."""
        if self.is_linear:
            return self.encode(Xn_dot, Cn)
        h = 1e-6
        return (self.encode(Xn + h * Xn_dot, Cn) - self.encode(Xn - h * Xn_dot, Cn)) / (2.0 * h)

    def factors(self, W: np.ndarray, Xn: np.ndarray, Cn: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Base variables ``Z`` (T, r) and ``source``, ``scale`` (n·K,) with
        ``W[:, j] = scale[j] · Z[:, source[j]]``, for the factored library pruning
        (`factored_prune`); ``None`` when there is no such
        factorisation (the whole library is then pruned)."""
        return None


class PseudoInverse(Decomposition):
    """``w_{i,:} = x_i · pinv(c_{i,:})`` per feature: the authors' exact, linear choice."""

    kind = "pinv"
    is_linear = True

    def encode(self, Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """Per feature, ``x_i`` times the pseudo-inverse of the centroids' row ``c_{i,:}``."""
        inverse = _pinv_inverse(Cn)
        return np.concatenate([Xn[:, [i]] * inverse[:, i] for i in range(Cn.shape[1])],
                              axis=1)

    def factors(self, W: np.ndarray, Xn: np.ndarray, Cn: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``w_{i,k} = x_i · pinv(c_{i,:})_k``: the base variables are the n features."""
        K, n = Cn.shape
        return Xn, np.repeat(np.arange(n), K), _pinv_inverse(Cn).T.ravel()


class SharedWeights(Decomposition):
    """A decomposition with K weights per sample shared by all features (``w_{i,k} = w_k``);
    subclasses implement `weights`."""

    @abstractmethod
    def weights(self, Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """The K weights (T, K) of each row of ``Xn`` (T, n) over ``Cn`` (K, n)."""

    def encode(self, Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """The weights repeated for every feature (T, n·K)."""
        return np.tile(self.weights(Xn, Cn), (1, Cn.shape[1]))

    def factors(self, W: np.ndarray, Xn: np.ndarray, Cn: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The base variables are the K shared weights."""
        K, n = Cn.shape
        return W[:, :K], np.tile(np.arange(K), n), np.ones(n * K)


class InverseDistance(SharedWeights):
    """Inverse-distance weights ``w_k ∝ ‖x − c_k‖^{−power}``, normalised to sum 1.

    Args:
        power: exponent of the inverse distance (> 0).
    """

    kind = "idw"

    def __init__(self, power: float = 2.0) -> None:
        self.power = power

    def check(self) -> None:
        """``power`` must be a finite number > 0."""
        _check_power(self.power)

    def weights(self, Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """Inverse-distance weights over every centroid."""
        return _inverse_distance(Xn, Cn, self.power, n_neighbors=None)


class NearestCentroids(SharedWeights):
    """Inverse-distance weights over the ``n_neighbors`` nearest centroids, 0 elsewhere.

    Args:
        n_neighbors: how many centroids carry weight (an integer >= 1).
        power: exponent of the inverse distance (> 0).
    """

    kind = "knn"

    def __init__(self, n_neighbors: int = 3, power: float = 2.0) -> None:
        self.n_neighbors = n_neighbors
        self.power = power

    def check(self) -> None:
        """``n_neighbors`` an integer >= 1, ``power`` a finite number > 0."""
        value = self.n_neighbors
        if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
            raise ModelError(f"n_neighbors must be an integer >= 1, got {value!r}")
        _check_power(self.power)

    def weights(self, Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """Inverse-distance weights over the nearest centroids."""
        return _inverse_distance(Xn, Cn, self.power, n_neighbors=self.n_neighbors)


class SparseCoding(SharedWeights):
    """Sparse weights: ``argmin_w (1/2n)‖x − Cᵀw‖² + α‖w‖₁`` per sample (scikit-learn's
    coordinate-descent Lasso, all samples at once).

    Args:
        alpha: the L1 penalty α (a finite number >= 0).
    """

    kind = "lasso"

    def __init__(self, alpha: float = 1e-3) -> None:
        self.alpha = alpha

    def check(self) -> None:
        """``alpha`` must be a finite number >= 0."""
        if not np.isfinite(self.alpha) or self.alpha < 0:
            raise ModelError(f"alpha must be a finite number >= 0, got {self.alpha!r}")

    def weights(self, Xn: np.ndarray, Cn: np.ndarray) -> np.ndarray:
        """One small Lasso per sample: design ``Cnᵀ`` (n × K), target ``x`` (n,)."""
        from sklearn.exceptions import ConvergenceWarning
        from sklearn.linear_model import Lasso

        # scikit-learn solves all samples at once as independent targets
        solver = Lasso(alpha=self.alpha, fit_intercept=False, max_iter=10_000, tol=1e-8)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            solver.fit(Cn.T, Xn.T)
        return np.atleast_2d(solver.coef_).reshape(Xn.shape[0], Cn.shape[0])


def reconstruction_matrix(Cn: np.ndarray) -> np.ndarray:
    """M (n, n·K) with ``Xn = W @ M.T``: row ``i`` holds ``c_{i,:}`` in block ``i``."""
    K, n = Cn.shape
    M = np.zeros((n, n * K))
    for i in range(n):
        M[i, i * K:(i + 1) * K] = Cn[:, i]
    return M


# ---------------------------------------------------------------------- the flat keys
#: the flat keys of model files and ``/model`` records (written before decompositions were
#: objects): key -> (parameter, default)
FLAT_KEYS = {"n_neighbors": ("n_neighbors", 3), "idw_power": ("power", 2.0),
             "lasso_alpha": ("alpha", 1e-3)}
_FLAT_MEMBERS = (PseudoInverse, InverseDistance, NearestCentroids, SparseCoding)


def to_flat(decomposition: Decomposition) -> dict[str, Any]:
    """``decomposition`` and the flat keys of the record: the name when a built-in member
    is fully named so, else its table (the flat keys then at their defaults)."""
    flat: dict[str, Any] = {"decomposition": decomposition.to_record()}
    if type(decomposition) in _FLAT_MEMBERS:
        flat["decomposition"] = decomposition.kind
    for key, (name, default) in FLAT_KEYS.items():
        value = getattr(decomposition, name, default) \
            if type(decomposition) in _FLAT_MEMBERS else default
        flat[key] = value.item() if isinstance(value, np.generic) else value
    return flat


def from_flat(params: dict[str, Any]) -> Decomposition | str:
    """The decomposition of a record's ``params`` (a table, or a name with flat keys)."""
    value = params.get("decomposition", "pinv")
    if not isinstance(value, str):
        return Decomposition.from_record(value)
    member = Decomposition.from_name(value)
    wanted = member.get_params(deep=False)
    return member.set_params(**{name: params[key] for key, (name, _) in FLAT_KEYS.items()
                                if name in wanted and key in params})


# ---------------------------------------------------------------------- the arithmetic
def _check_power(power: float) -> None:
    if not (np.isfinite(power) and power > 0):
        raise ModelError(f"power must be > 0, got {power!r}")


def _pinv_inverse(Cn: np.ndarray) -> np.ndarray:
    """(K, n): column ``i`` is pinv of the row vector ``c_{i,:}``, ``c_{i,:}ᵀ / ‖c_{i,:}‖²``
    (zero if the row is zero)."""
    norms = np.sum(Cn**2, axis=0)  # (n,): ‖c_{i,:}‖²
    return np.divide(Cn, norms, out=np.zeros_like(Cn), where=norms > 0)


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

"""Choosing the number of clusters K (paper Appendix B1): the F-test ratio and the BIC.

Both are computed on min–max normalised features (as the model clusters them), with the same
k-means settings as [`ClusterRegressionModel`][crm_cosim.model.ClusterRegressionModel].

* ``J_i/J_T``: inter-cluster variance ``J_i = (1/N) Σ_k N_k ‖c_k − c̄‖²`` over the total
  variance ``J_T = (1/N) Σ_m ‖q_m − c̄‖²`` (= ``J_i + J_w``); it rises towards 1 with K.
* BIC (larger is better, the paper's sign): ``Σ_k −½ N_k log|Σ_k| − ½ log(N) · K(n + ½n(n+1))``.
  The paper writes the penalty as ``M K (n + ½n(n+1))`` with M "the number of
  measurements"; taken literally it swamps the likelihood, so the Schwarz factor ``½ log N``
  is used here.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass

import numpy as np

from crm_cosim.errors import ModelError
from crm_cosim.model._checks import as_matrix, thread_limit


@dataclass(frozen=True)
class ClusterSelection:
    """The K-selection curves: ``f_ratio[i]`` and ``bic[i]`` belong to ``n_clusters[i]``."""

    n_clusters: list[int]
    f_ratio: list[float]
    bic: list[float]
    inertia: list[float]

    def to_dict(self) -> dict:
        """A JSON-serialisable dict."""
        return asdict(self)


def _normalized(X: np.ndarray, normalize: bool) -> np.ndarray:
    X = as_matrix("X", X)
    if not normalize:
        return X
    span = X.max(axis=0) - X.min(axis=0)
    return (X - X.min(axis=0)) / np.where(span > 0, span, 1.0)


def _kmeans(Xn: np.ndarray, K: int, random_state: int | None, n_init: int):
    from sklearn.cluster import KMeans

    if K > Xn.shape[0]:
        raise ModelError(f"n_clusters={K} is larger than the number of samples ({Xn.shape[0]})")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return KMeans(n_clusters=K, init="k-means++", n_init=n_init,
                      random_state=random_state).fit(Xn)


def f_ratio(Xn: np.ndarray, labels: np.ndarray, centroids: np.ndarray) -> float:
    """``J_i / J_T`` of a partition of the (normalised) data ``Xn``."""
    return _f_ratio(*_mean_and_total(Xn), Xn.shape[0], labels, centroids)


def _mean_and_total(Xn: np.ndarray) -> tuple[np.ndarray, float]:
    """The mean ``c̄`` and the total variance ``J_T`` (the same for every partition)."""
    mean = Xn.mean(axis=0)
    return mean, float(np.mean(np.sum((Xn - mean) ** 2, axis=1)))


def _f_ratio(mean: np.ndarray, total: float, N: int, labels: np.ndarray,
             centroids: np.ndarray) -> float:
    sizes = np.bincount(labels, minlength=centroids.shape[0])
    inter = np.sum(sizes * np.sum((centroids - mean) ** 2, axis=1)) / N
    return float(inter / total) if total > 0 else 1.0


def bic(Xn: np.ndarray, labels: np.ndarray, n_clusters: int) -> float:
    """BIC of a partition (paper's form with the Schwarz penalty; larger is better)."""
    N, n = Xn.shape
    loglik = 0.0
    for k in range(n_clusters):
        members = Xn[labels == k]
        if members.shape[0] <= n:
            continue  # too few points for a covariance: no likelihood contribution
        sign, logdet = np.linalg.slogdet(np.cov(members, rowvar=False).reshape(n, n))
        if sign > 0:
            loglik += -0.5 * members.shape[0] * logdet
    return float(loglik - 0.5 * np.log(N) * n_clusters * (n + 0.5 * n * (n + 1)))


def cluster_selection(X: np.ndarray, k_values: range | list[int] = range(2, 21),
                      normalize: bool = True, random_state: int | None = 0,
                      n_init: int = 10, n_threads: int | None = 1) -> ClusterSelection:
    """``J_i/J_T``, BIC and inertia for each K in ``k_values`` (``n_threads`` as for the
    model).

    Each K runs its own seeded k-means, exactly as a model fitted at that K would (so the
    curve is the models'); what does not depend on K (the normalisation, the mean and
    total variance, the thread limit) is done once.
    """
    Xn = _normalized(X, normalize)
    ks = [int(k) for k in k_values]
    if not ks or min(ks) < 1:
        raise ModelError("k_values must be a non-empty list of integers >= 1")
    mean, total = _mean_and_total(Xn)
    ratios, bics, inertias = [], [], []
    with thread_limit(n_threads):
        for K in ks:
            km = _kmeans(Xn, K, random_state, n_init)
            ratios.append(_f_ratio(mean, total, Xn.shape[0], km.labels_, km.cluster_centers_))
            bics.append(bic(Xn, km.labels_, K))
            inertias.append(float(km.inertia_))
    return ClusterSelection(ks, ratios, bics, inertias)


def pick_n_clusters(selection: ClusterSelection, rule: str = "elbow",
                    threshold: float = 0.9, min_gain: float = 0.01) -> int:
    """K from a `ClusterSelection`.

    * ``"elbow"`` (default): the smallest K after which one more cluster raises ``J_i/J_T``
      by less than ``min_gain`` (0.01 → K = 10 on the Lorenz reference data, where
      ``J_i/J_T`` = 0.894 at K = 10 and 0.904 at K = 11); needs consecutive K values.
    * ``"threshold"``: the smallest K with ``J_i/J_T >= threshold`` (the largest K tried if
      none reaches it).  Taken literally, 0.9 gives K = 11 on the Lorenz data.
    * ``"bic"``: the K of largest BIC.
    """
    ks, ratios = np.asarray(selection.n_clusters), np.asarray(selection.f_ratio)
    if rule == "threshold":
        above = np.nonzero(ratios >= threshold)[0]
        return int(ks[above[0]] if above.size else ks[-1])
    if rule == "elbow":
        if ks.size < 2 or np.any(np.diff(ks) != 1):
            raise ModelError("the elbow rule needs at least 2 consecutive values of K")
        small = np.nonzero(np.diff(ratios) < min_gain)[0]
        return int(ks[small[0]] if small.size else ks[-1])
    if rule == "bic":
        return int(ks[np.argmax(selection.bic)])
    raise ModelError(f"rule must be 'threshold', 'elbow' or 'bic', got {rule!r}")

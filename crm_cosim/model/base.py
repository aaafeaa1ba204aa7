"""What the models have in common, so callers ask a type instead of probing attributes."""

from __future__ import annotations

from typing import Any

import numpy as np


class ClusterModel:
    """Base of the models that cluster the feature space (the CRM and the Markov CROM).

    A fitted cluster model has ``centroids_`` (K, n) in original units, ``labels_`` and
    ``assign(X)`` (the nearest centroid of each row); callers test
    ``isinstance(model, ClusterModel)`` (or :func:`is_cluster_model`) instead of probing
    for ``centroids_``.
    """

    centroids_: np.ndarray

    def assign(self, X: np.ndarray) -> np.ndarray:  # pragma: no cover - overridden
        """Cluster label (nearest centroid) of each row of ``X``."""
        raise NotImplementedError

    @property
    def n_clusters_(self) -> int:
        """The number of clusters K of the fitted model."""
        return int(np.asarray(self.centroids_).shape[0])


def is_cluster_model(model: Any) -> bool:
    """Whether ``model`` is a fitted cluster model."""
    return isinstance(model, ClusterModel) and hasattr(model, "centroids_")

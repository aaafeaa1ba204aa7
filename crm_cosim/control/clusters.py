"""What cluster-based targets need from a fitted model: its clusters as a
`ClusterMap` (centroids, assignment, transitions, communities, flippers, feature
names), and the lobes of the cluster graph (a community toured in the flow's direction).

Cluster indices are the model's labels (``labels_`` / ``assign``), 0-based.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crm_cosim.errors import ControllerError


@dataclass
class ClusterMap:
    """What cluster-based targets need from a fitted model.

    Attributes:
        centroids: (K, n_features) centroids in original units.
        assign: maps a feature vector (n_features,) to its cluster index (the model's own
            assignment, which may use normalised distances).
        transitions: optional (K, K) matrix ``P[i, j]`` = probability of going from cluster
            ``j`` to cluster ``i`` (paper convention).
        communities: optional partition of the clusters (lists of cluster indices).
        flippers: optional flipper clusters (connecting communities).
        feature_names: optional names of the features, for `FeatureGoalTarget`.
    """

    centroids: np.ndarray
    assign: Callable[[np.ndarray], int] | None = None
    transitions: np.ndarray | None = None
    communities: list[list[int]] | None = None
    flippers: list[int] | None = None
    feature_names: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        self.centroids = np.atleast_2d(np.asarray(self.centroids, dtype=float))
        if self.assign is None:
            centroids = self.centroids

            def nearest(x: np.ndarray) -> int:
                return int(np.argmin(np.linalg.norm(centroids - np.asarray(x), axis=1)))

            self.assign = nearest
        if self.transitions is not None:
            self.transitions = np.asarray(self.transitions, dtype=float)
        if self.communities is not None:
            self.communities = [sorted(int(c) for c in group) for group in self.communities]
        if self.flippers is not None:
            self.flippers = [int(c) for c in self.flippers]

    @property
    def n_clusters(self) -> int:
        """Number of clusters K."""
        return int(self.centroids.shape[0])

    def check_cluster(self, cluster: Any, what: str = "target cluster") -> int:
        """``cluster`` as an int in ``[0, K)``, else a
        [`ControllerError`][crm_cosim.errors.ControllerError]."""
        if isinstance(cluster, bool) or not isinstance(cluster, int | np.integer):
            raise ControllerError(f"{what} must be an integer cluster index, got {cluster!r}")
        if not 0 <= int(cluster) < self.n_clusters:
            raise ControllerError(
                f"unknown {what} {cluster}: the model has clusters 0..{self.n_clusters - 1}"
            )
        return int(cluster)

    def feature_index(self, feature: int | str) -> int:
        """Column index of a feature given by index or name (``var``, or ``plant.var`` as
        a scenario names a plant variable, or the index as text)."""
        n = self.centroids.shape[1]
        if isinstance(feature, str):
            if feature in self.feature_names:
                return self.feature_names.index(feature)
            short = feature.split(".", 1)[-1]
            if short in self.feature_names:
                return self.feature_names.index(short)
            if feature.isdigit():
                feature = int(feature)
            else:
                known = ", ".join(self.feature_names) or f"indices 0..{n - 1}"
                raise ControllerError(f"unknown feature {feature!r} (known: {known})")
        if not 0 <= int(feature) < n:
            raise ControllerError(f"feature index {feature} out of range 0..{n - 1}")
        return int(feature)

    @classmethod
    def from_model(cls, model: Any, analysis: Any = None,
                   feature_names: Sequence[str] = ()) -> ClusterMap:
        """Build from a fitted cluster model (``centroids_``, ``assign``) and optionally its
        cluster analysis (an object with ``transition_matrix``/``communities``/``flippers``
        attributes or such a dict)."""
        from crm_cosim.model.base import is_cluster_model  # the models: only when used

        if not is_cluster_model(model):
            raise ControllerError(
                f"{type(model).__name__} has no clusters (centroids_): cluster targets need "
                "a fitted cluster regression model"
            )

        def assign(x: np.ndarray) -> int:
            labels = np.asarray(model.assign(np.atleast_2d(np.asarray(x, dtype=float))))
            return int(labels.ravel()[0])

        def get(name: str) -> Any:
            for key in (name, name + "_"):
                if isinstance(analysis, dict) and key in analysis:
                    return analysis[key]
                if analysis is not None and hasattr(analysis, key):
                    return getattr(analysis, key)
            return None

        transitions = get("transition_matrix")
        if transitions is None:
            transitions = get("transitions")
        communities = get("communities")
        flippers = get("flippers")
        if flippers is None:
            flippers = get("flipper_clusters")
        names = tuple(feature_names) or tuple(getattr(model, "feature_names_", ()) or ())
        return cls(np.asarray(model.centroids_), assign,
                   None if transitions is None else np.asarray(transitions),
                   None if communities is None else [list(c) for c in communities],
                   None if flippers is None else list(flippers), names)



def lobe_tour(clusters: ClusterMap, community: Sequence[int]) -> list[int]:
    """Order a community's clusters as a tour around it.

    Clusters are sorted by angle around the community's mean in the plane of its two
    leading principal directions; the direction of travel is the one the transition
    matrix favours (if known).
    """
    members = list(community)
    if len(members) <= 2:
        return members
    points = clusters.centroids[members]
    centred = points - points.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    plane = centred @ vt[:2].T
    order = [members[i] for i in np.argsort(np.arctan2(plane[:, 1], plane[:, 0]))]
    P = clusters.transitions
    if P is not None:
        forward = sum(P[order[(i + 1) % len(order)], order[i]] for i in range(len(order)))
        backward = sum(P[order[i], order[(i + 1) % len(order)]] for i in range(len(order)))
        if backward > forward:
            order = order[::-1]
    return order


def lobe_members(clusters: ClusterMap, lobe: str | int, feature: int | str = 0,
                 include_flippers: bool = False) -> list[int]:
    """The clusters of one lobe: a community of the cluster analysis.

    ``lobe`` is ``"left"``/``"right"`` — of the communities that are not made of flippers
    only, the one whose centroids have the lowest / highest mean of ``feature`` — or a
    community index.  Flipper clusters are left out unless ``include_flippers``.
    """
    if not clusters.communities:
        raise ControllerError(
            "LobeTarget needs the model's cluster communities (cluster analysis)")
    communities = clusters.communities
    flippers = set(clusters.flippers or ())
    if isinstance(lobe, str):
        column = clusters.feature_index(feature)
        candidates = [c for c in communities if not set(c) <= flippers] or communities
        means = [clusters.centroids[c, column].mean() for c in candidates]
        chosen = candidates[int(np.argmin(means) if lobe == "left" else np.argmax(means))]
    else:
        if not 0 <= int(lobe) < len(communities):
            raise ControllerError(
                f"LobeTarget: unknown community {lobe}: the model has communities "
                f"0..{len(communities) - 1}")
        chosen = communities[int(lobe)]
    members = [c for c in chosen if include_flippers or c not in flippers]
    if not members:
        raise ControllerError(f"LobeTarget: lobe {lobe!r} has no non-flipper clusters")
    return members


def lobe_center(clusters: ClusterMap | None, lobe: str | int, feature: int | str = 0) -> int:
    """The (non-flipper) cluster of a lobe nearest to the mean of the lobe's centroids."""
    if clusters is None:
        raise ControllerError("lobe targets need the model's cluster communities")
    members = lobe_members(clusters, lobe, feature)
    points = clusters.centroids[members]
    return int(members[int(np.argmin(np.linalg.norm(points - points.mean(axis=0), axis=1)))])


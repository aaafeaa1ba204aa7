"""Control targets: what the MPC steers to, and when (paper Section 3.1, Appendix D5–D6).

A target turns the measured features (and their cluster) into the reference trajectory of
the next MPC solve, or ``None`` for "do not act" (zero input).  Each target has a plain
constructor from primitives (numbers, lists, strings) so a scenario file can build it;
cluster-based targets are then *bound* to a fitted model's clusters (a :class:`ClusterMap`)
which resolves feature goals, lobes and flipper clusters and checks cluster indices.

Targets:

* :class:`PointTarget` — a point in feature space (fixed point, off-attractor point);
* :class:`ClusterTarget` — a cluster's centroid;
* :class:`FeatureGoalTarget` — the cluster with the highest/lowest value of one feature
  (high lift / low drag);
* :class:`HoppingTarget` — a sequence of clusters, switching to the next when the current
  one is reached (the plant is assigned to it, or within ``reach_distance`` of its
  centroid) or after ``dwell_time``, optionally cycling;
* :class:`LobeTarget` — hopping around the clusters of one community ("lobe control");
* :class:`FlipperTarget` — no input until the plant enters the flipper cluster, then MPC to
  the target cluster (paper Fig. 3B).

Cluster indices are the model's labels (``labels_`` / ``assign``), 0-based.

Why this module is long: the six target kinds share one protocol and the cluster map
they bind to (lobes, communities, flippers); they are read and tested side by side.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from crm_cosim.errors import ControllerError
from crm_cosim.model.base import is_cluster_model


@dataclass
class TargetEvent:
    """Something a target wants reported (a switch to a new cluster, a trigger)."""

    message: str
    details: dict[str, Any] = field(default_factory=dict)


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
        feature_names: optional names of the features, for :class:`FeatureGoalTarget`.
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
        """``cluster`` as an int in ``[0, K)``, else a :class:`ControllerError`."""
        if isinstance(cluster, bool) or not isinstance(cluster, int | np.integer):
            raise ControllerError(f"{what} must be an integer cluster index, got {cluster!r}")
        if not 0 <= int(cluster) < self.n_clusters:
            raise ControllerError(
                f"unknown {what} {cluster}: the model has clusters 0..{self.n_clusters - 1}"
            )
        return int(cluster)

    def feature_index(self, feature: int | str) -> int:
        """Column index of a feature given by index or name."""
        n = self.centroids.shape[1]
        if isinstance(feature, str):
            if feature in self.feature_names:
                return self.feature_names.index(feature)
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


class Target:
    """Base class: a reference for the MPC as a function of the measured state and time."""

    needs_clusters = False

    def bind(self, clusters: ClusterMap | None) -> None:
        """Resolve clusters against a model (checks indices; raises ControllerError)."""
        if self.needs_clusters and clusters is None:
            raise ControllerError(
                f"{type(self).__name__} needs a cluster model (centroids) to resolve its "
                "clusters"
            )
        self.clusters = clusters

    def reset(self, t: float) -> None:
        """A control phase starts at ``t``."""

    def update(self, t: float, x: np.ndarray, cluster: int | None) -> list[TargetEvent]:
        """Advance internal state from the measured features ``x`` and their cluster."""
        return []

    def reference(self) -> np.ndarray | None:
        """The feature point to steer to now, or ``None`` for zero input."""
        raise NotImplementedError

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description of the current target."""
        ref = self.reference()
        return {"kind": type(self).__name__,
                "point": None if ref is None else [float(v) for v in ref]}


class PointTarget(Target):
    """A fixed point in feature space, e.g. ``PointTarget([-72**.5, -72**.5, 27])``."""

    def __init__(self, point: Sequence[float]) -> None:
        self.point = np.asarray(point, dtype=float).ravel()
        if self.point.size == 0 or not np.all(np.isfinite(self.point)):
            raise ControllerError(f"PointTarget: point must be finite numbers, got {point!r}")

    def bind(self, clusters: ClusterMap | None) -> None:
        super().bind(clusters)
        if clusters is not None and clusters.centroids.shape[1] != self.point.size:
            raise ControllerError(
                f"PointTarget: point has {self.point.size} entries, the model has "
                f"{clusters.centroids.shape[1]} features"
            )

    def reference(self) -> np.ndarray:
        return self.point


class ClusterTarget(Target):
    """The centroid of one cluster (a 0-based index of the model's clusters)."""

    needs_clusters = True

    def __init__(self, cluster: int) -> None:
        self.cluster = cluster

    def bind(self, clusters: ClusterMap | None) -> None:
        super().bind(clusters)
        self.cluster = self.clusters.check_cluster(self.cluster)

    def reference(self) -> np.ndarray:
        return self.clusters.centroids[self.cluster]

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "cluster": int(self.cluster)}


class FeatureGoalTarget(ClusterTarget):
    """The cluster whose centroid has the ``"highest"`` or ``"lowest"`` value of a feature
    (by index or name), e.g. ``FeatureGoalTarget("C_L", "highest")`` for high lift."""

    def __init__(self, feature: int | str, goal: str = "highest") -> None:
        if goal not in ("highest", "lowest"):
            raise ControllerError(
                f"FeatureGoalTarget: goal must be 'highest' or 'lowest', got {goal!r}")
        super().__init__(-1)
        self.feature, self.goal = feature, goal

    def bind(self, clusters: ClusterMap | None) -> None:
        Target.bind(self, clusters)
        column = self.clusters.centroids[:, self.clusters.feature_index(self.feature)]
        self.cluster = int(np.argmax(column) if self.goal == "highest" else np.argmin(column))

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "feature": self.feature, "goal": self.goal}


class HoppingTarget(Target):
    """Cluster hopping: steer to ``clusters[0]``, then the next one once it is reached.

    Reached means the plant is assigned to the target cluster, or (if ``reach_distance`` is
    given) within that distance of its centroid.  With ``dwell_time`` the target also
    switches after that many seconds without being reached.  ``cycle`` restarts the
    sequence after the last cluster; otherwise the last one is kept.  With
    ``start_nearest`` the sequence starts after the entry closest to the first measured
    state (so a cyclic tour starts where the trajectory is).
    """

    needs_clusters = True

    def __init__(self, clusters: Sequence[int], reach_distance: float | None = None,
                 dwell_time: float | None = None, cycle: bool = False,
                 start_nearest: bool = False) -> None:
        self.sequence = list(clusters)
        if not self.sequence:
            raise ControllerError("HoppingTarget: the cluster sequence is empty")
        if reach_distance is not None and not reach_distance > 0:
            raise ControllerError(
                f"HoppingTarget: reach_distance must be > 0, got {reach_distance!r}")
        if dwell_time is not None and not dwell_time > 0:
            raise ControllerError(f"HoppingTarget: dwell_time must be > 0, got {dwell_time!r}")
        self.reach_distance, self.dwell_time = reach_distance, dwell_time
        self.cycle, self.start_nearest = bool(cycle), bool(start_nearest)
        self.index, self.since, self.started = 0, 0.0, False

    def bind(self, clusters: ClusterMap | None) -> None:
        super().bind(clusters)
        self.sequence = [self.clusters.check_cluster(c, "hopping cluster")
                         for c in self.sequence]

    def reset(self, t: float) -> None:
        self.index, self.since, self.started = 0, t, False

    @property
    def cluster(self) -> int:
        """The current target cluster."""
        return self.sequence[self.index]

    def _reached(self, x: np.ndarray, cluster: int | None) -> bool:
        if cluster is not None and cluster == self.cluster:
            return True
        if self.reach_distance is not None:
            centroid = self.clusters.centroids[self.cluster]
            return bool(np.linalg.norm(np.asarray(x) - centroid) <= self.reach_distance)
        return False

    def _advance(self) -> bool:
        if self.index + 1 < len(self.sequence):
            self.index += 1
        elif self.cycle and len(self.sequence) > 1:
            self.index = 0
        else:
            return False
        return True

    def update(self, t: float, x: np.ndarray, cluster: int | None) -> list[TargetEvent]:
        if not self.started:
            self.started, self.since = True, t
            if self.start_nearest:
                distances = np.linalg.norm(
                    self.clusters.centroids[self.sequence] - np.asarray(x), axis=1)
                self.index = int(np.argmin(distances))
                self._advance()
                return [TargetEvent(f"hopping starts at cluster {self.cluster}",
                                    {"target_cluster": self.cluster, "reason": "start"})]
        reason = None
        if self._reached(x, cluster):
            reason = "reached"
        elif self.dwell_time is not None and t - self.since >= self.dwell_time - 1e-12:
            reason = "dwell_time"
        if reason is None:
            return []
        previous = self.cluster
        if not self._advance():
            return []
        self.since = t
        return [TargetEvent(
            f"hopping target {previous} -> {self.cluster} ({reason})",
            {"from_cluster": previous, "target_cluster": self.cluster, "reason": reason})]

    def reference(self) -> np.ndarray:
        return self.clusters.centroids[self.cluster]

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "cluster": int(self.cluster),
                "sequence": [int(c) for c in self.sequence]}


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


class LobeTarget(HoppingTarget):
    """Lobe control: hop cyclically around the clusters of one community.

    ``lobe`` is ``"left"``/``"right"`` (the community whose centroids have the lowest /
    highest mean of feature ``lobe_feature``, x for Lorenz) or a community index.
    Flipper clusters are left out of the tour unless ``include_flippers``.
    """

    def __init__(self, lobe: str | int = "left", lobe_feature: int | str = 0,
                 reach_distance: float | None = None, dwell_time: float | None = None,
                 include_flippers: bool = False) -> None:
        if isinstance(lobe, str) and lobe not in ("left", "right"):
            raise ControllerError(
                f"LobeTarget: lobe must be 'left', 'right' or a community index, got {lobe!r}")
        super().__init__([0], reach_distance, dwell_time, cycle=True, start_nearest=True)
        self.lobe, self.lobe_feature = lobe, lobe_feature
        self.include_flippers = bool(include_flippers)

    def bind(self, clusters: ClusterMap | None) -> None:
        Target.bind(self, clusters)
        members = lobe_members(clusters, self.lobe, self.lobe_feature, self.include_flippers)
        self.sequence = lobe_tour(clusters, members)

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "lobe": self.lobe}


class FlipperTarget(Target):
    """Flipper-triggered steering: zero input until the plant enters the flipper cluster,
    then MPC to the target cluster's centroid (for the rest of the phase).

    Without ``flipper_cluster`` the model's flipper with the largest transition
    probability into the target's community is used.
    """

    needs_clusters = True

    def __init__(self, target_cluster: int, flipper_cluster: int | None = None) -> None:
        self.target_cluster, self.flipper_cluster = target_cluster, flipper_cluster
        self.triggered, self.trigger_time = False, None

    def bind(self, clusters: ClusterMap | None) -> None:
        super().bind(clusters)
        self.target_cluster = clusters.check_cluster(self.target_cluster)
        if self.flipper_cluster is None:
            self.flipper_cluster = self._choose_flipper(clusters)
        self.flipper_cluster = clusters.check_cluster(self.flipper_cluster, "flipper cluster")

    def _choose_flipper(self, clusters: ClusterMap) -> int:
        if not clusters.flippers:
            raise ControllerError(
                "FlipperTarget: no flipper cluster given and the model's cluster analysis "
                "names none")
        flippers = clusters.flippers
        if clusters.transitions is None or not clusters.communities:
            return flippers[0]
        group = next((c for c in clusters.communities if self.target_cluster in c),
                     [self.target_cluster])
        P = clusters.transitions
        scores = [sum(P[i, f] for i in group if i != f) for f in flippers]
        return flippers[int(np.argmax(scores))]

    def reset(self, t: float) -> None:
        self.triggered, self.trigger_time = False, None

    def update(self, t: float, x: np.ndarray, cluster: int | None) -> list[TargetEvent]:
        if self.triggered or cluster != self.flipper_cluster:
            return []
        self.triggered, self.trigger_time = True, t
        return [TargetEvent(
            f"flipper cluster {self.flipper_cluster} entered: steering to cluster "
            f"{self.target_cluster}",
            {"flipper_cluster": self.flipper_cluster, "target_cluster": self.target_cluster})]

    def reference(self) -> np.ndarray | None:
        if not self.triggered:
            return None
        return self.clusters.centroids[self.target_cluster]

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "cluster": int(self.target_cluster),
                "flipper_cluster": int(self.flipper_cluster),
                "triggered": bool(self.triggered)}


TARGET_KINDS: dict[str, type[Target]] = {
    "point": PointTarget,
    "cluster": ClusterTarget,
    "feature_goal": FeatureGoalTarget,
    "hopping": HoppingTarget,
    "lobe": LobeTarget,
    "flipper": FlipperTarget,
}


class TargetError(ControllerError):
    """A target that the model cannot serve (a missing cluster, a bad target table)."""


def make_target(kind: str, **options: Any) -> Target:
    """Build a target from a scenario table, e.g. ``make_target("point", point=[…])``."""
    if kind not in TARGET_KINDS:
        raise ControllerError(
            f"unknown target kind {kind!r} (expected one of {', '.join(TARGET_KINDS)})")
    try:
        return TARGET_KINDS[kind](**options)
    except TypeError as exc:
        raise ControllerError(f"target {kind!r}: {exc}") from None

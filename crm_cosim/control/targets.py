"""Control targets: what the MPC steers to, and when (paper Section 3.1, Appendix D5–D6).

Why this module is long: each kind's settings and the bound target its ``bind`` makes are
read together, and every class documents its parameters for the API reference.

A target has two parts:

* its **settings**, one class per kind, validated once, each attribute documented by its
  ``description=``: the scenario's ``target`` tables are these classes, so a scenario file
  validates into exactly the objects the controller takes —

  - [`PointTarget`][crm_cosim.control.targets.PointTarget]: a point in feature space (fixed point,
    off-attractor point);
  - [`ClusterTarget`][crm_cosim.control.targets.ClusterTarget]: a cluster's centroid;
  - [`FeatureGoalTarget`][crm_cosim.control.targets.FeatureGoalTarget]: the cluster with the
    highest/lowest value of a feature (high lift / low drag);
  - [`LobeTarget`][crm_cosim.control.targets.LobeTarget]: hopping around the clusters of one
    community ("lobe control");
  - [`HoppingTarget`][crm_cosim.control.targets.HoppingTarget]: a sequence of clusters, switching to
    the next when the current one is reached (the plant is assigned to it, or within
    ``reach_distance`` of its centroid) or after ``dwell_time``, optionally cycling;
  - [`FlipperTarget`][crm_cosim.control.targets.FlipperTarget]: no input until the plant enters the
    flipper cluster, then MPC to a cluster (paper Fig. 3B);

* the **bound target** that follows the plant during a run, made by one mechanism:
  ``settings.bind(clusters)`` resolves the settings against a fitted model's `ClusterMap` (its
  centroids, communities, flippers and feature names) and returns a
  [`BoundTarget`][crm_cosim.control.targets.BoundTarget]: a
  [`FixedTarget`][crm_cosim.control.targets.FixedTarget] (point, cluster, feature goal), a
  [`TourTarget`][crm_cosim.control.targets.TourTarget] (hopping, lobe) or a
  [`TriggeredTarget`][crm_cosim.control.targets.TriggeredTarget] (flipper).  Each sample the
  controller calls its ``update`` with the measured features and their cluster and asks its
  ``reference()``: the feature point of the next MPC solve, or ``None`` for "do not act" (zero
  input).

A target of one's own is a [`TargetSettings`][crm_cosim.control.targets.TargetSettings] subclass
with a ``kind`` and a ``bind`` that returns a [`BoundTarget`][crm_cosim.control.targets.BoundTarget]
(``tests/control/test_targets.py`` has one).

Cluster indices are the model's labels (``labels_`` / ``assign``), 0-based.
"""

from __future__ import annotations

import typing
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, PositiveFloat, ValidationError, field_validator, model_validator

from crm_cosim.control.clusters import ClusterMap, lobe_center, lobe_members, lobe_tour
from crm_cosim.control.settings import Settings, settings_error
from crm_cosim.errors import ControllerError


class TargetError(ControllerError):
    """A target that the model cannot serve (a missing cluster, community or feature)."""


@dataclass
class TargetEvent:
    """Something a target wants reported (a switch to a new cluster, a trigger).

    Args:
        message: one line for the run's ``/events``.
        details: JSON-friendly facts logged beside it (the new cluster, the time).
    """

    message: str
    details: dict[str, Any] = field(default_factory=dict)


# --- bound targets: the runtime side ------------------------------------------------------
class BoundTarget:
    """A target resolved against a model: what the controller asks every sample.

    Args:
        settings: the [`TargetSettings`][crm_cosim.control.targets.TargetSettings] it is bound
            from.

    Attributes:
        settings: the [`TargetSettings`][crm_cosim.control.targets.TargetSettings] it was bound from
            (never changed).
    """

    def __init__(self, settings: TargetSettings) -> None:
        self.settings = settings

    def reset(self, t: float) -> None:
        """A control phase starts at ``t``."""

    def update(self, t: float, x: np.ndarray, cluster: int | None) -> list[TargetEvent]:
        """Advance internal state from the measured features ``x`` and their cluster."""
        return []

    def reference(self) -> np.ndarray | None:
        """The feature point to steer to now, or ``None`` for zero input."""
        raise NotImplementedError

    def input_reference(self) -> np.ndarray | None:
        """The input the MPC's ``R_u`` weighs the deviation from now (``None``: zero, the
        input itself is weighed)."""
        return None

    def describe(self) -> dict[str, Any]:
        """JSON-friendly description of the current target (``kind`` is the settings'
        class name), as each ``/mpc`` record carries it."""
        ref = self.reference()
        return {"kind": type(self.settings).__name__,
                "point": None if ref is None else [float(v) for v in ref]}


class FixedTarget(BoundTarget):
    """One feature point for the whole phase: a point, or a cluster's centroid, as
    requested; or the admissible steady state that replaces it when
    [`admit`][crm_cosim.control.targets.FixedTarget.admit] is told to hold it.

    Args:
        settings: the settings it is bound from.
        point: the feature point requested (a cluster target: its centroid).
        cluster: the cluster whose centroid it is (``None`` for a point).
        **details: further JSON-friendly facts for
            [`describe`][crm_cosim.control.targets.BoundTarget.describe] (a feature goal's
            feature column and goal).

    Attributes:
        point: the feature point steered to (the requested one unless held elsewhere).
        requested: the feature point requested.
        admissible: the model's admissible steady state nearest to the requested point
            (``None``: not known, or none).
        admissible_input: the input that holds it (``None`` likewise).
        steady_input: the MPC's input reference: ``admissible_input`` when the target
            holds the admissible state, else ``None``.
        cluster: the cluster whose centroid it is (``None`` for a point).
        details: the further facts given.
    """

    def __init__(self, settings: TargetSettings, point: np.ndarray, cluster: int | None = None,
                 **details: Any) -> None:
        super().__init__(settings)
        self.point, self.cluster, self.details = point, cluster, details
        self.requested = point
        self.admissible: np.ndarray | None = None
        self.admissible_input: np.ndarray | None = None
        self.steady_input: np.ndarray | None = None

    def admit(self, state: np.ndarray, steady_input: np.ndarray, hold: bool) -> None:
        """Know the admissible steady state nearest to the requested point (described with
        every record, so the summary measures the distance to it) and, with ``hold``,
        steer to it with its steady input as the input reference (``hold = "admissible"``).

        Args:
            state: (n_features,) the admissible steady state.
            steady_input: (n_inputs,) the input that holds it.
            hold: steer to ``state`` instead of the requested point.
        """
        self.admissible = np.asarray(state, dtype=float).copy()
        self.admissible_input = np.asarray(steady_input, dtype=float).copy()
        if hold:
            self.point, self.steady_input = self.admissible, self.admissible_input

    def reference(self) -> np.ndarray:
        return self.point

    def input_reference(self) -> np.ndarray | None:
        return self.steady_input

    def describe(self) -> dict[str, Any]:
        described = super().describe()
        if self.cluster is not None:
            described["cluster"] = int(self.cluster)
        if self.admissible is not None:
            described["requested"] = [float(v) for v in self.requested]
            described["admissible"] = [float(v) for v in self.admissible]
            described["admissible_input"] = [float(v) for v in self.admissible_input]
        return {**described, **self.details}


class TourTarget(BoundTarget):
    """A tour of clusters: steer to ``sequence[0]``, then the next one once it is reached.

    Reached means the plant is assigned to the target cluster, or (if ``reach_distance`` is
    given) within that distance of its centroid.  With ``dwell_time`` the target also
    switches after that many seconds without being reached.  ``cycle`` restarts the
    sequence after the last cluster; otherwise the last one is kept.  With
    ``start_nearest`` the sequence starts after the entry closest to the first measured
    state (so a cyclic tour starts where the trajectory is).

    Args:
        settings: the settings it is bound from.
        clusters: the model's clusters (centroids and assignment).
        sequence: the clusters to visit, in order (each checked against ``clusters``).
        reach_distance: reached also within this distance of the target's centroid
            (``None``: only when assigned to it).
        dwell_time: seconds after which the target switches even if not reached (``None``:
            never).
        cycle: start the sequence again after its last cluster (else keep the last).
        start_nearest: start after the entry closest to the first measured state.
        **details: further JSON-friendly facts for
            [`describe`][crm_cosim.control.targets.BoundTarget.describe].
    """

    def __init__(self, settings: TargetSettings, clusters: ClusterMap, sequence: Sequence[int],
                 *, reach_distance: float | None = None, dwell_time: float | None = None,
                 cycle: bool = True, start_nearest: bool = False, **details: Any) -> None:
        super().__init__(settings)
        self.clusters = clusters
        self.sequence = [clusters.check_cluster(c, "hopping cluster") for c in sequence]
        if not self.sequence:
            raise ControllerError("the cluster sequence of the tour is empty")
        self.reach_distance, self.dwell_time = reach_distance, dwell_time
        self.cycle, self.start_nearest = bool(cycle), bool(start_nearest)
        self.details = details
        self.index, self.since, self.started = 0, 0.0, False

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
                "sequence": [int(c) for c in self.sequence], **self.details}


class TriggeredTarget(BoundTarget):
    """Flipper-triggered steering: zero input until the plant enters ``flipper_cluster``,
    then MPC to ``target_cluster``'s centroid (for the rest of the phase).

    Args:
        settings: the settings it is bound from.
        clusters: the model's clusters (centroids and assignment).
        target_cluster: the cluster steered to once triggered.
        flipper_cluster: the cluster whose entry triggers the steering.

    Attributes:
        triggered: whether the flipper cluster has been entered in this phase.
        trigger_time: when it was (``None`` before).
    """

    def __init__(self, settings: TargetSettings, clusters: ClusterMap, target_cluster: int,
                 flipper_cluster: int) -> None:
        super().__init__(settings)
        self.clusters = clusters
        self.target_cluster = clusters.check_cluster(target_cluster)
        self.flipper_cluster = clusters.check_cluster(flipper_cluster, "flipper cluster")
        self.triggered, self.trigger_time = False, None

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


# --- settings: one class per kind ----------------------------------------------------------
#: What a point or cluster target steers to (``hold``).
HoldMode = Literal["requested", "admissible"]
#: ``hold``'s description, the same for points and clusters.
HOLD_DESCRIPTION = (
    'What the MPC tracks: "requested" the point (a cluster: its centroid) as given; '
    '"admissible" the nearest steady state of the model that an input within u_min..u_max '
    "holds (a cluster: inside its cell), with that steady input as the reference R_u weighs "
    "the deviation from (the requested point when the model has none). Either way the "
    "feasibility verdict is printed and logged before control starts.")

class TargetSettings(Settings):
    """Base of the targets' settings: a ``kind`` (the scenario's ``kind = "..."``) and
    [`bind`][crm_cosim.control.targets.TargetSettings.bind], the one way from settings to the
    [`BoundTarget`][crm_cosim.control.targets.BoundTarget] of a run.

    Made from Python the ``kind`` is filled in (``ClusterTarget(4)``); a value the kind
    does not allow raises pydantic's ``ValidationError``.
    """

    def __init__(self, *args: Any, **values: Any) -> None:
        kind = type(self).model_fields.get("kind")
        if kind is not None and typing.get_origin(kind.annotation) is Literal:
            values.setdefault("kind", typing.get_args(kind.annotation)[0])
        super().__init__(*args, **values)

    def bind(self, clusters: ClusterMap | None) -> BoundTarget:
        """The target resolved against a model's clusters (``None``: a model without
        clusters); a [`ControllerError`][crm_cosim.errors.ControllerError] naming what the model
        lacks when it cannot serve the target (the controller reports it as a
        [`TargetError`][crm_cosim.control.targets.TargetError])."""
        raise NotImplementedError

    def require_clusters(self, clusters: ClusterMap | None) -> ClusterMap:
        """``clusters``, else the [`ControllerError`][crm_cosim.errors.ControllerError] of a target
        that needs a cluster model (for a [`bind`][crm_cosim.control.targets.TargetSettings.bind]
        that resolves clusters)."""
        if clusters is None:
            raise ControllerError(
                f"{type(self).__name__} needs a cluster model (centroids) to resolve its "
                "clusters")
        return clusters


class PointTarget(TargetSettings):
    """A point in feature space (a fixed point, or any point off the attractor)."""

    positional = ("point",)

    kind: Literal["point"] = Field(description='Selects this target: "point".')
    point: list[float] = Field(min_length=1, description=(
        "The point, one value per feature (a fixed point, or any point off the attractor)."))
    hold: HoldMode = Field("admissible", description=HOLD_DESCRIPTION)

    @field_validator("point")
    @classmethod
    def _finite(cls, point: list[float]) -> list[float]:
        if not np.all(np.isfinite(point)):
            raise ValueError("expected finite numbers")
        return point

    def bind(self, clusters: ClusterMap | None) -> FixedTarget:
        point = np.asarray(self.point, dtype=float)
        if clusters is not None and clusters.centroids.shape[1] != point.size:
            raise ControllerError(
                f"PointTarget: point has {point.size} entries, the model has "
                f"{clusters.centroids.shape[1]} features")
        return FixedTarget(self, point)


class ClusterTarget(TargetSettings):
    """A cluster centroid, by index."""

    positional = ("cluster",)

    kind: Literal["cluster"] = Field(description='Selects this target: "cluster".')
    cluster: Annotated[int, Field(ge=0)] = Field(description=(
        "The cluster index k (0-based, the model's numbering)."))
    hold: HoldMode = Field("admissible", description=HOLD_DESCRIPTION)

    def resolve_cluster(self, clusters: ClusterMap | None) -> int:
        """The model's cluster this target names."""
        return self.require_clusters(clusters).check_cluster(self.cluster)

    def bind(self, clusters: ClusterMap | None) -> FixedTarget:
        cluster = self.resolve_cluster(clusters)
        return FixedTarget(self, clusters.centroids[cluster], cluster)


class FeatureGoalTarget(TargetSettings):
    """The cluster whose centroid has the highest/lowest value of a feature."""

    positional = ("feature", "goal")

    kind: Literal["feature_goal"] = Field(description='Selects this target: "feature_goal".')
    feature: str = Field(description='Feature name, e.g. "z" ("C_L" on the plate).')
    goal: Literal["highest", "lowest"] = Field(description=(
        '"highest" or "lowest": the cluster whose centroid has that value of the feature.'))

    def resolve_cluster(self, clusters: ClusterMap | None) -> int:
        """The model's cluster this target names."""
        clusters = self.require_clusters(clusters)
        column = clusters.centroids[:, clusters.feature_index(self.feature)]
        return int(np.argmax(column) if self.goal == "highest" else np.argmin(column))

    def bind(self, clusters: ClusterMap | None) -> FixedTarget:
        cluster = self.resolve_cluster(clusters)
        return FixedTarget(self, clusters.centroids[cluster], cluster,
                           feature=clusters.feature_index(self.feature), goal=self.goal)


class LobeTarget(TargetSettings):
    """Stay in one lobe (community) of the cluster graph: the one whose centroids have the
    lower (``left``) or higher (``right``) mean of ``feature``."""

    positional = ("lobe",)

    kind: Literal["lobe"] = Field(description='Selects this target: "lobe".')
    lobe: Literal["left", "right"] = Field(description=(
        '"left" or "right": the community with the lower or higher mean of feature.'))
    feature: str = Field("x", description="The feature that tells left from right.")
    include_flippers: bool = Field(False, description=(
        "Tour the lobe's flipper clusters too (default: they are left out)."))

    def resolve_cluster(self, clusters: ClusterMap | None) -> int:
        """The lobe's central cluster (the one nearest the mean of its centroids)."""
        return lobe_center(self.require_clusters(clusters), self.lobe, self.feature)

    def bind(self, clusters: ClusterMap | None) -> TourTarget:
        """A cyclic tour of the lobe's clusters in angular order around it, in the
        direction the transition matrix favours, starting after the cluster nearest to
        the first measured state (when the plant starts in the other lobe, that first hop
        steers it into this one)."""
        clusters = self.require_clusters(clusters)
        members = lobe_members(clusters, self.lobe, self.feature, self.include_flippers)
        return TourTarget(self, clusters, lobe_tour(clusters, members), cycle=True,
                          start_nearest=True, lobe=self.lobe)


class HoppingTarget(TargetSettings):
    """Hop through clusters: each target is replaced by the next when reached.

    ``clusters`` lists cluster indices; or ``between = ["left", "right"]`` alternates
    between the two lobes' central clusters.  A cluster is reached when the state is
    assigned to it (or within ``reach_distance`` of its centroid when given); with
    ``cycle`` the tour starts again after its last cluster.
    """

    positional = ("clusters",)

    kind: Literal["hopping"] = Field(description='Selects this target: "hopping".')
    clusters: list[Annotated[int, Field(ge=0)]] = Field([], description=(
        "The cluster indices to hop through (or give between)."))
    between: list[Literal["left", "right"]] = Field([], description=(
        'Alternate between the central clusters of the lobes, e.g. ["left", "right"] (or give'
        " clusters)."))
    feature: str = Field("x", description="The feature that tells left from right (with between).")
    reach_distance: PositiveFloat | None = Field(None, description=(
        "A cluster also counts as reached within this distance of its centroid (default: only"
        " when the state is assigned to it)."))
    dwell_time: PositiveFloat | None = Field(None, description=(
        "Also hop to the next cluster after this long without reaching the current one "
        "(default: only when reached)."))
    cycle: bool = Field(True, description=(
        "Start the tour again after its last cluster (else the last one is kept)."))

    @model_validator(mode="after")
    def _one_schedule(self) -> HoppingTarget:
        if bool(self.clusters) == bool(self.between):
            raise ValueError("give exactly one of 'clusters' or 'between'")
        return self

    def bind(self, clusters: ClusterMap | None) -> TourTarget:
        clusters = self.require_clusters(clusters)
        sequence = list(self.clusters) or [lobe_center(clusters, side, self.feature)
                                           for side in self.between]
        return TourTarget(self, clusters, sequence, reach_distance=self.reach_distance,
                          dwell_time=self.dwell_time, cycle=self.cycle)


class FlipperTarget(TargetSettings):
    """Wait until the state reaches a flipper cluster, then steer to ``then``."""

    positional = ("then", "flipper")

    kind: Literal["flipper"] = Field(description='Selects this target: "flipper".')
    then: SimpleTarget = Field(description=(
        "The target after the flipper is reached: a cluster, feature_goal or lobe target."))
    flipper: Annotated[int, Field(ge=0)] | None = Field(None, description=(
        "The flipper cluster to wait for (default: the flipper most likely to lead into "
        "then's community)."))

    @model_validator(mode="after")
    def _then_is_a_cluster(self) -> FlipperTarget:
        if self.then.kind not in ("cluster", "feature_goal", "lobe"):
            raise ValueError("'then' must name a cluster: kind 'cluster', 'feature_goal' or "
                             f"'lobe', got {self.then.kind!r}")
        return self

    def bind(self, clusters: ClusterMap | None) -> TriggeredTarget:
        clusters = self.require_clusters(clusters)
        target = self.then.resolve_cluster(clusters)
        flipper = self.flipper if self.flipper is not None \
            else _likeliest_flipper(clusters, clusters.check_cluster(target))
        return TriggeredTarget(self, clusters, target, flipper)


def _likeliest_flipper(clusters: ClusterMap, target: int) -> int:
    """The model's flipper with the largest transition probability into the community of
    ``target`` (the first flipper without transitions or communities)."""
    if not clusters.flippers:
        raise ControllerError(
            "FlipperTarget: no flipper cluster given and the model's cluster analysis "
            "names none")
    flippers = clusters.flippers
    if clusters.transitions is None or not clusters.communities:
        return flippers[0]
    group = next((c for c in clusters.communities if target in c), [target])
    P = clusters.transitions
    scores = [sum(P[i, f] for i in group if i != f) for f in flippers]
    return flippers[int(np.argmax(scores))]


#: The targets that name one cluster or a point (what a flipper steers to after it, once
#: the validator has ruled out a point and a tour).
SimpleTarget = Annotated[
    PointTarget | ClusterTarget | FeatureGoalTarget | LobeTarget | HoppingTarget,
    Field(discriminator="kind"),
]

#: Any target's settings, told apart by ``kind`` (the scenario's ``target`` table).
TargetSpec = Annotated[
    PointTarget | ClusterTarget | FeatureGoalTarget | LobeTarget | HoppingTarget
    | FlipperTarget,
    Field(discriminator="kind"),
]
FlipperTarget.model_rebuild()

#: The settings class of each target kind.
TARGET_KINDS: dict[str, type[TargetSettings]] = {
    "point": PointTarget,
    "cluster": ClusterTarget,
    "feature_goal": FeatureGoalTarget,
    "hopping": HoppingTarget,
    "lobe": LobeTarget,
    "flipper": FlipperTarget,
}

def make_target(kind: str, **settings: Any) -> TargetSettings:
    """A target's settings from a kind and its keys, as a scenario's ``target`` table
    gives them, e.g. ``make_target("hopping", clusters=[7, 8, 9, 0])`` (nested tables such
    as a flipper's ``then`` may be dicts); a one-line
    [`ControllerError`][crm_cosim.errors.ControllerError] for an unknown kind or value."""
    if kind not in TARGET_KINDS:
        raise ControllerError(
            f"unknown target kind {kind!r} (expected one of {', '.join(TARGET_KINDS)})")
    try:
        return TARGET_KINDS[kind].model_validate({**settings, "kind": kind})
    except ValidationError as error:
        raise settings_error(error, TARGET_KINDS[kind].__name__) from None

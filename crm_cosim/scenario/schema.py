"""The scenario schema: one pydantic model per TOML table, unknown keys forbidden."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    PositiveInt,
    field_validator,
    model_validator,
)


def built_in_plants() -> tuple[str, ...]:
    """Names of the built-in FMUs (from the registry in :mod:`crm_cosim.builtin`)."""
    from crm_cosim import builtin

    return builtin.registered_fmus()


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- excitation signals ---------------------------------------------------------------
class SchroederSpec(_Spec):
    """Schroeder-phased harmonic sweep (the Lorenz training signal)."""

    type: Literal["schroeder"]
    period: PositiveFloat = 0.5
    n_harmonics: PositiveInt = 8
    amplitude: float = 10.0


class CubicSineSpec(_Spec):
    """``(a sin ωt)^3`` (the Lorenz test signal)."""

    type: Literal["cubic_sine"]
    amplitude: float = 5.0
    omega: float = 30.0


class SineSpec(_Spec):
    """``a sin(ωt + φ)``."""

    type: Literal["sine"]
    amplitude: float = 1.0
    omega: float = 1.0
    phase: float = 0.0


class ChirpSpec(_Spec):
    """Linear chirp from ``f0`` to ``f1`` Hz over ``duration`` from ``t0``."""

    type: Literal["chirp"]
    f0: PositiveFloat = 0.1
    f1: PositiveFloat = 10.0
    duration: PositiveFloat = 10.0
    amplitude: float = 1.0
    t0: float = 0.0


class PRBSSpec(_Spec):
    """Pseudo-random binary sequence (seeded by ``seeds.excitation`` unless ``seed``)."""

    type: Literal["prbs"]
    amplitude: float = 1.0
    hold: PositiveFloat = 0.05
    seed: int | None = None
    t0: float = 0.0


class ConstantSpec(_Spec):
    """``u(t) = value`` (0 = free run)."""

    type: Literal["constant"]
    value: float = 0.0


class SumSpec(_Spec):
    """The sum of several signals."""

    type: Literal["sum"]
    terms: list[SignalSpec] = Field(min_length=1)


SignalSpec = Annotated[
    SchroederSpec | CubicSineSpec | SineSpec | ChirpSpec | PRBSSpec | ConstantSpec | SumSpec,
    Field(discriminator="type"),
]
SumSpec.model_rebuild()


# --- plants ---------------------------------------------------------------------------
Scalar = float | int | bool | str


class ImagesSpec(_Spec):
    """Images a plant writes as files (e.g. the plate FMU's vorticity snapshots), recorded
    into the log as ``foxglove.CompressedImage``: the runner passes a fresh directory in
    the FMU's string parameter ``parameter`` and logs each image file that appears there
    (named ``<anything>_<time>.png``/``.jpg``/``.webp``) on ``topic`` at its time."""

    parameter: str = "snapshot_dir"
    topic: str | None = Field(default=None, pattern=r"^/[A-Za-z0-9_/\-]+$")
    frame_id: str = ""

    @field_validator("topic")
    @classmethod
    def _not_a_fixed_topic(cls, topic: str | None) -> str | None:
        fixed = ("/run", "/plant", "/crm", "/events", "/mpc", "/model", "/metrics")
        if topic is not None and any(topic == f or topic.startswith(f + "/") for f in fixed):
            raise ValueError(f"topic {topic!r} is one of the log's own channels")
        return topic


class PlantSpec(_Spec):
    """One plant: a built-in FMU (``fmu = "lorenz"``), a path to an ``.fmu`` file, or a
    recorded log replayed open loop (``replay = "forces.csv"``: a time column, by default
    the first or ``time_column``, plus value columns; ``inputs`` are accepted and ignored).

    With ``kind = "me"`` the plant adapter integrates the Model Exchange FMU between
    communication points: ``integrator = "cvode"`` (relative ``tolerance``) or ``"rk4"``
    (fixed step ``integrator_step``, default the communication step).

    ``images`` (an FMU plant only) records the image files the FMU writes, see
    :class:`ImagesSpec`.
    """

    name: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$")
    fmu: str | None = None
    replay: str | None = None
    time_column: str | None = None
    fmi_version: Literal["2.0", "3.0"] | None = None
    kind: Literal["cs", "me"] = "cs"
    integrator: Literal["cvode", "rk4"] = "cvode"
    tolerance: PositiveFloat = 1e-10
    integrator_step: PositiveFloat | None = None
    inputs: list[str] | None = None
    outputs: list[str] | None = None
    parameters: dict[str, Scalar] = {}
    start_values: dict[str, Scalar] = {}
    images: ImagesSpec | None = None
    description: str = ""

    @field_validator("fmi_version", mode="before")
    @classmethod
    def _version_as_text(cls, value: Any) -> Any:
        # ``--set plants.x.fmi_version=3.0`` reads as the TOML number 3.0
        if isinstance(value, int | float) and not isinstance(value, bool):
            return f"{float(value):.1f}"
        return value

    @model_validator(mode="after")
    def _keys_that_apply(self) -> PlantSpec:
        if (self.fmu is None) == (self.replay is None):
            raise ValueError("give exactly one of 'fmu' or 'replay'")
        def changed(*names: str) -> list[str]:
            return sorted(n for n in names if getattr(self, n) != PlantSpec.model_fields[n]
                          .get_default(call_default_factory=True))

        if self.replay is not None:
            given = changed("fmi_version", "kind", "integrator", "tolerance", "integrator_step",
                            "parameters", "start_values", "images")
            if given:
                raise ValueError(f"{', '.join(given)} only apply to an FMU plant, not to "
                                 "'replay'")
        elif self.time_column is not None:
            raise ValueError("'time_column' only applies to a 'replay' plant")
        given = changed("integrator", "tolerance", "integrator_step")
        if self.kind == "cs" and given:
            raise ValueError(f"{', '.join(given)} only apply to kind = \"me\" (a "
                             "Co-Simulation FMU integrates itself)")
        if self.images is not None and self.images.parameter in {**self.parameters,
                                                                  **self.start_values}:
            raise ValueError(f"{self.images.parameter!r} is set by 'images' (the runner "
                             "passes the image directory): remove it from the parameters")
        return self

    @property
    def image_topic(self) -> str | None:
        """The log topic of the plant's images (``None`` without ``images``)."""
        if self.images is None:
            return None
        return self.images.topic or f"/{self.name}/images"

    @property
    def built_in(self) -> bool:
        """Whether ``fmu`` names a built-in FMU rather than a file."""
        return self.fmu is not None and self.fmu in built_in_plants() \
            and not self.fmu.endswith(".fmu")

    @property
    def source(self) -> str:
        """The FMU name/path or the replayed file, as written in the scenario."""
        return self.fmu if self.fmu is not None else str(self.replay)


# --- models ---------------------------------------------------------------------------
class ModelSpec(_Spec):
    """A model identified from the samples of the ``fit`` phases.

    ``features`` and ``inputs`` are plant variables (``plant.var``, or ``var`` when only one
    plant has it).  Without ``inputs`` the model is autonomous (a plant with no inputs, or
    one observed only): it is fitted, tested and recorded, but no controller can use it.
    The remaining keys are the model's hyper-parameters; those that do not apply to a model
    type are ignored by it.
    """

    type: Literal["crm", "sindyc", "dmdc"] = "crm"
    features: list[str] = Field(min_length=1)
    inputs: list[str] = []
    fit: list[str] = Field(min_length=1)
    test: list[str] = []
    n_clusters: PositiveInt | Literal["auto"] = 10
    k_range: tuple[PositiveInt, PositiveInt] = (2, 20)
    k_selection: bool = True
    poly_order: PositiveInt = 2
    n_init: PositiveInt = 10
    decomposition: Literal["pinv", "idw", "knn", "lasso"] = "pinv"
    optimizer: Literal["lstsq", "stlsq", "lasso"] = "lstsq"
    threshold: Annotated[float, Field(ge=0.0)] = 0.0
    qr_tol: PositiveFloat = 1e-10
    derivative: Literal["central4", "central2", "given"] = "central4"
    rank: PositiveInt | None = None
    valid_time_tolerance: PositiveFloat = 0.2

    @field_validator("k_range")
    @classmethod
    def _k_range_ordered(cls, k_range: tuple[int, int]) -> tuple[int, int]:
        low, high = k_range
        if low > high or high < 2:
            raise ValueError("expected [low, high] with low <= high and high >= 2")
        return k_range

    @field_validator("derivative")
    @classmethod
    def _derivative_supported(cls, derivative: str) -> str:
        if derivative == "given":
            raise ValueError("'given' is not supported: a scenario cannot name the derivative "
                             "outputs; use 'central4' or 'central2'")
        return derivative


# --- controllers and targets ------------------------------------------------------------
class PointTarget(_Spec):
    """A point in feature space (a fixed point, or any point off the attractor)."""

    kind: Literal["point"]
    point: list[float] = Field(min_length=1)


class ClusterTarget(_Spec):
    """A cluster centroid, by index."""

    kind: Literal["cluster"]
    cluster: Annotated[int, Field(ge=0)]


class FeatureGoalTarget(_Spec):
    """The cluster whose centroid has the highest/lowest value of a feature."""

    kind: Literal["feature_goal"]
    feature: str
    goal: Literal["highest", "lowest"]


class LobeTarget(_Spec):
    """Stay in one lobe (community) of the cluster graph: the one whose centroids have the
    lower (``left``) or higher (``right``) mean of ``feature``."""

    kind: Literal["lobe"]
    lobe: Literal["left", "right"]
    feature: str = "x"


class HoppingTarget(_Spec):
    """Hop through clusters: each target is replaced by the next when reached.

    ``clusters`` lists cluster indices; or ``between = ["left", "right"]`` alternates
    between the two lobes' central clusters.  A cluster is reached when the state is
    assigned to it (or within ``reach_distance`` of its centroid when given); with
    ``cycle`` the tour starts again after its last cluster.
    """

    kind: Literal["hopping"]
    clusters: list[Annotated[int, Field(ge=0)]] = []
    between: list[Literal["left", "right"]] = []
    feature: str = "x"
    reach_distance: PositiveFloat | None = None
    cycle: bool = True

    @model_validator(mode="after")
    def _one_schedule(self) -> HoppingTarget:
        if bool(self.clusters) == bool(self.between):
            raise ValueError("give exactly one of 'clusters' or 'between'")
        return self


class FlipperTarget(_Spec):
    """Wait until the state reaches a flipper cluster, then steer to ``then``."""

    kind: Literal["flipper"]
    then: SimpleTarget
    flipper: Annotated[int, Field(ge=0)] | None = None

    @model_validator(mode="after")
    def _then_is_a_cluster(self) -> FlipperTarget:
        if self.then.kind not in ("cluster", "feature_goal", "lobe"):
            raise ValueError("'then' must name a cluster: kind 'cluster', 'feature_goal' or "
                             f"'lobe', got {self.then.kind!r}")
        return self


SimpleTarget = Annotated[
    PointTarget | ClusterTarget | FeatureGoalTarget | LobeTarget | HoppingTarget,
    Field(discriminator="kind"),
]


TargetSpec = Annotated[
    PointTarget | ClusterTarget | FeatureGoalTarget | LobeTarget | HoppingTarget
    | FlipperTarget,
    Field(discriminator="kind"),
]
FlipperTarget.model_rebuild()


Weight = float | list[float] | list[list[float]]


class ControllerSpec(_Spec):
    """The cluster-model MPC (paper Section 2.3) driving ``model``'s inputs."""

    type: Literal["mpc"] = "mpc"
    model: str = "model"
    period: PositiveFloat = 0.01
    n_p: PositiveInt = 10
    n_c: PositiveInt | None = None
    Q: Weight = 1.0
    R_u: Weight = 1e-3
    R_du: Weight = 1e-3
    u_min: float | list[float] = -50.0
    u_max: float | list[float] = 50.0
    solver: Literal["sqp", "ipopt"] = "sqp"
    max_iter: PositiveInt = 50
    max_time: PositiveFloat | None = None
    rk4_substeps: PositiveInt = 1
    unforced_baseline: bool = True
    reach_radius: PositiveFloat = 1.0
    solver_options: dict[str, Any] = {}
    target: TargetSpec

    @model_validator(mode="after")
    def _horizons(self) -> ControllerSpec:
        if self.n_c is not None and self.n_c > self.n_p:
            raise ValueError(f"n_c ({self.n_c}) must not exceed n_p ({self.n_p})")
        return self


# --- phases and the scenario ------------------------------------------------------------
class PhaseSpec(_Spec):
    """One phase: ``duration`` seconds under an ``excitation`` signal, ``controller``(s),
    or neither: then the plants run free, their inputs keep the values they have (the
    FMU's start values until a phase drives them), as for a warm-up or an observation-only
    plant without inputs.

    ``inputs`` are the plant inputs the excitation drives (default: every plant input that
    no connection drives).
    """

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$")
    duration: PositiveFloat
    excitation: SignalSpec | None = None
    controller: str | list[str] | None = None
    inputs: list[str] | None = None

    @model_validator(mode="after")
    def _one_driver(self) -> PhaseSpec:
        if self.excitation is not None and self.controller is not None:
            raise ValueError("give 'excitation' or 'controller', not both")
        if self.excitation is None and self.inputs is not None:
            raise ValueError("'inputs' only applies to an excitation phase")
        return self

    @property
    def controllers(self) -> list[str]:
        """Names of the controllers driving this phase."""
        if self.controller is None:
            return []
        return [self.controller] if isinstance(self.controller, str) else list(self.controller)


class Seeds(_Spec):
    """Seeds: ``model`` (k-means restarts), ``excitation`` (random signals)."""

    model: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0  # what k-means accepts
    excitation: Annotated[int, Field(ge=0)] = 0


class Scenario(_Spec):
    """A validated scenario.  ``source`` is the file it came from (set by the loader)."""

    name: str = ""
    description: str = ""
    step_size: PositiveFloat
    time_unit: str = Field(default="s", min_length=1, max_length=16)
    log: str | None = None
    seeds: Seeds = Seeds()
    plants: list[PlantSpec] = Field(min_length=1)
    connections: list[tuple[str, str]] = []
    phases: list[PhaseSpec] = Field(min_length=1)
    model: ModelSpec | None = None
    models: dict[str, ModelSpec] = {}
    controller: ControllerSpec | None = None
    controllers: dict[str, ControllerSpec] = {}
    source: str = ""

    @field_validator("plants")
    @classmethod
    def _unique_plants(cls, plants: list[PlantSpec]) -> list[PlantSpec]:
        names = [p.name for p in plants]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"plant names must be unique, repeated: {', '.join(duplicates)}")
        return plants

    @field_validator("phases")
    @classmethod
    def _unique_phases(cls, phases: list[PhaseSpec]) -> list[PhaseSpec]:
        names = [p.name for p in phases]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"phase names must be unique, repeated: {', '.join(duplicates)}")
        return phases

    @property
    def all_models(self) -> dict[str, ModelSpec]:
        """Every model by name (``[model]`` is named ``"model"``)."""
        named = dict(self.models)
        if self.model is not None:
            named = {"model": self.model, **named}
        return named

    @property
    def all_controllers(self) -> dict[str, ControllerSpec]:
        """Every controller by name (``[controller]`` is named ``"controller"``)."""
        named = dict(self.controllers)
        if self.controller is not None:
            named = {"controller": self.controller, **named}
        return named

    @property
    def duration(self) -> float:
        """Total simulated time of all phases."""
        return sum(p.duration for p in self.phases)

"""The scenario schema: one pydantic model per TOML table, unknown keys forbidden.

Why this module is long: every field carries its ``description=``, the reference the
documentation's key table and ``crm-cosim schema`` are generated from; the tables stay
together so that one file is the whole scenario format.
"""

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

from crm_cosim.control.settings import MPCSettings
from crm_cosim.control.targets import (  # noqa: F401 - the target tables, re-exported
    ClusterTarget,
    FeatureGoalTarget,
    FlipperTarget,
    HoppingTarget,
    LobeTarget,
    PointTarget,
    SimpleTarget,
    TargetSpec,
)


def built_in_plants() -> tuple[str, ...]:
    """Names of the built-in FMUs (from the registry in `crm_cosim.builtin`)."""
    from crm_cosim import builtin

    return builtin.registered_fmus()


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# --- excitation signals ---------------------------------------------------------------
class SchroederSpec(_Spec):
    """Schroeder-phased harmonic sweep (the Lorenz training signal)."""

    type: Literal["schroeder"] = Field(description='Selects this signal: "schroeder".')
    period: PositiveFloat = Field(0.5, description=(
        "Base period P: the harmonics are 1/P, 2/P, ..., M/P."))
    n_harmonics: PositiveInt = Field(8, description="Number of harmonics M.")
    amplitude: float = Field(10.0, description=(
        "RMS value A of the signal (not its peak, which is about 1.79 A for M = 5 or 8)."))


class CubicSineSpec(_Spec):
    """``(a sin ωt)^3`` (the Lorenz test signal)."""

    type: Literal["cubic_sine"] = Field(description=(
        'Selects this signal: "cubic_sine", (a sin ωt)³.'))
    amplitude: float = Field(5.0, description="a.")
    omega: float = Field(30.0, description="ω in rad per time unit.")


class SineSpec(_Spec):
    """``a sin(ωt + φ)``."""

    type: Literal["sine"] = Field(description='Selects this signal: "sine".')
    amplitude: float = Field(1.0, description="a.")
    omega: float = Field(1.0, description="ω in rad per time unit.")
    phase: float = Field(0.0, description="φ in rad.")


class ChirpSpec(_Spec):
    """Linear chirp from ``f0`` to ``f1`` Hz over ``duration`` from ``t0``."""

    type: Literal["chirp"] = Field(description='Selects this signal: "chirp".')
    f0: PositiveFloat = Field(0.1, description="Start frequency in Hz.")
    f1: PositiveFloat = Field(10.0, description="End frequency in Hz.")
    duration: PositiveFloat = Field(10.0, description=(
        "Time over which the frequency sweeps from f0 to f1."))
    amplitude: float = Field(1.0, description="Amplitude.")
    t0: float = Field(0.0, description="Start time of the sweep.")


class PRBSSpec(_Spec):
    """Pseudo-random binary sequence (seeded by ``seeds.excitation`` unless ``seed``)."""

    type: Literal["prbs"] = Field(description='Selects this signal: "prbs".')
    amplitude: float = Field(1.0, description="The signal is +amplitude or -amplitude.")
    hold: PositiveFloat = Field(0.05, description="Time each value is held.")
    seed: int | None = Field(None, description="Seed of the sequence (default: seeds.excitation).")
    t0: float = Field(0.0, description="Start time of the sequence.")


class ConstantSpec(_Spec):
    """``u(t) = value`` (0 = free run)."""

    type: Literal["constant"] = Field(description='Selects this signal: "constant".')
    value: float = Field(0.0, description="u(t) = value (0 = free run).")


class SumSpec(_Spec):
    """The sum of several signals."""

    type: Literal["sum"] = Field(description='Selects this signal: "sum".')
    terms: list[SignalSpec] = Field(min_length=1, description=(
        "The signal tables that are added (at least one)."))


SignalSpec = Annotated[
    SchroederSpec | CubicSineSpec | SineSpec | ChirpSpec | PRBSSpec | ConstantSpec | SumSpec,
    Field(discriminator="type"),
]
SumSpec.model_rebuild()


# --- plants ---------------------------------------------------------------------------
from crm_cosim.cosim.settings import FMUSettings  # noqa: E402 (kept in the plants' section)

Scalar = float | int | bool | str
#: a parameter's or start value's value: a scalar, or a list (nested for more dimensions)
#: for an FMI 3 array variable
Value = Scalar | list[Any]

#: the keys of an FMU plant only (a replayed log refuses them)
_FMU_KEYS = ("fmi_version", *FMUSettings.model_fields, "parameters", "start_values", "images")


def _plant_keys_first(schema: dict[str, Any]) -> None:
    """A plant's keys in the order a reader meets them (name and source first), not in the
    order of the classes that define them (the settings' first)."""
    order = ["name", "fmu", "replay", "time_column", "fmi_version", "kind", "integrator",
             "tolerance", "integrator_step", "inputs", "outputs", "parameters", "start_values",
             "isolation", "step_timeout", "init_timeout", "images", "description"]
    properties = schema["properties"]
    schema["properties"] = {key: properties[key] for key in sorted(
        properties, key=lambda key: order.index(key) if key in order else len(order))}


class ImagesSpec(_Spec):
    """Images a plant writes as files (e.g. the plate FMU's vorticity snapshots), recorded
    into the log as ``foxglove.CompressedImage``: the runner passes a fresh directory in
    the FMU's string parameter ``parameter`` and logs each image file that appears there
    (named ``<anything>_<time>.png``/``.jpg``/``.webp``) on ``topic`` at its time."""

    parameter: str = Field("snapshot_dir", description=(
        "The FMU's string parameter that receives the image directory the runner creates."))
    topic: str | None = Field(default=None, pattern=r"^/[A-Za-z0-9_/\-]+$", description=(
        "Log topic of the images (default /<plant>/images); not one of the log's own "
        "channels."))
    frame_id: str = Field("", description="frame_id of each foxglove.CompressedImage message.")

    @field_validator("topic")
    @classmethod
    def _not_a_fixed_topic(cls, topic: str | None) -> str | None:
        fixed = ("/run", "/plant", "/crm", "/events", "/mpc", "/model", "/metrics")
        if topic is not None and any(topic == f or topic.startswith(f + "/") for f in fixed):
            raise ValueError(f"topic {topic!r} is one of the log's own channels")
        return topic


# How an FMU runs (kind, integrator, tolerance, integrator_step, isolation, step_timeout,
# init_timeout) is
# the plant's own settings object, FMUSettings: a plant table derives from it, and the
# runner hands the table to the plant as it is.  Only isolation's default is the
# scenario's (it depends on where the FMU comes from: resolved_isolation).
class PlantSpec(FMUSettings):
    """One plant: a built-in FMU (``fmu = "lorenz"``), a path to an ``.fmu`` file, or a
    recorded log replayed open loop (``replay = "forces.csv"``: a time column, by default
    the first or ``time_column``, plus value columns; ``inputs`` are accepted and ignored).

    With ``kind = "me"`` the plant adapter integrates the Model Exchange FMU between
    communication points: ``integrator = "cvode"`` (relative ``tolerance``) or ``"rk4"``
    (fixed step ``integrator_step``, default the communication step).

    ``images`` (an FMU plant only) records the image files the FMU writes, see
    `ImagesSpec`.

    ``isolation`` runs the FMU in the run's process (``"none"``) or in a worker process of
    its own (``"process"``), where a crash, an ``exit()`` or a hang of the FMU fails the
    run with one line instead of ending it; see `resolved_isolation` for the default.
    """

    model_config = ConfigDict(extra="forbid", frozen=True,
                              json_schema_extra=lambda schema: _plant_keys_first(schema))

    name: str = Field(pattern=r"^[A-Za-z_][A-Za-z0-9_\-]*$", description=(
        "Plant name, used as name.variable and in the log channel /plant/<name>."))
    fmu: str | None = Field(None, description=(
        '"lorenz" or "plate" (built in, built from source when needed) or a path to any .fmu,'
        " relative to the scenario file."))
    replay: str | None = Field(None, description=(
        "Instead of fmu: a recorded log (CSV: a header, a time column, then value columns; "
        "e.g. a DNS force log or replay --export-csv output) replayed open loop, as a path "
        'relative to the scenario file, or "plate_force_log" (the shipped plate log); outputs '
        "default to every value column, inputs are accepted and ignored. FMU keys (kind, "
        "parameters, ...) are errors here."))
    time_column: str | None = Field(None, description=(
        "Only with replay: the time column (default: the first)."))
    fmi_version: Literal["2.0", "3.0"] | None = Field(None, description=(
        'Which build of a built-in FMU, "2.0" or "3.0" (a number such as --set '
        "plants.lorenz.fmi_version=3.0 gives is read the same); for a file it must match the "
        "FMU."))
    inputs: list[str] | None = Field(None, description=(
        "Variables to drive (default: every input of the FMU whose values are numbers: "
        "Real, Integer, Boolean, Enumeration and FMI 3's Float32, Int8..UInt64, scalars "
        "and arrays; an array's elements are then named name[1], name[2], ...)."))
    outputs: list[str] | None = Field(None, description=(
        "Variables to read (default: every output of the FMU whose values are numbers, as "
        "for inputs)."))
    parameters: dict[str, Value] = Field({}, description=(
        "Name -> value, set before initialisation; each must be settable in the "
        "modelDescription (the Lorenz FMU: sigma rho beta x0 y0 z0 rk4_step); a list for an "
        "array, hexadecimal digits for a Binary."))
    start_values: dict[str, Value] = Field({}, description=(
        "Name -> start value, set before initialisation; each must be settable in the "
        "modelDescription; an input's start value holds until something drives it."))
    isolation: Literal["none", "process"] | None = Field(None, description=(
        FMUSettings.model_fields["isolation"].description + ' Default: "process" for an FMU '
        'file and the plate, "none" for the Lorenz FMU (its step takes microseconds; a '
        "worker triples that)."))
    images: ImagesSpec | None = Field(None, description=(
        "Record the image files the FMU writes (FMU plants only; FMI 2.0 has no binary "
        "variables): the runner passes a fresh directory in the string parameter, logs every "
        "image that appears there (<anything>_<time>.png/.jpg/.webp) as "
        "foxglove.CompressedImage at its time, deletes it, and removes the directory after "
        "the run. The parameter must not also be set in parameters. The plate scenarios use "
        "it for vorticity images."))
    description: str = Field("", description="Free text.")

    @field_validator("fmi_version", mode="before")
    @classmethod
    def _version_as_text(cls, value: Any) -> Any:
        # ``--set plants.x.fmi_version=3.0`` reads as the TOML number 3.0
        if isinstance(value, int | float) and not isinstance(value, bool):
            return f"{float(value):.1f}"
        return value

    @model_validator(mode="after")
    def _settings_that_apply(self) -> PlantSpec:  # replaces FMUSettings' own (same name)
        if (self.fmu is None) == (self.replay is None):
            raise ValueError("give exactly one of 'fmu' or 'replay'")
        def changed(*names: str) -> list[str]:
            return sorted(n for n in names if getattr(self, n) != PlantSpec.model_fields[n]
                          .get_default(call_default_factory=True))

        if self.replay is not None:
            given = changed(*_FMU_KEYS)
            if given:
                raise ValueError(f"{', '.join(given)} only apply to an FMU plant, not to "
                                 "'replay'")
            return self
        if self.time_column is not None:
            raise ValueError("'time_column' only applies to a 'replay' plant")
        if self.isolation is None:
            # the resolved value, so that the log's /run/config says where the FMU ran
            object.__setattr__(self, "isolation", self.resolved_isolation)
        self.check_what_applies()
        if self.images is not None and self.images.parameter in {**self.parameters,
                                                                  **self.start_values}:
            raise ValueError(f"{self.images.parameter!r} is set by 'images' (the runner "
                             "passes the image directory): remove it from the parameters")
        return self

    @property
    def resolved_isolation(self) -> str:
        """``isolation``, or its default: the built-in FMU's own (``"none"`` for lorenz,
        ``"process"`` for plate), ``"process"`` for an FMU file (code nobody here has seen)."""
        if self.isolation is not None:
            return self.isolation
        if self.fmu in built_in_plants():
            from crm_cosim import builtin

            return builtin.get_fmu_spec(self.fmu).isolation
        return "process"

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
# The strategy tables are the ``to_record()`` tables of the model's strategy objects
# (crm_cosim.model: decomposition, regression); a test keeps their keys and defaults equal.
class PinvDecomposition(_Spec):
    """``PseudoInverse()``: per feature, ``w_{i,:} = x_i · pinv(c_{i,:})`` (the authors')."""

    kind: Literal["pinv"] = Field(description='Selects this decomposition: "pinv".')


class IdwDecomposition(_Spec):
    """``InverseDistance(power)``: weights ``∝ ‖x − c_k‖^(−power)``, shared by the features."""

    kind: Literal["idw"] = Field(description='Selects this decomposition: "idw".')
    power: PositiveFloat = Field(2.0, description="Exponent of the inverse distance.")


class KnnDecomposition(_Spec):
    """``NearestCentroids(n_neighbors, power)``: inverse-distance weights over the nearest
    centroids only."""

    kind: Literal["knn"] = Field(description='Selects this decomposition: "knn".')
    n_neighbors: PositiveInt = Field(3, description="How many nearest centroids carry weight.")
    power: PositiveFloat = Field(2.0, description="Exponent of the inverse distance.")


class LassoDecomposition(_Spec):
    """``SparseCoding(alpha)``: sparse weights by a Lasso of x onto the centroids."""

    kind: Literal["lasso"] = Field(description='Selects this decomposition: "lasso".')
    alpha: Annotated[float, Field(ge=0.0)] = Field(1e-3, description=(
        "The L1 penalty α of the weights."))


DecompositionTable = Annotated[
    PinvDecomposition | IdwDecomposition | KnnDecomposition | LassoDecomposition,
    Field(discriminator="kind"),
]


class LstsqOptimizer(_Spec):
    """``LeastSquares()``: plain least squares."""

    kind: Literal["lstsq"] = Field(description='Selects this optimizer: "lstsq".')


class StlsqOptimizer(_Spec):
    """``STLSQ(threshold, max_iter)``: sequentially thresholded least squares."""

    kind: Literal["stlsq"] = Field(description='Selects this optimizer: "stlsq".')
    threshold: Annotated[float, Field(ge=0.0)] = Field(0.05, description=(
        "λ: coefficients with |ξ| < λ are zeroed and the rest refitted (0: least squares)."))
    max_iter: PositiveInt = Field(20, description="Thresholding rounds at most.")


class LassoOptimizer(_Spec):
    """``Lasso(alpha)``: scikit-learn's coordinate-descent Lasso."""

    kind: Literal["lasso"] = Field(description='Selects this optimizer: "lasso".')
    alpha: Annotated[float, Field(ge=0.0)] = Field(1e-3, description=(
        "The L1 penalty α of the coefficients."))


OptimizerTable = Annotated[
    LstsqOptimizer | StlsqOptimizer | LassoOptimizer,
    Field(discriminator="kind"),
]


class ModelSpec(_Spec):
    """A model identified from the samples of the ``fit`` phases.

    ``features`` and ``inputs`` are plant variables (``plant.var``, or ``var`` when only one
    plant has it).  Without ``inputs`` the model is autonomous (a plant with no inputs, or
    one observed only): it is fitted, tested and recorded, but no controller can use it.
    The remaining keys are the model's hyper-parameters; those that do not apply to a model
    type are ignored by it.
    """

    type: Literal["crm", "sindyc", "dmdc"] = Field("crm", description='"crm", "sindyc" or "dmdc".')
    features: list[str] = Field(min_length=1, description=(
        "Plant variables the model describes (var, or plant.var when several plants have it);"
        " a model reads one plant."))
    inputs: list[str] = Field([], description=(
        "Plant inputs of the model; empty: the model is autonomous (fitted, tested, recorded "
        "and replayed like any other, but no controller can use it), as for an FMU without "
        "inputs."))
    fit: list[str] = Field(min_length=1, description=(
        "Phases the model is fitted on (consecutive; fitted right after the last one)."))
    test: list[str] = Field([], description="Phases the model is validated on.")
    n_clusters: PositiveInt | Literal["auto"] = Field(10, description=(
        'K, or "auto": the elbow of J_i/J_T over k_range, i.e. the smallest K after which one'
        " more cluster raises J_i/J_T by less than 0.01 (k-means with n_init restarts per K; "
        "--refit repeats the choice)."))
    k_range: tuple[PositiveInt, PositiveInt] = Field((2, 20), description=(
        '[low, high]: the K tried for n_clusters = "auto" and for the k_selection curve.'))
    k_selection: bool = Field(True, description=(
        "Compute the J_i/J_T and BIC curve over k_range after the fit, for /model and the "
        "plots (about 0.7 s for the Lorenz data, k-means with at most 3 restarts per K). With"
        ' n_clusters = "auto" the logged curve is the one K was chosen on (computed once).'))
    poly_order: PositiveInt = Field(2, description="Library degree p.")
    n_init: PositiveInt = Field(10, description="k-means restarts.")
    decomposition: Literal["pinv", "idw", "knn", "lasso"] | DecompositionTable = Field(
        "pinv", description=(
            "How cluster coefficients are computed (crm): \"pinv\" (the authors'), \"idw\" "
            '(inverse distance), "knn", "lasso" (sparse), with their default parameters; or '
            'a table with its parameters, e.g. {kind = "knn", n_neighbors = 5}. The names '
            "and tables are those of the decomposition argument of ClusterRegressionModel."))
    optimizer: Literal["lstsq", "stlsq", "lasso"] | OptimizerTable | None = Field(
        None, description=(
            '"lstsq", "stlsq" or "lasso": the regression of the coefficient dynamics (crm, '
            "sindyc; λ from threshold); or a table with its parameters, e.g. "
            '{kind = "stlsq", threshold = 0.1}. Default: the model\'s own, as in Python '
            '(crm: "lstsq"; sindyc: "stlsq" with threshold 0.05; with threshold > 0, '
            '"stlsq" for sindyc, "lstsq" with that λ for crm).'))
    threshold: Annotated[float, Field(ge=0.0)] = Field(0.0, description=(
        "λ of a named optimizer: the STLSQ threshold, the Lasso α (0: least squares). "
        "Without an optimizer name, a threshold > 0 selects STLSQ for SINDYc. With an "
        "optimizer table, give λ in the table."))
    qr_tol: PositiveFloat = Field(1e-10, description="QR pivot tolerance of the library pruning.")
    differentiation: Literal["central4", "central2"] = Field("central4", description=(
        "How the model estimates the time derivative of its latent trajectory (the CRM: of "
        "its cluster coefficients; SINDYc: of the features): the models' differentiation "
        'strategy, "central4" (FiniteDifference(order=4), their default) or "central2" '
        "(order 2), the same name in Python (differentiation=...). DMDc, a discrete map, "
        "uses none."))
    rank: PositiveInt | None = Field(None, description="DMDc SVD rank (default: full).")
    valid_time_tolerance: PositiveFloat = Field(0.2, description=(
        "Valid prediction time: how long the test-phase error stays below this fraction of "
        "the data's RMS spread."))

    @field_validator("k_range")
    @classmethod
    def _k_range_ordered(cls, k_range: tuple[int, int]) -> tuple[int, int]:
        low, high = k_range
        if low > high or high < 2:
            raise ValueError("expected [low, high] with low <= high and high >= 2")
        return k_range

    @model_validator(mode="after")
    def _threshold_in_one_place(self) -> ModelSpec:
        if self.optimizer is not None and not isinstance(self.optimizer, str) \
                and self.threshold != 0.0:
            raise ValueError("with an optimizer table, give its threshold (stlsq) or alpha "
                             "(lasso) in the table, not as model.threshold")
        if self.optimizer == "lstsq" and self.threshold != 0.0:
            raise ValueError("threshold is the λ of \"stlsq\" and the α of \"lasso\"; "
                             "least squares (\"lstsq\") has none")
        return self



# --- controllers and targets ------------------------------------------------------------
# The targets' tables are the targets' own settings classes, and the controller's table
# extends the MPC's settings (crm_cosim.control.settings): a scenario validates into
# exactly the objects the controller takes, each key documented where the component is.
class _ControllerKind(_Spec):
    """What a controller is and what it controls (the first keys of its table)."""

    type: Literal["mpc"] = Field("mpc", description=(
        'The controller: "mpc" (the cluster-model MPC).'))
    model: str = Field("model", description='Model to control with ("model" = the [model] table).')


class ControllerSpec(MPCSettings, _ControllerKind):
    """The cluster-model MPC (paper Section 2.3) driving ``model``'s inputs."""

    unforced_baseline: bool = Field(True, description=(
        "Simulate the unforced plant over this controller's windows for the summary's "
        "unforced: rows (false for expensive plants)."))
    baseline_phase: str | None = Field(None, description=(
        "A phase (e.g. the unactuated \"baseline\") the summary compares this controller's "
        "plant signals with: change of each output's mean and standard deviation (default: "
        "the unforced baseline run, when there is one)."))
    reach_radius: PositiveFloat = Field(1.0, description=(
        "Distance to the target (feature units) that counts as reached for the summary's time"
        " to stay within (the plate scenarios: 0.05)."))
    target: TargetSpec = Field(description=(
        "The target table: kind point, cluster, feature_goal, lobe, hopping or flipper."))


# --- phases and the scenario ------------------------------------------------------------
class PhaseSpec(_Spec):
    """One phase: ``duration`` seconds under an ``excitation`` signal, ``controller``(s),
    or neither: then the plants run free, their inputs keep the values they have (the
    FMU's start values until a phase drives them), as for a warm-up or an observation-only
    plant without inputs.

    ``inputs`` are the plant inputs the excitation drives (default: every plant input that
    no connection drives).
    """

    name: str = Field(pattern=r"^[A-Za-z0-9_\-]+$", description=(
        "Phase name, unique; fit, test and controller references use it."))
    duration: PositiveFloat = Field(description=(
        "Duration, a multiple of step_size. Phases run in order on the same plant state; with"
        " neither excitation nor controller the plants run free, their inputs keeping the "
        "values they have (the FMU's start values until a phase drives them, then the last "
        "value of the phase before): a warm-up, an unforced stretch, or the only kind of "
        "phase a plant without inputs has."))
    excitation: SignalSpec | None = Field(None, description=(
        "A signal table driving the phase's inputs (an excitation with nothing to drive is an"
        " error)."))
    controller: str | list[str] | None = Field(None, description=(
        "Instead of excitation: a controller name, or a list of names run together (one per "
        "plant)."))
    inputs: list[str] | None = Field(None, description=(
        "The plant inputs the excitation drives (default: every plant input that no "
        "connection drives)."))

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
    """Seeds: ``random_state`` (the models' k-means restarts, passed as their
    ``random_state``), ``excitation`` (random signals)."""

    random_state: Annotated[int, Field(ge=0, le=2**32 - 1)] = Field(0, description=(
        "The models' random_state: the k-means seed (also for refits)."))  # k-means' range
    excitation: Annotated[int, Field(ge=0)] = Field(0, description="Seed of random signals.")


class Scenario(_Spec):
    """A validated scenario.  ``source`` is the file it came from (set by the loader)."""

    name: str = Field("", description="Run name, used in the log name (default: the file stem).")
    description: str = Field("", description="Free text.")
    step_size: PositiveFloat = Field(description="Communication step (required).")
    time_unit: str = Field(default="s", min_length=1, max_length=16, description=(
        "Unit of the time axis in the printed summary and validate (the plate scenarios: "
        '"c/U", convective times). Durations, periods and step_size are in this unit.'))
    log: str | None = Field(None, description=(
        "Log path, relative to the working directory; {name} and {utc} are substituted "
        "(default logs/<name>-<UTC>.mcap; --output wins). A time-stamped name that exists "
        "already (two runs in the same second) gets -2, -3, ...; a fixed name is "
        "overwritten."))
    seeds: Seeds = Field(Seeds(), description="Seeds of the k-means and of random signals.")
    plants: list[PlantSpec] = Field(min_length=1, description=(
        "The plants (at least one, unique names)."))
    connections: list[tuple[str, str]] = Field([], description=(
        '[["plantA.output", "plantB.input"], ...]: outputs copied to inputs at every step '
        "(one-step delay)."))
    phases: list[PhaseSpec] = Field(min_length=1, description=(
        "The phases, run in order (at least one, unique names)."))
    model: ModelSpec | None = Field(None, description='The model, named "model".')
    models: dict[str, ModelSpec] = Field({}, description="Further models by name.")
    controller: ControllerSpec | None = Field(None, description=(
        'The controller, named "controller".'))
    controllers: dict[str, ControllerSpec] = Field({}, description=(
        "Further controllers by name (one per plant)."))
    source: str = Field("", description=(
        "The file the scenario came from (set by the loader, not written in a file)."))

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

    def prediction_horizon(self, model: str) -> float | None:
        """The longest prediction horizon (n_p × period) of the controllers that use
        ``model``, or ``None`` if none does."""
        horizons = [c.n_p * c.period for c in self.all_controllers.values()
                    if c.model == model]
        return max(horizons) if horizons else None

    @property
    def duration(self) -> float:
        """Total simulated time of all phases."""
        return sum(p.duration for p in self.phases)


def scenario_json_schema() -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of scenario files, for editors (``crm-cosim schema``)
    and the documentation's key table: `Scenario`'s, less ``source``, which the
    loader sets and a file must not."""
    schema = Scenario.model_json_schema()
    schema["properties"].pop("source")
    schema.pop("title", None)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "crm-cosim scenario file", **schema}

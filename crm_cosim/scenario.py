"""Scenario files: TOML → a validated :class:`Scenario`.

A scenario describes a whole experiment: the plants (built-in or any FMU), the
communication step, an ordered list of phases (each an excitation signal or a controller),
the model(s) fitted on named phases, the controller(s) and their targets, seeds and the
log path.  Every mistake is reported as one :class:`~crm_cosim.errors.ScenarioError` line
naming the file, the key path and what was expected.  See the README (section "Scenario
files") for every key.

Example::

    scenario = load_scenario("scenarios/lorenz_fixed_point.toml",
                             overrides=["model.n_clusters=8"])
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    PositiveInt,
    ValidationError,
    field_validator,
    model_validator,
)

from crm_cosim.cosim import fmi
from crm_cosim.errors import ScenarioError


def built_in_plants() -> tuple[str, ...]:
    """Names of the built-in FMUs (from the registry in :mod:`crm_cosim.fmus`)."""
    from crm_cosim import fmus

    return fmus.registered_fmus()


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
    order: PositiveInt = 2
    n_init: PositiveInt = 10
    coefficients: Literal["pinv", "inverse_distance", "knn", "sparse"] = "pinv"
    regression: Literal["lstsq", "stlsq", "lasso"] = "lstsq"
    threshold: Annotated[float, Field(ge=0.0)] = 0.0
    qr_tolerance: PositiveFloat = 1e-10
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
    goal: Literal["max", "min"]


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
    assigned to it (or within ``tolerance`` of its centroid when given).
    """

    kind: Literal["hopping"]
    clusters: list[Annotated[int, Field(ge=0)]] = []
    between: list[Literal["left", "right"]] = []
    feature: str = "x"
    tolerance: PositiveFloat | None = None
    repeat: bool = True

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


# --- loading ------------------------------------------------------------------------------
_UNION_FIELDS = ("excitation", "target", "then")


def _key_path(loc: Sequence[Any], tags: Iterable[str] = ()) -> str:
    """``('phases', 0, 'excitation', 'schroeder', 'period')`` → ``phases[0].excitation.period``
    (pydantic puts the tag of a discriminated union right after the union's key)."""
    path = ""
    skip = set(tags)
    for position, part in enumerate(loc):
        previous = loc[position - 1] if position else None
        in_terms = isinstance(previous, int) and position > 1 and loc[position - 2] == "terms"
        if isinstance(part, int):
            path += f"[{part}]"
        elif part in skip and (previous in _UNION_FIELDS or in_terms):
            continue
        elif str(part).startswith("function-") or "[" in str(part):
            continue
        else:
            path += ("." if path else "") + str(part)
    return path or "(top level)"


_UNION_TAGS = ("schroeder", "cubic_sine", "sine", "chirp", "prbs", "constant", "sum", "point",
               "cluster", "feature_goal", "lobe", "hopping", "flipper", "str", "list[str]")


def _number(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


#: the schema library's error kinds in our words ("expected ..."), by pydantic error type
_EXPECTED = {
    "greater_than": lambda c: f"expected a number > {_number(c['gt'])}",
    "greater_than_equal": lambda c: f"expected a number >= {_number(c['ge'])}",
    "less_than": lambda c: f"expected a number < {_number(c['lt'])}",
    "less_than_equal": lambda c: f"expected a number <= {_number(c['le'])}",
    "int_type": lambda c: "expected an integer",
    "int_parsing": lambda c: "expected an integer",
    "int_from_float": lambda c: "expected an integer",
    "float_type": lambda c: "expected a number",
    "float_parsing": lambda c: "expected a number",
    "bool_type": lambda c: "expected true or false",
    "bool_parsing": lambda c: "expected true or false",
    "string_type": lambda c: "expected a string",
    "list_type": lambda c: "expected a list",
    "tuple_type": lambda c: "expected a list",
    "dict_type": lambda c: "expected a table",
    "model_type": lambda c: "expected a table",
    "model_attributes_type": lambda c: "expected a table",
    "literal_error": lambda c: f"expected {c['expected']}",
    "too_short": lambda c: f"expected at least {c['min_length']} "
                           f"item{'s' if c['min_length'] != 1 else ''}",
    "too_long": lambda c: f"expected at most {c['max_length']} "
                          f"item{'s' if c['max_length'] != 1 else ''}",
    "string_too_short": lambda c: f"expected at least {c['min_length']} "
                                  f"character{'s' if c['min_length'] != 1 else ''}",
    "string_too_long": lambda c: f"expected at most {c['max_length']} characters",
    "string_pattern_mismatch": lambda c: f"expected a name matching {c['pattern']}",
}


def _expectation(error: dict[str, Any]) -> str:
    """What the key expected, in our words (not the schema library's)."""
    wording = _EXPECTED.get(error["type"])
    if wording is not None:
        try:
            return wording(error.get("ctx") or {})
        except KeyError:
            pass
    message = re.sub(r"^(Value error|Assertion failed), ", "", str(error["msg"]))
    return re.sub(r"^Input should be ", "expected ", message)


def _describe(error: dict[str, Any]) -> str:
    kind = error["type"]
    given = error.get("input")
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "missing required key"
    message = _expectation(error)
    if kind == "union_tag_invalid":
        context = error.get("ctx", {})
        return (f"expected {context.get('discriminator', 'a tag')} to be one of "
                f"{context.get('expected_tags', '')} (got {context.get('tag')!r})")
    if kind == "union_tag_not_found":
        return f"missing key {error.get('ctx', {}).get('discriminator', 'type')}"
    if isinstance(given, dict | list):
        return message
    return f"{message} (got {given!r})"


#: how pydantic names the members of a plain (not discriminated) union in an error's loc
_MEMBER_TAG = re.compile(r"^(constrained-[a-z]+|float|int|bool|str|none|[a-z_-]+\[.*\])$")


def _member_index(loc: Sequence[Any]) -> int | None:
    for index, part in enumerate(loc):
        if isinstance(part, str) and _MEMBER_TAG.match(part) and index > 0:
            return index
    return None


def _union_message(key: str, branches: list[dict[str, Any]], depth: int) -> str:
    """One line for a value no member of a union accepts: the member that got furthest
    (e.g. a bad item inside a matrix), else every member's expectation."""
    longest = max(len(b["loc"]) for b in branches)
    if longest > depth + 1:
        deepest = next(b for b in branches if len(b["loc"]) == longest)
        loc = list(deepest["loc"][:depth]) + list(deepest["loc"][depth + 1:])
        return f"{_key_path(loc, _UNION_TAGS)}: {_describe(deepest)}"
    expected: list[str] = []
    for branch in branches:
        text = re.sub(r"^expected ", "", _expectation(branch).split(",")[0])
        if text not in expected:
            expected.append(text)
    return f"{key}: expected {' or '.join(expected)} (got {branches[0].get('input')!r})"


def _format_validation_error(file: str, error: ValidationError) -> str:
    errors = error.errors()
    first = errors[0]
    loc = list(first["loc"])
    if first["type"] == "extra_forbidden" and loc:
        key = loc[-1]
        where = _key_path(loc[:-1], _UNION_TAGS)
        parent = "" if where == "(top level)" else f" in {where}"
        return f"{file}: unknown key {key!r}{parent}"
    depth = _member_index(loc)
    if depth is not None:  # pydantic reports each member of the union separately
        prefix = tuple(loc[:depth])
        branches = [e for e in errors if tuple(e["loc"][:depth]) == prefix
                    and _member_index(e["loc"]) == depth]
        message = _union_message(_key_path(prefix, _UNION_TAGS), branches, depth)
        more = len(errors) - len(branches)
    else:
        message = f"{_key_path(loc, _UNION_TAGS)}: {_describe(first)}"
        more = len(errors) - 1
    suffix = f" (and {more} more error{'s' if more > 1 else ''})" if more else ""
    return f"{file}: {message}{suffix}"


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"a.b[0].c=value"`` → (``["a", "b", "0", "c"]``, value parsed as TOML, else str)."""
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE (e.g. model.n_clusters=8)")
    key, raw = text.split("=", 1)
    key = key.strip()
    parts = [p for p in re.split(r"\.|\[|\]", key) if p]
    if not parts:
        raise ScenarioError(f"--set {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError as error:
        if raw.strip().startswith(("{", "[", '"', "'")):  # meant as TOML, not a bare word
            reason = re.sub(r" \(at line \d+, column \d+\)", "", str(error))
            raise ScenarioError(f"--set {text!r}: the value is not valid TOML ({reason})"
                                ) from None
        value = raw.strip()
    return parts, value


def apply_override(data: dict[str, Any], parts: list[str], value: Any, text: str) -> None:
    """Set ``value`` at key path ``parts`` in the raw TOML data (lists by index or name)."""
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = _override_path(parts[:depth + 1])
        if isinstance(node, list):
            index = _list_index(node, part)
            if index is None:
                raise ScenarioError(f"--set {text}: {where}: no list item {part!r} (give an "
                                    f"index 0..{len(node) - 1} or a name)")
            if last:
                node[index] = value
            else:
                node = node[index]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(f"--set {text}: {_override_path(parts[:depth])} is a value, not a "
                                f"table")


def _override_path(parts: Sequence[str]) -> str:
    """``["phases", "5", "duration"]`` → ``phases[5].duration``."""
    path = ""
    for part in parts:
        path += f"[{part}]" if re.fullmatch(r"-?\d+", part) else ("." if path else "") + part
    return path


def _list_index(items: list[Any], part: str) -> int | None:
    if re.fullmatch(r"-?\d+", part):
        index = int(part)
        return index if -len(items) <= index < len(items) else None
    for index, item in enumerate(items):
        if isinstance(item, dict) and item.get("name") == part:
            return index
    return None


def load_scenario(path: str | Path, overrides: Sequence[str] = (),
                  check_fmus: bool = True) -> Scenario:
    """Read, override, validate a scenario file; with ``check_fmus`` also check that every
    FMU exists and that every variable named exists in its modelDescription."""
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{file}: scenario file not found") from None
    except (OSError, UnicodeDecodeError) as error:
        raise ScenarioError(f"{file}: cannot read scenario file: {error}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{file}: invalid TOML: {error}") from None
    for item in overrides:
        parts, value = parse_override(item)
        apply_override(data, parts, value, item)
    data.setdefault("name", path.stem)
    if "source" in data:
        raise ScenarioError(f"{file}: unknown key 'source'")
    data["source"] = file
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as error:
        raise ScenarioError(_format_validation_error(file, error)) from None
    check_consistency(scenario)
    if check_fmus:
        check_plant_variables(scenario)
    return scenario


# --- cross checks ---------------------------------------------------------------------------
def _fail(scenario: Scenario, key: str, message: str) -> ScenarioError:
    return ScenarioError(f"{scenario.source or 'scenario'}: {key}: {message}")


def _is_multiple(value: float, step: float) -> bool:
    ratio = value / step
    return abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) and round(ratio) >= 1


#: fewest samples a model is fitted on (the derivative stencil and the regression need some)
_MIN_FIT_SAMPLES = 10


def check_consistency(scenario: Scenario) -> None:
    """Checks across keys: references between phases, models, controllers; periods."""
    phase_names = [p.name for p in scenario.phases]
    models = scenario.all_models
    controllers = scenario.all_controllers
    model_keys = {"model": "model", **{n: f"models.{n}" for n in scenario.models}}
    controller_keys = {"controller": "controller",
                       **{n: f"controllers.{n}" for n in scenario.controllers}}
    for index, phase in enumerate(scenario.phases):
        if phase.duration >= scenario.step_size and not _is_multiple(phase.duration,
                                                                     scenario.step_size):
            raise _fail(scenario, f"phases[{index}].duration",
                        f"expected a multiple of step_size = {scenario.step_size:g}, got "
                        f"{phase.duration:g}")
    steps = {p.name: round(p.duration / scenario.step_size) for p in scenario.phases}
    for name, spec in models.items():
        key = model_keys[name]
        for field in ("fit", "test"):
            for phase in getattr(spec, field):
                if phase not in phase_names:
                    raise _fail(scenario, f"{key}.{field}",
                                f"unknown phase {phase!r} (phases: {', '.join(phase_names)})")
        n_samples = sum(steps[phase] for phase in spec.fit)
        if n_samples < _MIN_FIT_SAMPLES:
            raise _fail(scenario, f"{key}.fit",
                        f"the phases {', '.join(spec.fit)} give {n_samples} samples at step "
                        f"{scenario.step_size:g}; a fit needs at least {_MIN_FIT_SAMPLES}")
        largest_k = spec.n_clusters if spec.n_clusters != "auto" else spec.k_range[1]
        if spec.type == "crm" and largest_k > n_samples:
            what = "n_clusters" if spec.n_clusters != "auto" else "k_range"
            raise _fail(scenario, f"{key}.{what}",
                        f"K = {largest_k} clusters, but the phases {', '.join(spec.fit)} give "
                        f"only {n_samples} samples")
        if len(spec.features) != len(set(spec.features)):
            raise _fail(scenario, f"{key}.features", "features must be distinct")
    for name, spec in controllers.items():
        key = controller_keys[name]
        if spec.model not in models:
            known = ", ".join(models) or "none defined"
            raise _fail(scenario, f"{key}.model",
                        f"unknown model {spec.model!r} (models: {known})")
        if not _is_multiple(spec.period, scenario.step_size):
            raise _fail(scenario, f"{key}.period",
                        f"expected a multiple of step_size = {scenario.step_size:g}, got "
                        f"{spec.period:g}")
        model = models[spec.model]
        if not model.inputs:
            raise _fail(scenario, f"{key}.model",
                        f"model {spec.model!r} has no inputs, so there is nothing to control "
                        f"(give {model_keys[spec.model]}.inputs)")
        target = spec.target
        if target.kind != "point" and model.type != "crm":
            raise _fail(scenario, f"{key}.target",
                        f"a {target.kind!r} target needs a cluster model (type = \"crm\"); "
                        f"model {spec.model!r} is {model.type!r}")
        if isinstance(target, PointTarget) and len(target.point) != len(model.features):
            raise _fail(scenario, f"{key}.target.point",
                        f"expected {len(model.features)} values (one per feature of model "
                        f"{spec.model!r}), got {len(target.point)}")
        feature = getattr(target, "feature", None)
        if feature is not None and _short(feature) not in [_short(f) for f in model.features]:
            raise _fail(scenario, f"{key}.target.feature",
                        f"unknown feature {feature!r} (features: "
                        f"{', '.join(model.features)})")
        for weight, n, what in (("Q", len(model.features), "feature"),
                                ("R_u", len(model.inputs), "input"),
                                ("R_du", len(model.inputs), "input")):
            value = getattr(spec, weight)
            square = isinstance(value, list) and all(isinstance(row, list) for row in value)
            if isinstance(value, list) and (len(value) != n or square and any(
                    len(row) != n for row in value)):
                raise _fail(scenario, f"{key}.{weight}",
                            f"expected a number, {n} diagonal values or a {n}x{n} matrix "
                            f"(one per {what} of model {spec.model!r})")
        bounds = []
        for name in ("u_min", "u_max"):
            value = getattr(spec, name)
            n = len(model.inputs)
            if isinstance(value, list) and len(value) != n:
                raise _fail(scenario, f"{key}.{name}",
                            f"expected a number or {n} values (one per input of model "
                            f"{spec.model!r}), got {len(value)}")
            bounds.append(value if isinstance(value, list) else [value] * n)
        for index, (low, high) in enumerate(zip(*bounds, strict=True)):
            if low > high:
                raise _fail(scenario, f"{key}.u_min",
                            f"u_min ({low:g}) exceeds u_max ({high:g})"
                            + (f" for input {index}" if len(bounds[0]) > 1 else ""))
    fitted_at: dict[str, int] = {}
    for name, spec in models.items():
        fitted_at[name] = max(phase_names.index(p) for p in spec.fit)
    for index, phase in enumerate(scenario.phases):
        for controller in phase.controllers:
            if controller not in controllers:
                known = ", ".join(controllers) or "none defined"
                raise _fail(scenario, f"phases[{index}].controller",
                            f"unknown controller {controller!r} (controllers: {known})")
            model = controllers[controller].model
            if fitted_at[model] >= index:
                raise _fail(scenario, f"phases[{index}].controller",
                            f"controller {controller!r} needs model {model!r}, which is "
                            f"fitted only after phase {scenario.phases[fitted_at[model]].name!r}")
        periods = {controllers[c].period for c in phase.controllers if c in controllers}
        if len(periods) > 1:
            raise _fail(scenario, f"phases[{index}].controller",
                        "controllers running in one phase need the same period, got "
                        + ", ".join(f"{p:g}" for p in sorted(periods)))
        if phase.duration < scenario.step_size:
            raise _fail(scenario, f"phases[{index}].duration",
                        f"expected at least one step ({scenario.step_size:g} s), got "
                        f"{phase.duration:g}")


def _short(name: str) -> str:
    return name.split(".", 1)[1] if "." in name else name


def resolve_fmu_path(scenario: Scenario, plant: PlantSpec) -> Path:
    """The ``.fmu`` file of a plant: the built-in one (built if needed) or the given path,
    relative to the scenario file."""
    if plant.built_in:
        from crm_cosim import fmus

        return Path(fmus.built_in_fmu(plant.fmu, fmi_version=plant.fmi_version or "2.0",
                                      kind=plant.kind.upper()))
    return _relative_to_scenario(scenario, plant.source)


def _relative_to_scenario(scenario: Scenario, file: str) -> Path:
    path = Path(file)
    if not path.is_absolute() and scenario.source:
        path = Path(scenario.source).parent / path
    return path


def _replay_columns(scenario: Scenario, index: int, plant: PlantSpec) -> dict[str, Any]:
    """Variables of a replay plant from its CSV header (the data are read by the plant)."""
    import csv

    path = _relative_to_scenario(scenario, str(plant.replay))
    key = f"plants[{index}].replay"
    try:
        with path.open(newline="") as handle:
            header = [h.strip() for h in next(csv.reader(handle), [])]
    except FileNotFoundError:
        raise _fail(scenario, key, f"replay log not found: {path}") from None
    except (OSError, UnicodeDecodeError) as error:
        raise _fail(scenario, key, f"cannot read {path}: {error}") from None
    time_column = plant.time_column or (header[0] if header else None)
    if time_column not in header:
        raise _fail(scenario, f"plants[{index}].time_column" if plant.time_column else key,
                    f"no time column {time_column!r} in {path} (columns: "
                    f"{', '.join(header) or 'none'})")
    columns = [h for h in header if h != time_column]
    return {"path": path, "fmi_version": None,
            "variables": {"input": list(plant.inputs or []), "output": columns},
            "settable": set(), "all": set(header)}


def plant_variables(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """Per plant: its FMU path, FMI version and variable names by causality.

    Raises :class:`ScenarioError` for a missing or unreadable FMU.
    """
    from crm_cosim.cosim.fmi import missing_binary, read_fmu
    from crm_cosim.errors import FMUError

    result: dict[str, dict[str, Any]] = {}
    for index, plant in enumerate(scenario.plants):
        if plant.replay is not None:
            result[plant.name] = _replay_columns(scenario, index, plant)
            continue
        key = f"plants[{index}].fmu"
        path = resolve_fmu_path(scenario, plant)
        if not path.exists():
            raise _fail(scenario, key, f"FMU file not found: {path}")
        if path.suffix.lower() == ".csv":
            raise _fail(scenario, key, f"{path.name} is a recorded log, not an FMU: "
                        f"replay it with replay = \"{plant.fmu}\" instead of fmu")
        try:  # the same one-line reasons as the plant gives (not a zip, no XML, ...)
            path, description = read_fmu(path)
        except FMUError as error:
            raise _fail(scenario, key, error.one_line()) from None
        version = description.fmiVersion
        if plant.fmi_version is not None and not plant.built_in \
                and not version.startswith(plant.fmi_version.split(".")[0]):
            raise _fail(scenario, f"plants[{index}].fmi_version",
                        f"expected the FMU's version {version}, got {plant.fmi_version}")
        kinds = {"cs": description.coSimulation is not None,
                 "me": description.modelExchange is not None}
        if not kinds[plant.kind]:
            raise _fail(scenario, f"plants[{index}].kind",
                        f"the FMU does not support {plant.kind!r} (supports: "
                        f"{', '.join(k for k, ok in kinds.items() if ok)})")
        problem = missing_binary(path, description, plant.kind)
        if problem:
            raise _fail(scenario, key, f"the FMU {path} {problem}")
        co_simulation = description.coSimulation
        experiment = description.defaultExperiment
        if plant.kind == "cs" and co_simulation is not None \
                and co_simulation.canHandleVariableCommunicationStepSize is False \
                and experiment is not None and experiment.stepSize:
            required = float(experiment.stepSize)
            if not _is_multiple(scenario.step_size, required):
                raise _fail(scenario, "step_size",
                            f"expected a multiple of {required:g} (plant {plant.name!r}, "
                            f"{path.name}, cannot vary its communication step); got "
                            f"{scenario.step_size:g}")
        by_causality: dict[str, list[str]] = {}
        for variable in description.modelVariables:
            by_causality.setdefault(variable.causality or "local", []).append(variable.name)
        # the plant's own defaults: scalar floating-point inputs and outputs
        by_causality["input"] = [v.name for v in fmi.default_io(
            description.modelVariables, "input", version)]
        by_causality["output"] = [v.name for v in fmi.default_io(
            description.modelVariables, "output", version)]
        result[plant.name] = {"path": path, "fmi_version": version,
                              "variables": by_causality,
                              "settable": set(fmi.settable_names(description.modelVariables)),
                              "all": {v.name for v in description.modelVariables},
                              "types": {v.name: v.type for v in description.modelVariables},
                              "model_variables": {v.name: v for v in
                                                  description.modelVariables}}
    return result


def resolve_variable(name: str, io_names: Mapping[str, Sequence[Sequence[str]]], which: int
                     ) -> tuple[str, int]:
    """``"plant.var"``, or a plain ``"var"`` that exactly one plant has, → (plant, column)
    among the inputs (``which = 0``) or outputs (1) of ``io_names[plant]``; a
    ``ValueError`` says what is wrong."""
    what = "input" if which == 0 else "output"
    plant, dot, variable = name.partition(".")
    if dot and plant in io_names:
        names = list(io_names[plant][which])
        if variable not in names:
            raise ValueError(f"plant {plant!r} has no {what} {variable!r} "
                             f"(has: {', '.join(names) or 'none'})")
        return plant, names.index(variable)
    owners = [p for p, names in io_names.items() if name in names[which]]
    if not owners:
        single = len(io_names) == 1
        known = [v if single else f"{p}.{v}" for p, names in io_names.items()
                 for v in names[which]]
        raise ValueError(f"unknown {what} variable {name!r} ({what}s: "
                         f"{', '.join(known) or 'none'})")
    if len(owners) > 1:
        raise ValueError(f"{what} {name!r} is ambiguous (plants {', '.join(owners)}): write "
                         f"'plant.{name}'")
    return owners[0], list(io_names[owners[0]][which]).index(name)


def check_plant_variables(scenario: Scenario) -> dict[str, dict[str, Any]]:
    """Every variable the scenario names exists in its plant's modelDescription (and every
    parameter or start value has a value of the variable's type)."""
    from crm_cosim.cosim.fmi import start_value_setter

    info = plant_variables(scenario)
    io_names: dict[str, tuple[list[str], list[str]]] = {}
    image_topics: dict[str, str] = {}
    for index, plant in enumerate(scenario.plants):
        variables = info[plant.name]["variables"]
        inputs = variables.get("input", [])
        outputs = variables.get("output", [])
        settable = info[plant.name]["settable"]
        described = info[plant.name].get("model_variables")
        for field, what in (("inputs", "input"), ("outputs", "output")):
            for name in getattr(plant, field) or []:
                if described is None:  # a replayed log: its columns are its outputs
                    allowed = inputs if what == "input" else outputs
                    problem = None if name in allowed else "unknown"
                elif name not in described:
                    problem = "unknown"
                else:  # the plant's own rule (fmi.io_problem), so validate agrees with run
                    problem = fmi.io_problem(described[name], what,
                                             info[plant.name]["fmi_version"])
                if problem == "unknown":
                    allowed = inputs if what == "input" else outputs
                    raise _fail(scenario, f"plants[{index}].{field}",
                                f"unknown {what} variable {name!r} of {plant.source} (has: "
                                f"{', '.join(allowed) or 'none'})")
                if problem:
                    raise _fail(scenario, f"plants[{index}].{field}",
                                f"{what} {name!r} of {plant.source} {problem}")
        for field in ("parameters", "start_values"):
            for name in getattr(plant, field):
                if name not in settable:
                    raise _fail(scenario, f"plants[{index}].{field}.{name}",
                                f"not a settable variable of {plant.source} (settable: "
                                f"{', '.join(sorted(settable))})")
                kind = info[plant.name]["types"][name]
                value = getattr(plant, field)[name]
                try:
                    start_value_setter(kind, value, info[plant.name]["fmi_version"]
                                       .startswith("3"))
                except (TypeError, ValueError):
                    raise _fail(scenario, f"plants[{index}].{field}.{name}",
                                f"expected {'an' if kind[0] in 'AEIOU' else 'a'} {kind} value, "
                                f"got {value!r}") from None
        if plant.images is not None:
            topic = plant.image_topic
            if topic in image_topics:
                raise _fail(scenario, f"plants[{index}].images.topic",
                            f"{topic!r} is already the image topic of plant "
                            f"{image_topics[topic]!r}")
            image_topics[str(topic)] = plant.name
            name = plant.images.parameter
            kind = info[plant.name]["types"].get(name) if name in settable else None
            if kind != "String":
                what = "not a settable variable" if kind is None else f"a {kind} variable"
                raise _fail(scenario, f"plants[{index}].images.parameter",
                            f"{name!r} is {what} of {plant.source}; images need the FMU's "
                            "string parameter that names the directory it writes them to")
        io_names[plant.name] = (list(plant.inputs or inputs), list(plant.outputs or outputs))

    def resolve(name: str, key: str, which: int) -> str:
        try:
            return resolve_variable(name, io_names, which)[0]
        except ValueError as error:
            raise _fail(scenario, key, str(error)) from None

    driven = set()
    for index, (source, destination) in enumerate(scenario.connections):
        resolve(source, f"connections[{index}][0]", 1)
        resolve(destination, f"connections[{index}][1]", 0)
        driven.add(resolve_variable(destination, io_names, 0))
    free_inputs = [(p, column) for p, (ins, _) in io_names.items()
                   for column in range(len(ins)) if (p, column) not in driven]
    model_keys = {"model": "model", **{n: f"models.{n}" for n in scenario.models}}
    for name, spec in scenario.all_models.items():
        owners = {resolve(feature, f"{model_keys[name]}.features", 1)
                  for feature in spec.features}
        owners |= {resolve(variable, f"{model_keys[name]}.inputs", 0)
                   for variable in spec.inputs}
        if len(owners) > 1:
            raise _fail(scenario, model_keys[name], f"a model reads one plant, its variables "
                        f"belong to {', '.join(sorted(owners))}")
    for index, phase in enumerate(scenario.phases):
        for variable in phase.inputs or []:
            resolve(variable, f"phases[{index}].inputs", 0)
        if phase.excitation is not None and not phase.inputs and not free_inputs:
            raise _fail(scenario, f"phases[{index}].excitation",
                        "no plant input to excite (the plants have no inputs that a connection "
                        "does not drive): leave 'excitation' out for a free-running phase")
    return info


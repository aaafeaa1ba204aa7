"""Checks across keys (references between phases, models and controllers; periods and
sizes) and against the FMUs a scenario names (files, binaries, variables), using
`crm_cosim.cosim.fmi` only."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from crm_cosim.cosim import fmi
from crm_cosim.cosim.naming import connection_problem, resolve_variable
from crm_cosim.errors import ScenarioError
from crm_cosim.scenario.schema import PlantSpec, PointTarget, Scenario
from crm_cosim.timegrid import steps_in


# --- cross checks ---------------------------------------------------------------------------
def _fail(scenario: Scenario, key: str, message: str) -> ScenarioError:
    return ScenarioError(f"{scenario.source or 'scenario'}: {key}: {message}")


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
    for index, phase in enumerate(scenario.phases):  # the orchestrator's rule, told early
        if steps_in(phase.duration, scenario.step_size) is None:
            expected = (f"at least one step ({scenario.step_size:g} s)"
                        if phase.duration < scenario.step_size else
                        f"a multiple of step_size = {scenario.step_size:g}")
            raise _fail(scenario, f"phases[{index}].duration",
                        f"expected {expected}, got {phase.duration:g}")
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
        if steps_in(spec.period, scenario.step_size) is None:
            raise _fail(scenario, f"{key}.period",
                        f"expected a multiple of step_size = {scenario.step_size:g}, got "
                        f"{spec.period:g}")
        if spec.baseline_phase is not None and spec.baseline_phase not in phase_names:
            raise _fail(scenario, f"{key}.baseline_phase",
                        f"unknown phase {spec.baseline_phase!r} (phases: "
                        f"{', '.join(phase_names)})")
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
        for where, table in ((f"{key}.target", target),
                             (f"{key}.target.then", getattr(target, "then", None))):
            feature = getattr(table, "feature", None)
            if feature is not None and _short(feature) not in [_short(f) for f in
                                                                 model.features]:
                raise _fail(scenario, f"{where}.feature",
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


def unused_tables(scenario: Scenario) -> list[str]:
    """One message per table that is valid but takes no part in the run: a controller no
    phase names in its ``controller`` key (a scenario may fit a model without controlling,
    so an unused model is not one)."""
    keys = {"controller": "controller", **{n: f"controllers.{n}" for n in scenario.controllers}}
    used = {name for phase in scenario.phases for name in phase.controllers}
    return [f"{scenario.source or 'scenario'}: {keys[name]}: no phase uses controller "
            f"{name!r}, so it never runs (name it in a phase: controller = \"{name}\")"
            for name in scenario.all_controllers if name not in used]


def _short(name: str) -> str:
    return name.split(".", 1)[1] if "." in name else name


def resolve_fmu_path(scenario: Scenario, plant: PlantSpec) -> Path:
    """The ``.fmu`` file of a plant: the built-in one (built if needed) or the given path,
    relative to the scenario file."""
    if plant.built_in:
        from crm_cosim import builtin

        return Path(builtin.built_in_fmu(plant.fmu, fmi_version=plant.fmi_version or "2.0",
                                      kind=plant.kind.upper()))
    return _relative_to_scenario(scenario, plant.source)


def resolve_replay_path(scenario: Scenario, plant: PlantSpec) -> Path:
    """The log a replay plant replays: a shipped log by its name (``"plate_force_log"``),
    else the given path, relative to the scenario file."""
    from crm_cosim.builtin.shipped import shipped_log

    return shipped_log(str(plant.replay)) or _relative_to_scenario(scenario, str(plant.replay))


def plant_file(scenario: Scenario, plant: PlantSpec) -> Path:
    """The file a plant runs from: its FMU (see `resolve_fmu_path`) or the log it
    replays (see `resolve_replay_path`)."""
    if plant.fmu is not None:
        return resolve_fmu_path(scenario, plant)
    return resolve_replay_path(scenario, plant)


def _relative_to_scenario(scenario: Scenario, file: str) -> Path:
    path = Path(file)
    if not path.is_absolute() and scenario.source:
        path = Path(scenario.source).parent / path
    return path


@dataclasses.dataclass(frozen=True)
class PlantFileInfo:
    """What a plant's file declares, as the scenario checks read it: the FMU's model
    description, or the replayed log's header.

    ``variables`` lists names by causality (``"input"`` and ``"output"`` are the plant's
    defaults: the scalar floating-point inputs and outputs of an FMU, the value columns of
    a log); ``settable`` the names a parameter or start value may be given for;
    ``types`` the FMI type of each variable; ``model_variables`` FMPy's variables by
    name (``None`` for a log, whose columns are its only variables).
    """

    path: Path
    fmi_version: str | None
    variables: dict[str, list[str]]
    settable: frozenset[str] = frozenset()
    types: dict[str, str] = dataclasses.field(default_factory=dict)
    model_variables: dict[str, Any] | None = None

    @property
    def default_inputs(self) -> list[str]:
        """The inputs a plant exchanges when the scenario names none."""
        return self.variables.get("input", [])

    @property
    def default_outputs(self) -> list[str]:
        """The outputs a plant exchanges when the scenario names none."""
        return self.variables.get("output", [])

    def columns(self, names: Sequence[str], parameters: Mapping[str, Any] | None = None,
                texts: bool = False) -> list[str]:
        """The plant's float columns for variables ``names``: an array variable's elements
        as ``name[i,j]`` (its shape as ``parameters`` may set it), a scalar as itself;
        with ``texts``, its String and Binary variables among ``names`` instead."""
        from crm_cosim.cosim.naming import element_names

        if self.model_variables is None:
            return [] if texts else list(names)
        version = str(self.fmi_version)
        if texts:
            return [n for n in names if n in self.model_variables
                    and not fmi.is_number(self.model_variables[n], version)]
        names = [n for n in names if n not in self.model_variables
                 or fmi.is_number(self.model_variables[n], version)]
        by_reference = {self.model_variables[key].valueReference: value
                        for key, value in (parameters or {}).items()
                        if key in self.model_variables}
        columns: list[str] = []
        for name in names:
            variable = self.model_variables.get(name)
            columns.extend(element_names(name, fmi.shape_of(variable, by_reference))
                           if variable is not None else [name])
        return columns


def _replay_columns(scenario: Scenario, index: int, plant: PlantSpec) -> PlantFileInfo:
    """Variables of a replay plant from its CSV header (the data are read by the plant)."""
    import csv

    path = resolve_replay_path(scenario, plant)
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
    return PlantFileInfo(path, None, {"input": list(plant.inputs or []), "output": columns})


def plant_variables(scenario: Scenario) -> dict[str, PlantFileInfo]:
    """Per plant: its FMU path, FMI version and variable names by causality.

    Raises [`ScenarioError`][crm_cosim.errors.ScenarioError] for a missing or unreadable FMU.
    """
    from crm_cosim.cosim.fmi import missing_binary, read_fmu
    from crm_cosim.errors import FMUError

    result: dict[str, PlantFileInfo] = {}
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
        if not any(kinds.values()):  # FMI 3 Scheduled Execution only
            raise _fail(scenario, key,
                        fmi.kind_offer_line(path, plant.kind, fmi.kinds(description)))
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
            if steps_in(scenario.step_size, required) is None:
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
        result[plant.name] = PlantFileInfo(
            path, version, by_causality,
            settable=frozenset(fmi.settable_names(description.modelVariables)),
            types={v.name: v.type for v in description.modelVariables},
            model_variables={v.name: v for v in description.modelVariables})
    return result


def check_plant_variables(scenario: Scenario) -> dict[str, PlantFileInfo]:
    """Every variable the scenario names exists in its plant's modelDescription (and every
    parameter or start value has a value of the variable's type)."""
    from crm_cosim.cosim.fmi import start_value_setter

    info = plant_variables(scenario)
    io_names: dict[str, tuple[list[str], list[str]]] = {}
    text_names: dict[str, tuple[list[str], list[str]]] = {}
    image_topics: dict[str, str] = {}
    for index, plant in enumerate(scenario.plants):
        found = info[plant.name]
        inputs, outputs = found.default_inputs, found.default_outputs
        settable = found.settable
        described = found.model_variables
        for field, what in (("inputs", "input"), ("outputs", "output")):
            for name in getattr(plant, field) or []:
                if described is None:  # a replayed log: its columns are its outputs
                    allowed = inputs if what == "input" else outputs
                    problem = None if name in allowed else "unknown"
                elif name not in described:
                    problem = "unknown"
                else:  # the plant's own rule (fmi.io_problem), so validate agrees with run
                    problem = fmi.io_problem(described[name], what, str(found.fmi_version))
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
                kind = found.types[name]
                value = getattr(plant, field)[name]
                fmi3 = str(found.fmi_version).startswith("3")
                try:
                    _, converted = start_value_setter(kind, value, fmi3)
                except (TypeError, ValueError):
                    raise _fail(scenario, f"plants[{index}].{field}.{name}",
                                f"expected {'an' if kind[0] in 'AEIOU' else 'a'} {kind} value, "
                                f"got {value!r}") from None
                problem = fmi.value_problem(described[name], converted, fmi3) \
                    if described is not None else None
                if problem:
                    raise _fail(scenario, f"plants[{index}].{field}.{name}", problem)
        if plant.images is not None:
            topic = plant.image_topic
            if topic in image_topics:
                raise _fail(scenario, f"plants[{index}].images.topic",
                            f"{topic!r} is already the image topic of plant "
                            f"{image_topics[topic]!r}")
            image_topics[str(topic)] = plant.name
            name = plant.images.parameter
            kind = found.types.get(name) if name in settable else None
            if kind != "String":
                what = "not a settable variable" if kind is None else f"a {kind} variable"
                raise _fail(scenario, f"plants[{index}].images.parameter",
                            f"{name!r} is {what} of {plant.source}; images need the FMU's "
                            "string parameter that names the directory it writes them to")
        given = {**plant.parameters, **plant.start_values}
        io_names[plant.name] = (found.columns(plant.inputs or inputs, given),
                                found.columns(plant.outputs or outputs, given))
        text_names[plant.name] = (found.columns(plant.inputs or inputs, texts=True),
                                  found.columns(plant.outputs or outputs, texts=True))

    def resolve(name: str, key: str, which: int) -> tuple[str, int]:
        try:
            return resolve_variable(name, io_names, which)
        except ValueError as error:
            raise _fail(scenario, key, str(error)) from None

    def connection_end(name: str, key: str, which: int) -> tuple[str, tuple[str, int]]:
        """``("number", (plant, column))``, or ``("string"/"binary", ...)``."""
        try:
            return "number", resolve_variable(name, io_names, which)
        except ValueError as error:
            try:
                owner, index = resolve_variable(name, text_names, which)
            except ValueError:
                raise _fail(scenario, key, str(error)) from None
            variable = text_names[owner][which][index]
            return info[owner].types[variable].lower(), (owner, index)

    driven = set()
    for index, (source, destination) in enumerate(scenario.connections):
        source_kind, _ = connection_end(source, f"connections[{index}][0]", 1)
        kind, end = connection_end(destination, f"connections[{index}][1]", 0)
        problem = connection_problem(source, source_kind, destination, kind)
        if problem:
            raise _fail(scenario, f"connections[{index}]", problem)
        if kind == "number":
            driven.add(end)
    def is_float(plant: str, column: str) -> bool:  # what an excitation drives by default
        types = info[plant].types
        return not types or types.get(column.split("[")[0]) in fmi.FLOAT_TYPES

    free_inputs = [(p, column) for p, (ins, _) in io_names.items()
                   for column in range(len(ins))
                   if (p, column) not in driven and is_float(p, ins[column])]
    model_keys = {"model": "model", **{n: f"models.{n}" for n in scenario.models}}
    for name, spec in scenario.all_models.items():
        owners = {resolve(feature, f"{model_keys[name]}.features", 1)[0]
                  for feature in spec.features}
        owners |= {resolve(variable, f"{model_keys[name]}.inputs", 0)[0]
                   for variable in spec.inputs}
        if len(owners) > 1:
            raise _fail(scenario, model_keys[name], f"a model reads one plant, its variables "
                        f"belong to {', '.join(sorted(owners))}")
    for index, phase in enumerate(scenario.phases):
        for variable in phase.inputs or []:
            resolve(variable, f"phases[{index}].inputs", 0)
        if phase.excitation is not None and not phase.inputs and not free_inputs:
            raise _fail(scenario, f"phases[{index}].excitation",
                        "no plant input to excite (the plants have no floating-point inputs "
                        "that a connection does not drive; name integer or Boolean ones in "
                        "the phase's 'inputs'): leave 'excitation' out for a free-running "
                        "phase")
    return info

"""Scenario files: TOML → a validated `Scenario`.

A scenario describes a whole experiment: the plants (built-in or any FMU), the
communication step, an ordered list of phases (each an excitation signal or a controller),
the model(s) fitted on named phases, the controller(s) and their targets, seeds and the
log path.  Every mistake is reported as one [`ScenarioError`][crm_cosim.errors.ScenarioError] line
naming the file, the key path and what was expected.  Modules: `schema` (the
tables), `load` (file, overrides, error lines), `checks` (across keys and
against the FMUs).

Example::

    scenario = load_scenario("scenarios/lorenz_fixed_point.toml",
                             overrides=["model.n_clusters=8"])
"""

from crm_cosim.scenario.checks import (
    check_consistency,
    check_plant_variables,
    plant_variables,
    resolve_fmu_path,
)
from crm_cosim.scenario.load import (
    apply_override,
    load_scenario,
    parse_override,
)
from crm_cosim.scenario.schema import (
    ChirpSpec,
    ClusterTarget,
    ConstantSpec,
    ControllerSpec,
    CubicSineSpec,
    FeatureGoalTarget,
    FlipperTarget,
    HoppingTarget,
    ImagesSpec,
    LobeTarget,
    ModelSpec,
    PhaseSpec,
    PlantSpec,
    PointTarget,
    PRBSSpec,
    Scenario,
    SchroederSpec,
    Seeds,
    SignalSpec,
    SineSpec,
    SumSpec,
    TargetSpec,
    built_in_plants,
)

__all__ = [
    "ChirpSpec",
    "ClusterTarget",
    "ConstantSpec",
    "ControllerSpec",
    "CubicSineSpec",
    "FeatureGoalTarget",
    "FlipperTarget",
    "HoppingTarget",
    "ImagesSpec",
    "LobeTarget",
    "ModelSpec",
    "PRBSSpec",
    "PhaseSpec",
    "PlantSpec",
    "PointTarget",
    "Scenario",
    "SchroederSpec",
    "Seeds",
    "SignalSpec",
    "SineSpec",
    "SumSpec",
    "TargetSpec",
    "apply_override",
    "built_in_plants",
    "check_consistency",
    "check_plant_variables",
    "load_scenario",
    "parse_override",
    "plant_variables",
    "resolve_fmu_path",
]

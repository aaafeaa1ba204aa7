"""One rule per question about a model description (crm_cosim.cosim.fmi), and the scenario
checks (``crm-cosim validate``) and the plant (``run``) agree on every variable."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from crm_cosim.builtin import built_in_fmu
from crm_cosim.cosim import fmi
from crm_cosim.cosim.fmi import read_fmu
from crm_cosim.cosim.fmu_plant import open_fmu_plant
from crm_cosim.errors import FMUError, ScenarioError
from crm_cosim.scenario import load_scenario

FIXED_POINT = Path(__file__).resolve().parents[2] / "scenarios" / "lorenz_fixed_point.toml"


def variable(causality: str, variability: str = "continuous", initial: str | None = None,
             type_: str = "Real") -> SimpleNamespace:
    return SimpleNamespace(name="v", causality=causality, variability=variability,
                           initial=initial, type=type_, dimensions=[])


@pytest.mark.parametrize(
    ("described", "settable"),
    [
        (variable("parameter", "fixed"), True),
        (variable("parameter", "tunable"), True),
        (variable("structuralParameter", "fixed"), True),  # FMI 3.0
        (variable("input"), True),
        (variable("local", initial="exact"), True),   # a state's start value
        (variable("output", initial="approx"), True),
        (variable("local"), False),                   # default initial: calculated
        (variable("output", initial="calculated"), False),
        (variable("calculatedParameter", "fixed", initial="calculated"), False),
        (variable("local", "constant", initial="exact"), False),
        (variable("independent"), False),             # time
    ],
)
def test_settable_follows_the_standard(described, settable):
    assert fmi.is_settable(described) is settable


@pytest.mark.parametrize(
    ("described", "what", "problem"),
    [
        (variable("output"), "output", None),
        (variable("parameter", "fixed"), "output", None),
        (variable("local"), "output", None),
        (variable("calculatedParameter", "fixed"), "output", None),
        (variable("input"), "output", "is a input variable, not a output"),
        (variable("input"), "input", None),
        (variable("output"), "input", "is a output variable, not an input"),
        (variable("output", type_="Integer"), "output", None),
        (variable("input", type_="Boolean"), "input", None),
        (variable("output", type_="String"), "output", None),
        (variable("output", type_="Clock"), "output", "is a Clock; clocks and clocked"),
    ],
)
def test_what_can_be_an_input_or_an_output(described, what, problem):
    found = fmi.io_problem(described, what, "2.0")
    assert (found is None) if problem is None else found.startswith(problem)


def _validate(overrides: list[str]) -> str | None:
    try:
        load_scenario(FIXED_POINT, overrides)
    except ScenarioError as error:
        return error.one_line()
    return None


def _plant(path, **options) -> str | None:
    try:
        open_fmu_plant(path, **options)
    except FMUError as error:
        return error.one_line()
    return None


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_validate_and_the_plant_agree_on_every_variable(version):
    path = built_in_fmu("lorenz", version)
    _, description = read_fmu(path)
    version_key = [f"plants.lorenz.fmi_version={version}"]
    for described in description.modelVariables:
        name = described.name
        start = 1.0 if described.type in ("Real", "Float64") else 1
        by_scenario = _validate([*version_key, f"plants.lorenz.parameters.{name}={start}"])
        by_plant = _plant(path, parameters={name: start})
        assert (by_scenario is None) == (by_plant is None), (name, by_scenario, by_plant)
        outputs = f'plants.lorenz.outputs=["x", "y", "z", "{name}"]'
        by_scenario = _validate([*version_key, outputs])
        by_plant = _plant(path, outputs=["x", "y", "z", name])
        if name in ("x", "y", "z"):
            continue  # named twice: a different question
        assert (by_scenario is None) == (by_plant is None), (name, by_scenario, by_plant)


def test_a_parameter_can_be_recorded_as_an_output():
    """open_fmu_plant documents that outputs may name parameters; validate used to refuse it."""
    outputs = 'plants.lorenz.outputs=["x", "y", "z", "sigma"]'
    assert _validate([outputs]) is None
    plant = open_fmu_plant(built_in_fmu("lorenz", "2.0"), outputs=["x", "y", "z", "sigma"],
                           parameters={"sigma": 12.5})
    plant.initialize(0.0)
    try:
        assert plant.outputs[-1] == 12.5
    finally:
        plant.terminate()

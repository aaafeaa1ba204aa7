"""Which plant inputs an excitation drives when its phase names none: the floating-point
inputs that no connection drives."""

from __future__ import annotations

from typing import Any

from crm_cosim.errors import ScenarioError
from crm_cosim.runner.data import resolve
from crm_cosim.scenario import Scenario


def float_inputs(plant: Any) -> set[str]:
    """The names of ``plant``'s floating-point inputs: what an excitation drives when a
    phase names none (an Integer, Boolean or Enumeration input keeps its start value)."""
    fields = plant.info().fields("inputs")
    names, start = list(plant.input_names), 0
    floats = set()
    for variable in fields:
        if variable.number == "float":
            floats.update(names[start:start + variable.size])
        start += variable.size
    return floats


def connected_inputs(scenario: Scenario, plant_io: dict[str, tuple[list[str], list[str]]]
                      ) -> set[str]:
    """``plant.input`` of every numeric input a connection drives (not excited by
    default; a String or Binary input is not among ``plant_io``'s, nor excited)."""
    driven = set()
    for _, destination in scenario.connections:
        try:
            plant, column = resolve(destination, plant_io, 0)
        except ScenarioError:  # a String or Binary input (the scenario checks found it)
            continue
        driven.add(f"{plant}.{plant_io[plant][0][column]}")
    return driven

"""An FMU's model description checked for one plant, before any binary is loaded.

`CheckedFMU` applies the rules of `crm_cosim.cosim.fmi` to what a plant asks
of an FMU (its kind, the variables it exchanges, its parameters and start values) and
keeps what every FMU plant needs to start.  The in-process plants and the isolated one are
made from it, so a wrong name is the same one-line [`FMUError`][crm_cosim.errors.FMUError]
whichever runs the FMU, and an isolated plant says it before its worker exists.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from crm_cosim.cosim import fmi
from crm_cosim.cosim.fmi_binding import FMIBinding, binding_class
from crm_cosim.cosim.settings import FMUSettings
from crm_cosim.errors import FMUError


def kind_offer_line(path: Path, kind: Any, offered: Sequence[str]) -> str:
    """The line for a kind the FMU does not offer (``"FMU x.fmu does not offer kind 'me';
    it offers: CS"``; FMI's own abbreviations, as ``crm-cosim fmu info`` shows them), or
    for a kind spelled otherwise than ``"cs"``/``"me"``."""
    if isinstance(kind, str) and kind.lower() in ("cs", "me"):
        return f"unknown kind {kind!r}; use 'cs' or 'me'"
    return (f"FMU {path.name} does not offer kind {kind or '(CS/ME)'!r}; it offers: "
            f"{', '.join(offered) or 'nothing usable'}")


class CheckedFMU:
    """The model description of the FMU at ``path``, checked for one plant.

    ``name`` defaults to the model name; ``inputs``/``outputs`` name the variables the
    plant exchanges (default: every scalar Real/Float64 input and output; outputs may also
    be locals and parameters); ``parameters`` sets parameters and start values by name
    before initialisation.  Raises [`FMUError`][crm_cosim.errors.FMUError] for a kind the FMU
    does not offer, a missing binary, an unknown or unusable name and a value of the wrong
    type.
    """

    def __init__(self, path: Path, description: Any, settings: FMUSettings,
                 name: str | None = None, *, inputs: Sequence[str] | None = None,
                 outputs: Sequence[str] | None = None,
                 parameters: Mapping[str, Any] | None = None) -> None:
        md = description
        self.path = path
        self.model_description = md
        self.settings = settings
        self.fmi_version = str(md.fmiVersion)
        self.binding_class: type[FMIBinding] = binding_class(self.fmi_version)
        label = f"FMU {path.name}"
        kind = settings.kind
        if kind.upper() not in fmi.kinds(md):
            raise FMUError(kind_offer_line(path, kind, fmi.kinds(md)))
        problem = fmi.missing_binary(path, md, kind)
        if problem:
            raise FMUError(f"{label} {problem}")
        self.name = name or md.modelName
        self.variables = {v.name: v for v in md.modelVariables}
        self.input_variables = self._pick(inputs, "input", label)
        self.output_variables = self._pick(outputs, "output", label)
        self.input_names = tuple(v.name for v in self.input_variables)
        self.output_names = tuple(v.name for v in self.output_variables)
        self.parameters = dict(parameters or {})
        settable = fmi.settable_names(md.modelVariables)
        for key in self.parameters:
            if key not in settable:
                raise FMUError(f"{label} has no parameter or start value named {key!r}; "
                               f"settable: {', '.join(settable) or '(none)'}")
        #: per parameter: FMPy's setter, the value reference and the converted value
        self.start_values = {key: self._start_value(key, value, label)
                             for key, value in self.parameters.items()}
        self.required_step: float | None = None
        interface = md.coSimulation if kind == "cs" else md.modelExchange
        if kind == "cs" and interface.canHandleVariableCommunicationStepSize is False:
            step = md.defaultExperiment.stepSize if md.defaultExperiment else None
            self.required_step = float(step) if step else None
        self.description = (f"{md.modelName} (FMI {self.fmi_version} {kind.upper()}"
                            + (f", {settings.integrator_label}" if kind == "me" else "")
                            + f") from {path.name}")

    def _pick(self, requested: Sequence[str] | None, what: str, label: str) -> list[Any]:
        md = self.model_description
        if requested is None:
            return fmi.default_io(md.modelVariables, what, md.fmiVersion)
        chosen = []
        for var_name in requested:
            variable = self.variables.get(var_name)
            if variable is None:
                candidates = [v.name for v in md.modelVariables if v.causality == what]
                raise FMUError(f"{label} has no {what} named {var_name!r}; {what}s: "
                               f"{', '.join(candidates) or '(none)'}")
            problem = fmi.io_problem(variable, what, md.fmiVersion)
            if problem:
                raise FMUError(f"{label}: {what} {var_name!r} {problem}")
            chosen.append(variable)
        return chosen

    def _start_value(self, key: str, value: Any, label: str) -> tuple[str, int, Any]:
        variable = self.variables[key]
        try:
            setter, converted = fmi.start_value_setter(variable.type, value,
                                                       self.fmi_version.startswith("3"))
        except (TypeError, ValueError):
            raise FMUError(f"{label}: {key!r} is a {variable.type} variable; {value!r} is "
                           f"not a valid {variable.type} value") from None
        return setter, variable.valueReference, converted

    def input_starts(self) -> list[float]:
        """The inputs' start values: the plant's ``parameters`` where they name an input,
        else the model description's (0 where none).  A plant's ``inputs`` start with
        them, so a start value applies until something drives the input."""
        starts = []
        for variable in self.input_variables:
            given = self.start_values.get(variable.name)
            start = given[2] if given is not None else variable.start
            starts.append(float(start) if start is not None else 0.0)
        return starts

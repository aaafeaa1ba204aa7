"""An FMU's model description checked for one plant, before any binary is loaded.

`CheckedFMU` applies the rules of `crm_cosim.cosim.fmi` to what a plant asks
of an FMU (its kind, the variables it exchanges, its parameters and start values) and
keeps what every FMU plant needs to start.  The in-process plants and the isolated one are
made from it, so a wrong name is the same one-line [`FMUError`][crm_cosim.errors.FMUError]
whichever runs the FMU, and an isolated plant says it before its worker exists.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from crm_cosim.cosim import fmi
from crm_cosim.cosim.fmi_binding import FMIBinding
from crm_cosim.cosim.fmi_versions import binding_class
from crm_cosim.cosim.naming import element_names
from crm_cosim.cosim.protocols import SignalField
from crm_cosim.cosim.settings import FMUSettings
from crm_cosim.errors import FMUError


def kind_refused_line(path: Path, kind: Any, offered: Sequence[str]) -> str:
    """The line for a ``kind`` setting that is not ``"cs"`` or ``"me"``: a spelling of one
    of them, else a kind the FMU does not offer (`kind_offer_line`)."""
    if isinstance(kind, str) and kind.lower() in ("cs", "me"):
        return f"unknown kind {kind!r}; use 'cs' or 'me'"
    return fmi.kind_offer_line(path, kind, offered)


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
            raise FMUError(fmi.kind_offer_line(path, kind, fmi.kinds(md)))
        problem = fmi.missing_binary(path, md, kind)
        if problem:
            raise FMUError(f"{label} {problem}")
        self.name = name or md.modelName
        self.variables = {v.name: v for v in md.modelVariables}
        self.input_variables = self._pick(inputs, "input", label)
        self.output_variables = self._pick(outputs, "output", label)
        self.parameters = dict(parameters or {})
        settable = fmi.settable_names(md.modelVariables)
        for key in self.parameters:
            if key not in settable:
                raise FMUError(f"{label} has no parameter or start value named {key!r}; "
                               f"settable: {', '.join(settable) or '(none)'}")
        #: per parameter: FMPy's setter, the value reference and the converted value
        self.start_values = {key: self._start_value(key, value, label)
                             for key, value in self.parameters.items()}
        by_reference = {reference: value for _, reference, value in self.start_values.values()}
        for key, (_, _, value) in self.start_values.items():
            variable = self.variables[key]
            size = math.prod(fmi.shape_of(variable, by_reference) or (1,))
            if getattr(variable, "dimensions", None) and isinstance(value, list) \
                    and len(value) != size:
                raise FMUError(f"{label}: {key!r} has {size} values; {len(value)} given")
        version = self.fmi_version
        #: each exchanged variable whose values are numbers, with its shape (``()``: a
        #: scalar); the plant's ``inputs``/``outputs`` arrays hold their values
        self.inputs_with_shapes = [(v, fmi.shape_of(v, by_reference))
                                   for v in self.input_variables if fmi.is_number(v, version)]
        self.outputs_with_shapes = [(v, fmi.shape_of(v, by_reference))
                                    for v in self.output_variables
                                    if fmi.is_number(v, version)]
        #: the String and Binary variables: the plant's ``text_inputs``/``text_outputs``
        self.text_inputs = [(v.name, v.valueReference, v.type) for v in self.input_variables
                            if not fmi.is_number(v, version)]
        self.text_outputs = [(v.name, v.valueReference, v.type)
                             for v in self.output_variables if not fmi.is_number(v, version)]
        self.input_names = _element_names(self.inputs_with_shapes)
        self.output_names = _element_names(self.outputs_with_shapes)
        types = self.binding_class.TYPES
        #: the exchanged variables as a log records them (their types and shapes)
        self.input_fields = tuple(SignalField(v.name, types[v.type].number, shape)
                                  for v, shape in self.inputs_with_shapes)
        self.output_fields = tuple(SignalField(v.name, types[v.type].number, shape)
                                   for v, shape in self.outputs_with_shapes)
        self.text_input_fields = tuple(SignalField(n, kind.lower())
                                       for n, _, kind in self.text_inputs)
        self.text_output_fields = tuple(SignalField(n, kind.lower())
                                        for n, _, kind in self.text_outputs)
        #: inputs and outputs the defaults leave out (their values are not numbers)
        self.not_exchanged = [] if inputs is not None and outputs is not None else \
            [item for item in fmi.not_exchanged(md.modelVariables, self.fmi_version)
             if (inputs is None and self.variables[item.split(" ")[0]].causality == "input")
             or (outputs is None and self.variables[item.split(" ")[0]].causality == "output")]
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
        if isinstance(value, list | tuple) and not getattr(variable, "dimensions", None):
            raise FMUError(f"{label}: {key!r} is a scalar {variable.type} variable; "
                           f"{value!r} is a list")
        try:
            setter, converted = fmi.start_value_setter(variable.type, value,
                                                       self.fmi_version.startswith("3"))
        except (TypeError, ValueError):
            raise FMUError(f"{label}: {key!r} is a {variable.type} variable; {value!r} is "
                           f"not a valid {variable.type} value") from None
        problem = fmi.value_problem(variable, converted, self.fmi_version.startswith("3"))
        if problem:
            raise FMUError(f"{label}: {key!r}: {problem}")
        return setter, variable.valueReference, converted

    def input_starts(self) -> list[float]:
        """The inputs' start values, one per value: the plant's ``parameters`` where they
        name an input, else the model description's (0 where none).  A plant's ``inputs``
        start with them, so a start value applies until something drives the input."""
        starts: list[float] = []
        for variable, shape in self.inputs_with_shapes:
            size = math.prod(shape) if shape else 1
            given = self.start_values.get(variable.name)
            if given is None:
                starts.extend(fmi.start_numbers(variable, size))
            else:
                values = given[2] if isinstance(given[2], list) else [given[2]] * size
                starts.extend(float(x) for x in values)
        return starts

    def text_input_starts(self) -> list[Any]:
        """The String and Binary inputs' start values (``str``/``bytes``): the plant's
        ``parameters`` where they name one, else the model description's."""
        starts: list[Any] = []
        for name, _, kind in self.text_inputs:
            given = self.start_values.get(name)
            if given is not None:
                starts.append(given[2])
                continue
            start = self.variables[name].start
            if kind == "String":
                starts.append("" if start is None else str(start))
            else:
                starts.append(bytes.fromhex(str(start or "").removeprefix("0x")))
        return starts

    def notice(self) -> str | None:
        """The line that says which inputs and outputs the defaults left out, or ``None``."""
        if not self.not_exchanged:
            return None
        return (f"plant {self.name!r}: not exchanged (clocked, or of a type a plant does "
                f"not exchange): {', '.join(self.not_exchanged)}")


def _element_names(variables: Sequence[tuple[Any, tuple[int, ...]]]) -> tuple[str, ...]:
    """The names of the values of ``variables`` (an array's elements as ``name[i,j]``)."""
    return tuple(name for v, shape in variables for name in element_names(v.name, shape))

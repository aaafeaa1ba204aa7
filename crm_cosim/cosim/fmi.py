"""Reading FMUs and what their model description allows.

Reading: `read_fmu` (an ``.fmu`` file or an extracted folder → its model
description, with one-line errors), `missing_binary`, `describe_fmu` (``crm-cosim
fmu info``), `start_value_setter` (a scenario value → the FMI setter of its type).

Rules: the one rule for each question a scenario check and a plant both ask (which
variables can be set before initialisation, which can be read as outputs, which can be
driven as inputs), pure functions of FMPy's ``ModelVariable``; the scenario checks use
this module only, never the plant.

The rules follow the FMI standard (FMI 2.0.4 section 2.2.7, FMI 3.0 section 2.4.7):
``fmi2Set*``/``fmi3Set*`` before initialisation is allowed for variables that are not
constants and have ``initial = "exact"`` or ``"approx"``, and for inputs and (structural)
parameters, whose default ``initial`` is ``"exact"``.  A variable without an ``initial``
attribute that is none of those has the default ``"calculated"`` (or is the independent
variable, time), so it cannot be set.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.errors import FMUError

#: the floating-point types (FMI 2.0 and 3.0): what an excitation drives by default
FLOAT_TYPES = ("Real", "Float64", "Float32")

#: every type a plant can exchange: the numbers (FMI 2.0 / FMI 3.0); Boolean and
#: Enumeration values are numbers in a plant's arrays (see `.fmi_values`)
NUMERIC_TYPES = {
    "2": ("Real", "Integer", "Boolean", "Enumeration"),
    "3": ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32",
          "Int64", "UInt64", "Boolean", "Enumeration"),
}

#: causalities whose variables can be read as a plant's outputs
OUTPUT_CAUSALITIES = ("output", "local", "parameter", "calculatedParameter")

_SET_BY_CAUSALITY = ("parameter", "structuralParameter", "input")


def is_settable(variable: Any) -> bool:
    """Whether a parameter or start value may be given for ``variable`` (set before the
    FMU is initialised)."""
    if variable.variability == "constant" or variable.causality == "independent":
        return False
    if variable.causality in _SET_BY_CAUSALITY:
        return True
    return variable.initial in ("exact", "approx")


def settable_names(variables: Any) -> list[str]:
    """Names of the settable variables, in model-description order."""
    return [v.name for v in variables if is_settable(v)]


#: types whose values are not numbers, exchanged as Python objects (FMI 2.0 / FMI 3.0)
TEXT_TYPES = {"2": ("String",), "3": ("String", "Binary")}


def is_number(variable: Any, fmi_version: str) -> bool:
    """Whether ``variable``'s values are numbers (they travel in a plant's float arrays;
    else, for a String or Binary, in its ``text_inputs``/``text_outputs``)."""
    return variable.type in NUMERIC_TYPES[fmi_version[:1]]


def type_problem(variable: Any, fmi_version: str) -> str | None:
    """Why ``variable`` cannot be exchanged with a plant, or ``None``: it must be a number
    (`NUMERIC_TYPES`, scalar or array) or a scalar String or Binary
    (`TEXT_TYPES`), and not clocked."""
    if variable.type == "Clock":
        return "is a Clock; clocks and clocked variables are not exchanged"
    if getattr(variable, "clocks", None):
        return "is clocked; clocks and clocked variables are not exchanged"
    if variable.type in TEXT_TYPES[fmi_version[:1]]:
        if getattr(variable, "dimensions", None):
            return f"is an array of {variable.type}; only scalar {variable.type}s are exchanged"
        return None
    if not is_number(variable, fmi_version):
        return f"is a {variable.type} variable, which is not exchanged"
    return None


def io_problem(variable: Any, what: str, fmi_version: str) -> str | None:
    """Why ``variable`` cannot be a plant's ``what`` (``"input"`` or ``"output"``), or
    ``None`` when it can: an input must have causality input, an output may be an output,
    a local or a (calculated) parameter; either must be a number (`type_problem`),
    a scalar or an array."""
    allowed = ("input",) if what == "input" else OUTPUT_CAUSALITIES
    if variable.causality not in allowed:
        return f"is a {variable.causality} variable, not {'an' if what == 'input' else 'a'} " \
               f"{what} ({' or '.join(allowed)})"
    return type_problem(variable, fmi_version)


def default_io(variables: Any, what: str, fmi_version: str) -> list[Any]:
    """The variables a plant exchanges when the scenario names none: every variable of
    causality ``what`` that `type_problem` lets through (numbers, scalars and
    arrays, and scalar Strings and Binaries)."""
    return [v for v in variables if v.causality == what
            and type_problem(v, fmi_version) is None]


def not_exchanged(variables: Any, fmi_version: str) -> list[str]:
    """The inputs and outputs `default_io` leaves out, each as ``"name (type)"``."""
    return [f"{v.name} ({v.type}{', clocked' if getattr(v, 'clocks', None) else ''})"
            for v in variables if v.causality in ("input", "output")
            and type_problem(v, fmi_version) is not None]


def shape_of(variable: Any, parameters: dict[int, Any] | None = None) -> tuple[int, ...]:
    """The shape of an array variable (``()`` for a scalar): each dimension's ``start``,
    or the value of the structural parameter it names (``parameters``: values given by
    value reference, else the parameter's start value)."""
    shape = []
    for dimension in getattr(variable, "dimensions", None) or ():
        if dimension.start is not None:
            shape.append(int(dimension.start))
            continue
        given = (parameters or {}).get(dimension.valueReference)
        size = given if given is not None else dimension.variable.start
        shape.append(int(size))
    return tuple(shape)


def start_numbers(variable: Any, size: int) -> list[float]:
    """The start value(s) of a numeric variable as floats (``size`` of them; 0 where the
    model description gives none), Booleans as 0/1."""
    start = variable.start
    if start is None:
        return [0.0] * size
    items = start if isinstance(start, list | tuple) else str(start).split()
    numbers = [_number(item) for item in items]
    if len(numbers) == 1 and size > 1:
        numbers = numbers * size
    return (numbers + [0.0] * size)[:size]


def _number(text: Any) -> float:
    if isinstance(text, bool):
        return float(text)
    word = str(text).strip().lower()
    if word in ("true", "false"):
        return 1.0 if word == "true" else 0.0
    return float(word)


# ---- reading FMUs ---------------------------------------------------------------------
def read_fmu(path: str | Path) -> tuple[Path, Any]:
    """Resolve ``path`` and read its model description, validated by FMPy (the FMI schema
    and FMI's rules), with one-line errors for a missing file, a file that is not an FMU,
    an unreadable ``modelDescription.xml`` and an invalid one."""
    from fmpy import read_model_description

    fmu = Path(path).expanduser()
    if not fmu.exists():
        raise FMUError(f"FMU not found: {fmu}")
    if fmu.is_dir():
        if not (fmu / "modelDescription.xml").is_file():
            raise FMUError(f"{fmu} is not an FMU: the folder has no modelDescription.xml")
    else:
        if not zipfile.is_zipfile(fmu):
            raise FMUError(f"{fmu} is not an FMU: not a zip archive")
        with zipfile.ZipFile(fmu) as archive:
            if "modelDescription.xml" not in archive.namelist():
                raise FMUError(f"{fmu} is not an FMU: no modelDescription.xml in the archive")
    from fmpy.model_description import ValidationError

    try:
        description = read_model_description(str(fmu), validate=True)
    except ValidationError as error:  # the schema's and FMI's rules, each with its line
        raise FMUError(invalid_description_line(fmu, error.problems)) from None
    except Exception as error:  # fmpy raises plain Exceptions for XML problems
        raise FMUError(f"{fmu}: unreadable modelDescription.xml: "
                       f"{' '.join(str(error).split())}") from None
    return fmu, description


def invalid_description_line(fmu: Path, problems: list[str]) -> str:
    """One line for a model description FMPy's validation refused: its first problem
    (which names the element or variable, the attribute and the line) and how many more."""
    first = " ".join(str(problems[0]).split()) if problems else "invalid"
    first = re.sub(r"^(?:ERROR )?\(line (\d+), column \d+\): ", r"line \1: ", first)
    more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
    return f"{fmu}: invalid modelDescription.xml: {first}{more}"


def kinds(description: Any) -> tuple[str, ...]:
    kinds = []
    if description.coSimulation is not None:
        kinds.append("CS")
    if description.modelExchange is not None:
        kinds.append("ME")
    if getattr(description, "scheduledExecution", None) is not None:
        kinds.append("SE")
    return tuple(kinds)


def kind_offer_line(path: Path, kind: Any, offered: Sequence[str]) -> str:
    """The line for a kind the FMU does not offer (``"FMU x.fmu does not offer kind 'me';
    it offers: CS"``; FMI's own abbreviations, as ``crm-cosim fmu info`` shows them; an
    FMU that offers only FMI 3 Scheduled Execution is told so)."""
    if "SE" in offered and not {"CS", "ME"} & set(offered):
        return (f"FMU {path.name} offers only Scheduled Execution (FMI 3 'SE', a scheduler "
                "activating its model partitions), which crm-cosim does not run; a plant "
                "needs Co-Simulation or Model Exchange")
    return (f"FMU {path.name} does not offer kind {kind or '(CS/ME)'!r}; it offers: "
            f"{', '.join(offered) or 'nothing usable'}")


def _binary_platform(fmi_version: str) -> str:
    import fmpy

    return fmpy.platform if fmi_version.startswith("2") else fmpy.platform_tuple


def _binary_files(fmu: Path) -> list[str]:
    """Paths ``binaries/<platform>/<file>`` inside the FMU (zip or folder)."""
    if fmu.is_dir():
        binaries = fmu / "binaries"
        if not binaries.is_dir():
            return []
        return [p.relative_to(fmu).as_posix() for p in binaries.rglob("*") if p.is_file()]
    with zipfile.ZipFile(fmu) as archive:
        return [n for n in archive.namelist() if n.startswith("binaries/") and
                not n.endswith("/")]


def _platforms(fmu: Path) -> list[str]:
    """Platform folders that hold a binary, plus ``c-code`` when sources are included."""
    found = sorted({name.split("/")[1] for name in _binary_files(fmu) if name.count("/") >= 2})
    if fmu.is_dir():
        has_sources = any((fmu / "sources").glob("*.c"))
    else:
        with zipfile.ZipFile(fmu) as archive:
            has_sources = any(n.startswith("sources/") and n.endswith(".c")
                              for n in archive.namelist())
    return found + (["c-code"] if has_sources else [])


def _has_binary(fmu: Path, platform: str, model_identifier: str) -> bool:
    import fmpy

    expected = f"binaries/{platform}/{model_identifier}{fmpy.sharedLibraryExtension}"
    return expected in _binary_files(fmu)


def missing_binary(fmu: Path, description: Any, kind: str) -> str | None:
    """Why the FMU cannot run here as ``kind`` ("CS"/"ME") for lack of a binary
    (``"has no binary for this platform (linux64); it has: c-code"``), or ``None``."""
    interface = description.coSimulation if kind.upper() == "CS" else \
        description.modelExchange
    if interface is None:
        return None
    platform = _binary_platform(str(description.fmiVersion))
    if _has_binary(fmu, platform, interface.modelIdentifier):
        return None
    return (f"has no binary for this platform ({platform}); it has: "
            f"{', '.join(_platforms(fmu)) or 'no binaries'}")


def _format_start(variable: Any) -> str:
    return "" if variable.start is None else str(variable.start)


def describe_fmu(path: str | Path) -> str:
    """A human-readable summary of an FMU: version, kinds, platforms, variables."""
    fmu, md = read_fmu(path)
    lines = [
        f"FMU:          {fmu}",
        f"model:        {md.modelName}" + (f" ({md.description})" if md.description else ""),
        f"FMI version:  {md.fmiVersion}",
        f"kinds:        {', '.join(kinds(md)) or '(none)'}",
        f"generated by: {md.generationTool or '-'}",
        f"platforms:    {', '.join(_platforms(fmu)) or '(none)'}",
        f"states:       {md.numberOfContinuousStates}, event indicators: "
        f"{md.numberOfEventIndicators}",
    ]
    if md.defaultExperiment is not None:
        de = md.defaultExperiment
        lines.append(f"default experiment: start={de.startTime} stop={de.stopTime} "
                     f"step={de.stepSize} tolerance={de.tolerance}")
    groups = [("inputs", lambda v: v.causality == "input"),
              ("outputs", lambda v: v.causality == "output"),
              ("parameters", lambda v: v.causality in ("parameter", "structuralParameter"))]
    for title, keep in groups:
        selected = [v for v in md.modelVariables if keep(v)]
        lines.append(f"{title} ({len(selected)}):")
        for v in selected:
            unit = f" [{v.unit}]" if getattr(v, "unit", None) else ""
            start = _format_start(v)
            start_text = f" = {start}" if start else ""
            desc = f"  {v.description}" if v.description else ""
            shape = shape_of(v)
            dims = f"[{','.join(str(n) for n in shape)}]" if shape else ""
            unused = title != "parameters" and type_problem(v, str(md.fmiVersion)) is not None
            note = ", not exchanged" if unused else ""
            lines.append(f"  {v.name}: {v.type}{dims}{unit}{start_text}  "
                         f"({v.variability}{note}){desc}")
    return "\n".join(lines)


# ---- the FMU plant --------------------------------------------------------------------


def _exact_int(value: Any) -> int:
    """``value`` as an int, refusing fractional numbers (``2.5`` is not an Integer)."""
    number = int(value)
    if isinstance(value, float) and number != value:
        raise ValueError(value)
    return number


#: the values of each FMI integer type (Integer and FMI 2's Enumeration are 32 bits, FMI
#: 3's Enumeration is an Int64)
_INTEGER_RANGES = {
    **{f"{u}Int{bits}": ((0, 2 ** bits - 1) if u else (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1))
       for u in ("", "U") for bits in (8, 16, 32, 64)},
    "Integer": (-(2 ** 31), 2 ** 31 - 1),
}
_FLOAT32_MAX = 3.4028234663852886e38


def value_problem(variable: Any, value: Any, fmi3: bool) -> str | None:
    """Why ``value`` (converted, as :func:`start_value_setter` gives it; a list for an
    array) is out of ``variable``'s range, or ``None``: its type's range (an Int8 holds
    -128 … 127, a Float32 at most about 3.4e38) and the ``min``/``max`` of its model
    description."""
    kind = variable.type
    limits = _INTEGER_RANGES.get("Int64" if kind == "Enumeration" and fmi3 else
                                 "Integer" if kind == "Enumeration" else kind)
    for item in value if isinstance(value, list) else [value]:
        if limits is not None and not limits[0] <= item <= limits[1]:
            return f"{item!r} is outside the {kind} range {limits[0]} … {limits[1]}"
        if kind == "Float32" and abs(item) > _FLOAT32_MAX:
            return f"{item!r} is outside the Float32 range (±{_FLOAT32_MAX:.8g})"
        if isinstance(item, bool | str | bytes):
            continue
        items = getattr(getattr(variable, "declaredType", None), "items", None) or []
        legal = {int(i.value) for i in items if i.value is not None}
        if kind == "Enumeration" and legal and item not in legal:
            return (f"{item!r} is not one of its enumeration's values "
                    f"({', '.join(f'{i.value} {i.name}' for i in items)})")
        low, high = (_bound(getattr(variable, name, None)) for name in ("min", "max"))
        if (low is not None and item < low) or (high is not None and item > high):
            return (f"{item!r} is outside its model description's range "
                    f"[{'-inf' if low is None else f'{low:g}'}, "
                    f"{'inf' if high is None else f'{high:g}'}]")
    return None


def _bound(text: Any) -> float | None:
    try:
        return None if text is None else float(text)
    except (TypeError, ValueError):
        return None


def start_value_setter(kind: str, value: Any, fmi3: bool = False) -> tuple[str, Any]:
    """The FMPy setter name and the converted value for a parameter or start value of FMI
    type ``kind`` (a list, flat or nested, for an array: a list of converted values);
    raises ``TypeError``/``ValueError`` for a value of the wrong type."""
    if isinstance(value, list | tuple):
        flat = list(np.asarray(value, dtype=object).ravel()) if value else []
        converted = [start_value_setter(kind, item, fmi3) for item in flat]
        if not converted:
            raise ValueError(value)
        return converted[0][0], [item for _, item in converted]
    if kind in ("Real", "Float64", "Float32"):
        if isinstance(value, bool | np.bool_):
            raise TypeError(value)
        return ("setReal" if kind == "Real" else f"set{kind}"), float(value)
    if kind == "Boolean":
        if not isinstance(value, bool | int | np.bool_):
            raise TypeError(value)
        return "setBoolean", bool(value)
    if kind == "String":
        return "setString", str(value)
    if kind == "Binary":  # bytes, or their hexadecimal digits (TOML has no bytes)
        if isinstance(value, bytes | bytearray):
            return "setBinary", bytes(value)
        if isinstance(value, str):
            return "setBinary", bytes.fromhex(value.removeprefix("0x"))
        raise TypeError(value)
    if kind in ("Integer", "Enumeration"):
        return ("setInteger" if not fmi3 else "setInt64"), _exact_int(value)
    return f"set{kind}", _exact_int(value)

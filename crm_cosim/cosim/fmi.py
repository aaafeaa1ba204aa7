"""What an FMU's model description allows: the one rule for each question a scenario check
and a plant both ask (which variables can be set before initialisation, which can be read
as outputs, which can be driven as inputs).  Pure functions of FMPy's ``ModelVariable``.

The rules follow the FMI standard (FMI 2.0.4 section 2.2.7, FMI 3.0 section 2.4.7):
``fmi2Set*``/``fmi3Set*`` before initialisation is allowed for variables that are not
constants and have ``initial = "exact"`` or ``"approx"``, and for inputs and (structural)
parameters, whose default ``initial`` is ``"exact"``.  A variable without an ``initial``
attribute that is none of those has the default ``"calculated"`` (or is the independent
variable, time), so it cannot be set.
"""

from __future__ import annotations

from typing import Any

#: floating-point types a plant can exchange (FMI 2.0 / FMI 3.0)
REAL_TYPES = {"2": ("Real",), "3": ("Float64",)}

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


def io_problem(variable: Any, what: str, fmi_version: str) -> str | None:
    """Why ``variable`` cannot be a plant's ``what`` (``"input"`` or ``"output"``), or
    ``None`` when it can: an input must have causality input, an output may be an output,
    a local or a (calculated) parameter; either must be a scalar floating-point variable."""
    allowed = ("input",) if what == "input" else OUTPUT_CAUSALITIES
    if variable.causality not in allowed:
        return f"is a {variable.causality} variable, not {'an' if what == 'input' else 'a'} " \
               f"{what} ({' or '.join(allowed)})"
    real_types = REAL_TYPES[fmi_version[:1]]
    if variable.type not in real_types:
        return f"is {variable.type}; only {'/'.join(real_types)} variables can be {what}s"
    if getattr(variable, "dimensions", None):
        return f"is an array; only scalar variables can be {what}s"
    return None


def default_io(variables: Any, what: str, fmi_version: str) -> list[Any]:
    """The variables a plant exchanges when the scenario names none: every scalar
    floating-point variable of causality ``what``."""
    real_types = REAL_TYPES[fmi_version[:1]]
    return [v for v in variables if v.causality == what and v.type in real_types
            and not getattr(v, "dimensions", None)]

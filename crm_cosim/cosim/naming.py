"""Plant variables by name: the one resolver of ``"plant.var"`` and plain ``"var"`` names,
used by the orchestrator (connections, controllers), the scenario checks and the runner."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np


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


def element_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """The names of the values of variable ``name`` of ``shape`` in a plant's
    arrays: a scalar's own name, an array's elements as ``name[i]``, ``name[i,j]``, ...
    (1-based, row-major, as FMI 3 stores them)."""
    if not shape:
        return [name]
    return [f"{name}[{','.join(str(i + 1) for i in index)}]" for index in np.ndindex(*shape)]


def connection_problem(source: str, source_kind: str, destination: str, kind: str
                       ) -> str | None:
    """Why output ``source`` cannot drive input ``destination``, or ``None``: their kinds
    (``"number"``, ``"string"``, ``"binary"``) must be the same (every numeric FMI type is
    a number)."""
    if source_kind == kind:
        return None
    return (f"cannot connect {source!r} ({source_kind}) to {destination!r} ({kind}): a "
            "number connects to a number, a string to a string, a binary to a binary")

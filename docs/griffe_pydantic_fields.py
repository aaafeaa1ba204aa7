"""Griffe extension for the API reference: a pydantic model's fields as its parameters.

The settings classes (``FMUSettings``, ``MPCSettings``, the target settings) are pydantic
models: each field's one description is its ``Field(description=...)``, which is also the
scenario key reference. Griffe reads the source statically and sees no ``__init__``, so
mkdocstrings would show neither a signature nor a parameter table. This extension gives
every pydantic model in the package the keyword-only ``__init__`` pydantic builds (name,
annotation, default) and a Google ``Args:`` section with the fields' descriptions, and
drops the fields from the members (they are the parameters now).
"""

from __future__ import annotations

import importlib
import textwrap
from typing import Any

import griffe

_INDENT = " " * 8


def _runtime_class(path: str) -> Any:
    module, _, name = path.rpartition(".")
    return getattr(importlib.import_module(module), name, None)


def _default(field: Any) -> str | None:
    """The default as source text, ``None`` for a required field."""
    if field.is_required():
        return None
    if field.default_factory is not None:
        return repr(field.default_factory())
    return repr(field.default)


def _annotation(cls: griffe.Class, name: str, field: Any) -> str | griffe.Expr | None:
    """The field's annotation as written in the source (links), else its runtime type."""
    member = cls.all_members.get(name)
    if member is not None and not member.is_alias and member.is_attribute:
        if member.annotation is not None:
            return member.annotation
    annotation = field.annotation
    return getattr(annotation, "__name__", None) or str(annotation)


def _args_section(fields: dict[str, Any]) -> str:
    lines = ["Args:"]
    for name, field in fields.items():
        description = " ".join((field.description or "").split())
        wrapped = textwrap.wrap(description, 88) or [""]
        lines.append(f"    {name}: {wrapped[0]}")
        lines.extend(f"{_INDENT}{line}" for line in wrapped[1:])
    return "\n".join(lines)


class PydanticFields(griffe.Extension):
    """Fields of pydantic models as ``__init__`` parameters with a parameter table."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader,
                   **kwargs: Any) -> None:
        """Rewrite every pydantic model of the package once it is loaded."""
        from pydantic import BaseModel

        for cls in _classes(pkg):
            runtime = _runtime_class(cls.path)
            if not (isinstance(runtime, type) and issubclass(runtime, BaseModel)):
                continue
            fields = {name: field for name, field in runtime.model_fields.items()
                      if not name.startswith("_")}
            if not fields or "__init__" in cls.members:
                continue
            parameters = [griffe.Parameter("self", kind=griffe.ParameterKind.positional_or_keyword)]
            parameters += [
                griffe.Parameter(name, annotation=_annotation(cls, name, field),
                                 kind=griffe.ParameterKind.keyword_only,
                                 default=_default(field))
                for name, field in fields.items()]
            init = griffe.Function("__init__", parameters=griffe.Parameters(*parameters),
                                   returns="None", lineno=cls.lineno, endlineno=cls.lineno)
            cls.set_member("__init__", init)
            if cls.docstring is None:
                cls.docstring = griffe.Docstring(
                    "", lineno=cls.lineno, endlineno=cls.lineno, parent=cls,
                    parser=loader.docstring_parser, parser_options=loader.docstring_options)
            cls.docstring.value = f"{cls.docstring.value}\n\n{_args_section(fields)}".strip()
            for name in fields:
                member = cls.members.get(name)
                if member is not None and not member.is_alias and member.is_attribute:
                    cls.del_member(name)


def _classes(module: griffe.Module) -> list[griffe.Class]:
    """Every class defined in ``module`` and its submodules (not imported ones)."""
    found: list[griffe.Class] = []
    for member in module.members.values():
        if member.is_alias:
            continue
        if member.is_module:
            found.extend(_classes(member))
        elif member.is_class:
            found.append(member)
    return found

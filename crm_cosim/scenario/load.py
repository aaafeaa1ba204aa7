"""Reading a scenario file: TOML, ``--set`` overrides, validation against the schema, and
the schema library's errors turned into one line in our words (file, key, what was
expected)."""

from __future__ import annotations

import difflib
import re
import tomllib
import typing
import warnings
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from pydantic import (
    BaseModel,
    ValidationError,
)

from crm_cosim.errors import ScenarioError, ScenarioWarning
from crm_cosim.scenario import renamed
from crm_cosim.scenario.checks import check_consistency, check_plant_variables, unused_tables
from crm_cosim.scenario.schema import Scenario

# --- loading ------------------------------------------------------------------------------
_UNION_FIELDS = ("excitation", "target", "then", "decomposition", "optimizer")


def _key_path(loc: Sequence[Any], tags: Iterable[str] = ()) -> str:
    """``('phases', 0, 'excitation', 'schroeder', 'period')`` → ``phases[0].excitation.period``
    (pydantic puts the tag of a discriminated union right after the union's key)."""
    path = ""
    skip = set(tags)
    for position, part in enumerate(loc):
        previous = loc[position - 1] if position else None
        if isinstance(previous, str) and "[" in previous and position > 1:
            previous = loc[position - 2]  # a union member's tag: the key before it
        in_terms = isinstance(previous, int) and position > 1 and loc[position - 2] == "terms"
        if isinstance(part, int):
            path += f"[{part}]"
        elif part in skip and (previous in _UNION_FIELDS or in_terms):
            continue
        elif str(part).startswith("function-") or "[" in str(part):
            continue
        else:
            path += ("." if path else "") + str(part)
    return path or "(top level)"


_UNION_TAGS = ("schroeder", "cubic_sine", "sine", "chirp", "prbs", "constant", "sum", "point",
               "cluster", "feature_goal", "lobe", "hopping", "flipper", "str", "list[str]",
               "pinv", "idw", "knn", "lasso", "lstsq", "stlsq")


def _number(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


#: the schema library's error kinds in our words ("expected ..."), by pydantic error type
_EXPECTED = {
    "greater_than": lambda c: f"expected a number > {_number(c['gt'])}",
    "greater_than_equal": lambda c: f"expected a number >= {_number(c['ge'])}",
    "less_than": lambda c: f"expected a number < {_number(c['lt'])}",
    "less_than_equal": lambda c: f"expected a number <= {_number(c['le'])}",
    "int_type": lambda c: "expected an integer",
    "int_parsing": lambda c: "expected an integer",
    "int_from_float": lambda c: "expected an integer",
    "float_type": lambda c: "expected a number",
    "float_parsing": lambda c: "expected a number",
    "bool_type": lambda c: "expected true or false",
    "bool_parsing": lambda c: "expected true or false",
    "string_type": lambda c: "expected a string",
    "list_type": lambda c: "expected a list",
    "tuple_type": lambda c: "expected a list",
    "dict_type": lambda c: "expected a table",
    "model_type": lambda c: "expected a table",
    "model_attributes_type": lambda c: "expected a table",
    "literal_error": lambda c: f"expected {c['expected']}",
    "too_short": lambda c: f"expected at least {c['min_length']} "
                           f"item{'s' if c['min_length'] != 1 else ''}",
    "too_long": lambda c: f"expected at most {c['max_length']} "
                          f"item{'s' if c['max_length'] != 1 else ''}",
    "string_too_short": lambda c: f"expected at least {c['min_length']} "
                                  f"character{'s' if c['min_length'] != 1 else ''}",
    "string_too_long": lambda c: f"expected at most {c['max_length']} characters",
    "string_pattern_mismatch": lambda c: f"expected a name matching {c['pattern']}",
}


def _expectation(error: dict[str, Any]) -> str:
    """What the key expected, in our words (not the schema library's)."""
    wording = _EXPECTED.get(error["type"])
    if wording is not None:
        try:
            return wording(error.get("ctx") or {})
        except KeyError:
            pass
    message = re.sub(r"^(Value error|Assertion failed), ", "", str(error["msg"]))
    return re.sub(r"^Input should be ", "expected ", message)


def _describe(error: dict[str, Any]) -> str:
    kind = error["type"]
    given = error.get("input")
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "missing required key"
    message = _expectation(error)
    if kind == "union_tag_invalid":
        context = error.get("ctx", {})
        return (f"expected {context.get('discriminator', 'a tag')} to be one of "
                f"{context.get('expected_tags', '')} (got {context.get('tag')!r})")
    if kind == "union_tag_not_found":
        return f"missing key {error.get('ctx', {}).get('discriminator', 'type')}"
    if isinstance(given, dict | list):
        return message
    return f"{message} (got {given!r})"


#: how pydantic names the members of a plain (not discriminated) union in an error's loc
_MEMBER_TAG = re.compile(r"^(constrained-[a-z]+|float|int|bool|str|none|[a-z_-]+\[.*\])$")


def _member_index(loc: Sequence[Any]) -> int | None:
    for index, part in enumerate(loc):
        if isinstance(part, str) and _MEMBER_TAG.match(part) and index > 0:
            return index
    return None


def _union_message(key: str, branches: list[dict[str, Any]], depth: int) -> str:
    """One line for a value no member of a union accepts: the member that got furthest
    (e.g. a bad item inside a matrix), else every member's expectation."""
    given = branches[0].get("input")
    tagged = [b for b in branches if b["type"].startswith("union_tag")]
    if isinstance(given, dict) and tagged:  # a table: the tagged member decides
        return f"{key}: {_describe(tagged[0])}"
    longest = max(len(b["loc"]) for b in branches)
    if longest > depth + 1:
        deepest = next(b for b in branches if len(b["loc"]) == longest)
        loc = list(deepest["loc"][:depth]) + list(deepest["loc"][depth + 1:])
        return f"{_key_path(loc, _UNION_TAGS)}: {_describe(deepest)}"
    expected: list[str] = []
    for branch in branches:
        text = _expectation(branch)
        if branch["type"] != "literal_error":  # its list of values has commas
            text = text.split(",")[0]
        text = re.sub(r"^expected ", "", text)
        if text not in expected:
            expected.append(text)
    return f"{key}: expected {' or '.join(expected)} (got {branches[0].get('input')!r})"


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation can hold (through Annotated, unions, lists and
    dicts)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    found: list[type[BaseModel]] = []
    for argument in typing.get_args(annotation):
        found += _models_in(argument)
    return found


def known_keys(loc: Sequence[Any]) -> list[str]:
    """The keys the scenario table at ``loc`` (a pydantic error location) accepts, as far
    as the location names one table (a union's member by its tag); ``[]`` if unknown."""
    models: list[type[BaseModel]] = [Scenario]
    for part in loc:
        if isinstance(part, int) or not models:
            continue  # a list item, or a dict entry by name: the same models
        tagged = [m for m in models if any(
            typing.get_args(f.annotation) == (part,) for f in m.model_fields.values())]
        if tagged:  # a discriminated union's tag picks its member
            models = tagged
            continue
        fields = [m.model_fields[part] for m in models if part in m.model_fields]
        if fields:  # else a dict entry's name (models.<name>): the same models
            models = [model for f in fields for model in _models_in(f.annotation)]
    return sorted({key for model in models for key in model.model_fields})


def _format_validation_error(file: str, error: ValidationError) -> str:
    errors = error.errors()
    first = errors[0]
    loc = list(first["loc"])
    if first["type"] == "extra_forbidden" and loc:
        key = loc[-1]
        where = _key_path(loc[:-1], _UNION_TAGS)
        parent = "" if where == "(top level)" else f" in {where}"
        close = difflib.get_close_matches(str(key), known_keys(loc[:-1]), n=1, cutoff=0.6)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        return f"{file}: unknown key {key!r}{parent}{hint}"
    depth = _member_index(loc)
    if depth is not None:  # pydantic reports each member of the union separately
        prefix = tuple(loc[:depth])
        branches = [e for e in errors if tuple(e["loc"][:depth]) == prefix
                    and _member_index(e["loc"]) == depth]
        message = _union_message(_key_path(prefix, _UNION_TAGS), branches, depth)
        more = len(errors) - len(branches)
    else:
        message = f"{_key_path(loc, _UNION_TAGS)}: {_describe(first)}"
        more = len(errors) - 1
    suffix = f" (and {more} more error{'s' if more > 1 else ''})" if more else ""
    return f"{file}: {message}{suffix}"


def parse_override(text: str) -> tuple[list[str], Any]:
    """``"a.b[0].c=value"`` → (``["a", "b", "0", "c"]``, value parsed as TOML, else str)."""
    if "=" not in text:
        raise ScenarioError(f"--set {text!r}: expected KEY=VALUE (e.g. model.n_clusters=8)")
    key, raw = text.split("=", 1)
    key = key.strip()
    parts = split_key(key)
    if not parts:
        raise ScenarioError(f"--set {text!r}: empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError as error:
        if raw.strip().startswith(("{", "[", '"', "'")):  # meant as TOML, not a bare word
            reason = re.sub(r" \(at line \d+, column \d+\)", "", str(error))
            raise ScenarioError(f"--set {text!r}: the value is not valid TOML ({reason})"
                                ) from None
        value = raw.strip()
    return parts, value


def split_key(key: str) -> list[str]:
    """``"a.b[0].c"`` → ``["a", "b", "0", "c"]`` (the key path of ``--set``)."""
    return [p for p in re.split(r"\.|\[|\]", key.strip()) if p]


def apply_override(data: dict[str, Any], parts: list[str], value: Any, text: str) -> None:
    """Set ``value`` at key path ``parts`` in the raw TOML data (lists by index or name)."""
    node: Any = data
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        where = _override_path(parts[:depth + 1])
        if isinstance(node, list):
            index = _list_index(node, part)
            if index is None:
                raise ScenarioError(f"--set {text}: {where}: no list item {part!r} (give an "
                                    f"index 0..{len(node) - 1} or a name)")
            if last:
                node[index] = value
            else:
                node = node[index]
        elif isinstance(node, dict):
            if last:
                node[part] = value
            else:
                node = node.setdefault(part, {})
        else:
            raise ScenarioError(f"--set {text}: {_override_path(parts[:depth])} is a value, not a "
                                f"table")


def _override_path(parts: Sequence[str]) -> str:
    """``["phases", "5", "duration"]`` → ``phases[5].duration``."""
    path = ""
    for part in parts:
        path += f"[{part}]" if re.fullmatch(r"-?\d+", part) else ("." if path else "") + part
    return path


def _list_index(items: list[Any], part: str) -> int | None:
    if re.fullmatch(r"-?\d+", part):
        index = int(part)
        return index if -len(items) <= index < len(items) else None
    for index, item in enumerate(items):
        if isinstance(item, dict) and item.get("name") == part:
            return index
    return None


def load_scenario(path: str | Path, overrides: Sequence[str] = (),
                  check_fmus: bool = True,
                  assignments: Sequence[tuple[str, Any]] = ()) -> Scenario:
    """Read, override, validate a scenario file; with ``check_fmus`` also check that every
    FMU exists and that every variable named exists in its modelDescription.

    ``overrides`` are ``--set`` texts (``"KEY=VALUE"``, the value TOML); ``assignments``
    are (dotted key, value) pairs applied after them, the values already parsed (a sweep's).
    """
    path = Path(path)
    file = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"{file}: scenario file not found") from None
    except UnicodeDecodeError as error:
        if path.suffix.lower() == ".fmu" or zipfile.is_zipfile(path):
            raise ScenarioError(f"{file}: not a scenario file (a TOML text) but an FMU; a "
                                "scenario names its FMUs under [[plants]] (crm-cosim fmu "
                                "info shows an FMU's variables)") from None
        raise ScenarioError(f"{file}: cannot read scenario file: {error}") from None
    except OSError as error:
        raise ScenarioError(f"{file}: cannot read scenario file: {error}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"{file}: invalid TOML: {error}") from None
    for item in overrides:
        parts, value = parse_override(item)
        apply_override(data, parts, value, item)
    for key, value in assignments:
        apply_override(data, split_key(key), value, f"{key}={value!r}")
    data.setdefault("name", path.stem)
    if "source" in data:
        raise ScenarioError(f"{file}: unknown key 'source'")
    data["source"] = file
    old_names = renamed.renamed(data)
    if old_names:
        listed = "; ".join(f"{key}: {message}" for key, message in old_names)
        raise ScenarioError(f"{file}: {listed} (`crm-cosim migrate {file}` rewrites "
                            f"{'them' if len(old_names) > 1 else 'it'})")
    try:
        scenario = Scenario.model_validate(data)
    except ValidationError as error:
        raise ScenarioError(_format_validation_error(file, error)) from None
    check_consistency(scenario)
    for message in unused_tables(scenario):
        warnings.warn(message, ScenarioWarning, stacklevel=2)
    if check_fmus:
        check_plant_variables(scenario)
    return scenario

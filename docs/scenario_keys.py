"""MkDocs hook: the scenario key table of ``scenarios.md``, generated from the schema.

The marker ``<!-- scenario-keys -->`` in ``docs/manual/scenarios.md`` is replaced at build
time by one table row per field of `crm_cosim.scenario.schema.Scenario` and of every
table under it (key path, type, default, description), read from
``scenario_json_schema()``: the same JSON Schema that ``crm-cosim schema`` writes.
A field without a ``description=`` fails the build, so the reference cannot drift.
"""

from __future__ import annotations

import html
import json
from typing import Any

MARKER = "<!-- scenario-keys -->"

_NAMES = {"SignalSpec": "signal table", "TargetSpec": "target table"}


def _ref_name(node: dict[str, Any]) -> str | None:
    ref = node.get("$ref")
    return ref.rsplit("/", 1)[-1] if ref else None


def _bound(node: dict[str, Any]) -> str:
    for key, sign in (("exclusiveMinimum", ">"), ("minimum", "≥")):
        if key in node:
            return f" {sign} {node[key]:g}"
    return ""


def _unwrap(node: dict[str, Any]) -> dict[str, Any]:
    """``{"allOf": [X], ...}`` (how older pydantic puts a default beside a ``$ref``) as X."""
    if len(node.get("allOf", ())) == 1:
        return {**node["allOf"][0], **{k: v for k, v in node.items() if k != "allOf"}}
    return node


def _type(node: dict[str, Any]) -> str:
    """A short reading of a JSON Schema node: ``number > 0``, ``list of string``, ..."""
    node = _unwrap(node)
    if "const" in node:
        return json.dumps(node["const"])
    if "enum" in node:
        return " or ".join(json.dumps(value) for value in node["enum"])
    if _ref_name(node):
        return "table"
    if "oneOf" in node and "discriminator" in node:
        kinds = sorted(node["discriminator"]["mapping"])
        return f"table ({node['discriminator']['propertyName']}: {', '.join(kinds)})"
    if "anyOf" in node:
        parts = [_type(branch) for branch in node["anyOf"] if branch.get("type") != "null"]
        return " or ".join(dict.fromkeys(parts))
    kind = node.get("type")
    if kind == "array":
        if "prefixItems" in node:
            return "[" + ", ".join(_type(item) for item in node["prefixItems"]) + "]"
        return f"list of {_type(node.get('items', {}))}"
    if kind == "object":
        values = node.get("additionalProperties")
        return f"table of {_type(values)}" if isinstance(values, dict) and values else "table"
    if kind is None:
        return "any"
    return f"{kind}{_bound(node)}"


def _tables(node: dict[str, Any], path: str) -> list[tuple[str, str]]:
    """The tables (``$defs`` names) a field holds, each with the key path of its keys."""
    found = []
    node = _unwrap(node)
    for branch in node.get("anyOf", [node]):
        branch = _unwrap(branch)
        name = _ref_name(branch)
        if name:
            found.append((name, path))
        elif "oneOf" in branch:
            found += [(_ref_name(variant), path) for variant in branch["oneOf"]]
        elif branch.get("type") == "array" and isinstance(branch.get("items"), dict):
            found += [(name, f"{path}[]") for name, _ in _tables(branch["items"], path)]
        elif branch.get("type") == "object" and isinstance(branch.get("additionalProperties"),
                                                            dict):
            found += [(name, f"{path}.<name>")
                      for name, _ in _tables(branch["additionalProperties"], path)]
    return found


def _cell(text: str) -> str:
    return html.escape(text, quote=False).replace("|", "\\|").replace("\n", " ")


def key_rows(schema: dict[str, Any]) -> list[tuple[str, str, str, str]]:
    """(key path, type, default, description) of every field, depth first; a table met
    again (``models.<name>`` after ``model``, a signal inside ``sum``) is not repeated."""
    defs = schema.get("$defs", {})
    expanded: dict[str, str] = {}
    rows: list[tuple[str, str, str, str]] = []

    def walk(table: dict[str, Any], prefix: str) -> None:
        required = set(table.get("required", []))
        for key, node in table.get("properties", {}).items():
            path = f"{prefix}{key}"
            description = node.get("description")
            if not description:
                raise ValueError(f"scenario key {path!r} has no description in the schema")
            if key in required:
                default = "required"
            elif node.get("default") is None:
                default = "–"
            else:
                default = f"`{json.dumps(node['default'], ensure_ascii=False)}`"
            inner = _tables(node, path)
            again = [expanded[name] for name, _ in inner if name in expanded]
            if again:
                description += f" Its keys are those of `{again[0]}`."
            rows.append((f"`{path}`", _type(node), default, description))
            for name, inner_path in inner:
                if name not in expanded:
                    expanded[name] = inner_path
                    walk(defs[name], f"{inner_path}.")

    walk(schema, "")
    return rows


def key_table() -> str:
    """The Markdown table of every scenario key."""
    from crm_cosim.scenario.schema import scenario_json_schema

    lines = ["| key | type | default | description |", "|---|---|---|---|"]
    for path, kind, default, description in key_rows(scenario_json_schema()):
        lines.append(f"| {_key_cell(path)} | {_cell(kind)} | {default} | {_cell(description)} |")
    return "\n".join(lines)


def _key_cell(path: str) -> str:
    """A key path as code that a narrow column may break after a dot, never inside a name
    (``plants[].<wbr>fmu``; the stylesheet forbids other breaks in that column)."""
    name = html.escape(path.strip("`"))
    return "<code>" + name.replace(".", ".<wbr>") + "</code>"


def on_page_markdown(markdown: str, page: Any, **_: Any) -> str:
    """MkDocs event: put the generated table where the marker is."""
    if MARKER not in markdown:
        return markdown
    return markdown.replace(MARKER, key_table())

"""JSON Schemas of the log's channels and the conversion of Python/numpy data to JSON.

Every channel of a crm-cosim log carries JSON messages described by a JSON Schema, so that
Foxglove (or any MCAP tool) lists and plots the fields without conversion.  Fixed channels
(plants, ``/crm/state``, ``/events``) have hand-written schemas; channels fed by records
(``/mpc``, ``/model``, ``/metrics``, ...) get a schema inferred from their first message.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

#: foxglove.Log severity levels (https://docs.foxglove.dev/docs/visualization/message-schemas/log)
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
LOG_LEVEL_NAMES = {value: key for key, value in LOG_LEVELS.items()}

_NUMBER = {"type": ["number", "null"]}


def _foxglove_time() -> dict[str, Any]:
    """The ``time`` type of the Foxglove schemas (seconds and nanoseconds)."""
    return {
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
        },
    }


def foxglove_log_schema() -> dict[str, Any]:
    """The ``foxglove.Log`` schema, plus the optional ``phase`` and ``details`` of an event."""
    return {
        "title": "foxglove.Log",
        "description": "A log message",
        "type": "object",
        "properties": {
            "timestamp": _foxglove_time(),
            "level": {
                "title": "foxglove.LogLevel",
                "description": "Log level",
                "oneOf": [
                    {"title": "UNKNOWN", "const": 0},
                    {"title": "DEBUG", "const": 1},
                    {"title": "INFO", "const": 2},
                    {"title": "WARNING", "const": 3},
                    {"title": "ERROR", "const": 4},
                    {"title": "FATAL", "const": 5},
                ],
            },
            "message": {"type": "string"},
            "name": {"type": "string", "description": "Process or node name"},
            "file": {"type": "string", "description": "Filename"},
            "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
            "phase": {"type": ["string", "null"], "description": "Phase the event belongs to"},
            "details": {"type": "object", "description": "Structured data of the event"},
        },
    }


def foxglove_compressed_image_schema() -> dict[str, Any]:
    """The ``foxglove.CompressedImage`` schema (JSON encoding: ``data`` is base64)."""
    return {
        "title": "foxglove.CompressedImage",
        "description": "A compressed image",
        "type": "object",
        "properties": {
            "timestamp": _foxglove_time(),
            "frame_id": {"type": "string", "description": "Frame of reference for the image"},
            "data": {"type": "string", "contentEncoding": "base64",
                     "description": "Compressed image data"},
            "format": {"type": "string", "description": "Image format: png, jpeg, webp"},
        },
    }


_VALUE_SCHEMA = {"float": _NUMBER, "integer": {"type": ["integer", "null"]},
                 "boolean": {"type": ["boolean", "null"]}, "string": {"type": "string"},
                 "binary": {"type": "string", "contentEncoding": "base64"}}


def field_schema(number: str, shape: Sequence[int] = ()) -> dict[str, Any]:
    """The schema of one plant variable: a number, integer or boolean, nested in arrays
    as its shape says."""
    schema = dict(_VALUE_SCHEMA[number])
    for size in reversed(tuple(shape)):
        schema = {"type": "array", "items": schema, "minItems": size, "maxItems": size}
    return schema


def plant_schema(name: str, inputs: Sequence[str], outputs: Sequence[str],
                 input_fields: Sequence[Any] = (), output_fields: Sequence[Any] = ()
                 ) -> dict[str, Any]:
    """Schema of ``/plant/<name>``: time, inputs and outputs as named fields (numbers, or
    as ``input_fields``/``output_fields`` describe them: integers, booleans, arrays)."""
    def properties(names: Sequence[str], fields: Sequence[Any]) -> dict[str, Any]:
        if not fields:
            return {v: dict(_NUMBER) for v in names}
        return {f.name: field_schema(f.number, f.shape) for f in fields}

    return {
        "title": f"crm_cosim.PlantStep.{name}",
        "description": f"One communication step of plant {name!r}: inputs applied over the "
        "step that ended at t, outputs at t",
        "type": "object",
        "properties": {
            "t": {"type": "number", "description": "simulation time [s]"},
            "inputs": {"type": "object", "properties": properties(inputs, input_fields)},
            "outputs": {"type": "object", "properties": properties(outputs, output_fields)},
        },
        "required": ["t", "inputs", "outputs"],
    }


def crm_state_schema(features: Sequence[str], n_clusters: int) -> dict[str, Any]:
    """Schema of ``/crm/state``: label, coefficients per feature, distance to the centroid."""
    coefficient = {"type": "array", "items": dict(_NUMBER), "minItems": n_clusters,
                   "maxItems": n_clusters}
    return {
        "title": "crm_cosim.ClusterState",
        "description": "Cluster assignment and cluster coefficients of one sample",
        "type": "object",
        "properties": {
            "t": {"type": "number"},
            "phase": {"type": ["string", "null"]},
            "label": {"type": "integer", "minimum": 0, "maximum": n_clusters - 1},
            "distance": {"type": ["number", "null"],
                         "description": "distance to the nearest centroid (normalised units)"},
            "coefficients": {"type": "object",
                             "properties": {f: dict(coefficient) for f in features}},
        },
        "required": ["t", "label", "distance", "coefficients"],
    }


def infer_schema(value: Any, title: str | None = None) -> dict[str, Any]:
    """A JSON Schema describing a JSON-ready value (numbers are nullable).

    The items of a list are described by one schema that fits every item (object
    properties united, types widened, ``null`` allowed where an item has ``None``), so a
    list of tables that differ, such as a scenario's phases, validates item by item.  A
    value that is only ever ``None`` gets an open schema: its type is unknown.
    """
    schema = _open_nulls(_infer(value))
    if title is not None:
        schema["title"] = title
    return schema


_NULL = {"type": "null"}


def _infer(value: Any) -> dict[str, Any]:
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, int):
        return {"type": ["integer", "null"]}
    if isinstance(value, float):
        return dict(_NUMBER)
    if value is None:
        return dict(_NULL)
    if isinstance(value, str):
        return {"type": "string"}
    if isinstance(value, dict):
        return {"type": "object", "properties": {str(k): _infer(v) for k, v in value.items()}}
    if isinstance(value, list):
        schema: dict[str, Any] = {"type": "array"}
        if value:
            items = _infer(value[0])
            for item in value[1:]:
                items = merge_schemas(items, _infer(item))
            schema["items"] = items
        return schema
    return {}


def _open_nulls(schema: dict[str, Any]) -> dict[str, Any]:
    """Replace every schema that allows only ``null`` by the open schema ``{}``."""
    if schema == _NULL:
        return {}
    out = dict(schema)
    if "properties" in out:
        out["properties"] = {k: _open_nulls(v) for k, v in out["properties"].items()}
    if "items" in out:
        out["items"] = _open_nulls(out["items"])
    return out


def _types(schema: dict[str, Any]) -> set[str]:
    kind = schema.get("type", ())
    return {kind} if isinstance(kind, str) else set(kind)


def _with_types(schema: dict[str, Any], types: set[str]) -> dict[str, Any]:
    if "integer" in types and "number" in types:
        types = types - {"integer"}
    ordered = sorted(types, key=lambda t: (t == "null", t))
    return {**schema, "type": ordered[0] if len(ordered) == 1 else ordered}


def merge_schemas(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """The narrowest schema of `infer_schema`'s kind that both ``a`` and ``b`` accept
    (an open schema ``{}`` absorbs the other)."""
    if not a or not b:
        return {}
    merged: dict[str, Any] = {}
    if "properties" in a or "properties" in b:
        pa, pb = a.get("properties", {}), b.get("properties", {})
        merged["properties"] = {key: merge_schemas(pa[key], pb[key]) if key in pa and key in pb
                                else pa.get(key, pb.get(key)) for key in {**pa, **pb}}
    if "items" in a and "items" in b:
        merged["items"] = merge_schemas(a["items"], b["items"])
    elif "items" in a or "items" in b:  # an empty list says nothing about its items
        merged["items"] = a.get("items", b.get("items"))
    return _with_types(merged, _types(a) | _types(b))


def to_jsonable(value: Any) -> Any:
    """Plain JSON data from numpy arrays/scalars, tuples, paths, ...; NaN/Inf become null."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        if value and all(type(v) is float for v in value):
            total = sum(value)
            if total - total == 0.0:  # all finite: already plain JSON
                return list(value)
            return [v if math.isfinite(v) else None for v in value]
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "fc":
            value = value.real.astype(float)
            if not np.isfinite(value).all():
                return to_jsonable(value.astype(object).tolist())
        return value.tolist()
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def dumps(value: Any) -> bytes:
    """Compact JSON bytes of any value `to_jsonable` accepts."""
    return json.dumps(to_jsonable(value), separators=(",", ":"), allow_nan=False).encode()


def json_key(name: str) -> str:
    """``name`` as a JSON string literal, safe to embed in a ``%``-format template."""
    return json.dumps(name).replace("%", "%%")

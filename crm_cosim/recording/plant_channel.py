"""One plant's channel of the log: `PlantChannel`, its pre-built JSON template of a
communication step (floats, integers, Booleans, arrays, Strings and Binaries as the plant's
fields describe them)."""

from __future__ import annotations

import base64
import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from crm_cosim.recording import schemas


class PlantChannel:
    """A plant's channel with its pre-built JSON template (one ``%`` format per step).

    Float values are written with ``%r`` (the shortest repr that round-trips), integers
    with ``%d``, booleans as ``true``/``false`` and arrays as (nested) JSON arrays, as the
    plant's `SignalField` objects say; a plant of float
    scalars only (most) pays nothing for the others."""

    __slots__ = ("log", "mirror", "steps", "template", "n_values", "input_fields",
                 "output_fields", "n_inputs", "booleans", "text_fields", "texts", "plain")

    def __init__(self, topic: Any, inputs: Sequence[Any], outputs: Sequence[Any],
                 text_inputs: Sequence[Any] = (), text_outputs: Sequence[Any] = ()):
        self.log = topic.log
        self.mirror = topic.mirror
        self.steps = 0
        self.input_fields = tuple(inputs)
        self.output_fields = tuple(outputs)
        self.n_inputs = sum(f.size for f in self.input_fields)
        #: the String and Binary fields, and their latest values as JSON (see on_text)
        self.text_fields = (tuple(text_inputs), tuple(text_outputs))
        self.texts: tuple[list[str], list[str]] = ([], [])
        fields_in = ",".join([_field_template(f) for f in self.input_fields]
                             + [f"{schemas.json_key(f.name)}:%s" for f in text_inputs])
        fields_out = ",".join([_field_template(f) for f in self.output_fields]
                              + [f"{schemas.json_key(f.name)}:%s" for f in text_outputs])
        self.template = '{"t":%r,"inputs":{' + fields_in + '},"outputs":{' + fields_out + "}}"
        self.n_values = self.n_inputs + sum(f.size for f in self.output_fields)
        positions, start = [], 0
        for f in self.input_fields + self.output_fields:
            if f.number == "boolean":
                positions.extend(range(start, start + f.size))
            start += f.size
        #: the positions of boolean values (written as ``true``/``false``)
        self.booleans = tuple(positions)
        #: float values only: the template takes them as they are
        self.plain = not self.booleans and not text_inputs and not text_outputs

    def encode(self, t: float, values: list[Any]) -> bytes:
        """JSON for a step whose values are all finite."""
        for i in self.booleans:
            values[i] = "true" if values[i] else "false"
        if self.text_fields[0] or self.text_fields[1]:  # the texts after each group
            values = (values[:self.n_inputs] + self.texts[0] + values[self.n_inputs:]
                      + self.texts[1])
        return (self.template % (t, *values)).encode()

    def encode_slow(self, t: float, values: list[float]) -> bytes:
        """JSON for a step with non-finite values (written as ``null``)."""
        inputs = _structured(self.input_fields, values[:self.n_inputs])
        outputs = _structured(self.output_fields, values[self.n_inputs:])
        for group, fields, texts in ((inputs, self.text_fields[0], self.texts[0]),
                                     (outputs, self.text_fields[1], self.texts[1])):
            for f, text in zip(fields, texts, strict=True):
                group[f.name] = json.loads(text)
        return schemas.dumps({"t": t, "inputs": inputs, "outputs": outputs})


def text_json(value: Any) -> str:
    """A String's or Binary's value as JSON (a Binary as its base64 digits)."""
    if isinstance(value, bytes | bytearray):
        return json.dumps(base64.b64encode(bytes(value)).decode("ascii"))
    return json.dumps(str(value), ensure_ascii=False)


def _field_template(field: Any) -> str:
    """The ``%`` template of one field's values (see `_PlantChannel`)."""
    one = {"float": "%r", "integer": "%d", "boolean": "%s"}[field.number]
    text = one
    for size in reversed(field.shape):
        text = "[" + ",".join([text] * size) + "]"
    return f"{schemas.json_key(field.name)}:{text}"


def _structured(fields: Sequence[Any], values: Sequence[float]) -> dict[str, Any]:
    """The fields' values as JSON-ready objects (arrays nested, integers and booleans as
    such, non-finite values as ``None``)."""
    out: dict[str, Any] = {}
    start = 0
    for f in fields:
        chunk = np.asarray(values[start:start + f.size], dtype=float)
        start += f.size
        items: list[Any] = [None if not np.isfinite(x) else
                            (bool(x) if f.number == "boolean" else
                             int(x) if f.number == "integer" else float(x)) for x in chunk]
        out[f.name] = np.array(items, dtype=object).reshape(f.shape).tolist() \
            if f.shape else items[0]
    return out

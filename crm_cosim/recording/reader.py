"""Reading a crm-cosim MCAP log back into numpy arrays, recovering truncated files.

`read_log` scans the file record by record and keeps every complete record, so a
file whose writer was killed (no summary, no footer, a half-written chunk) is read as far
as it goes; `RunLog.truncation` then says in one line where it stopped.
"""

from __future__ import annotations

import base64
import contextlib
import io
import json
import struct
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from crm_cosim.errors import LogReadError
from crm_cosim.recording.schemas import LOG_LEVEL_NAMES

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_OPCODE = 0x02
_RECORD_HEADER = struct.Struct("<BQ")


@dataclass
class PlantSeries:
    """Every communication step of one plant: ``t`` (T,), ``inputs`` (T, n_u),
    ``outputs`` (T, n_y), with the variable names in column order; ``texts`` the values of
    its String variables (``str``) and Binary ones (``bytes``) by name, one per step."""

    name: str
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    t: np.ndarray
    inputs: np.ndarray
    outputs: np.ndarray
    texts: dict[str, list[Any]] = field(default_factory=dict)

    def output(self, name: str) -> np.ndarray:
        """One output column by variable name."""
        return self.outputs[:, self.output_names.index(name)]

    def input(self, name: str) -> np.ndarray:
        """One input column by variable name."""
        return self.inputs[:, self.input_names.index(name)]

    def between(self, t0: float, t1: float) -> np.ndarray:
        """Boolean mask of the steps with ``t0 <= t <= t1``."""
        eps = 1e-9 * max(1.0, abs(t1))
        return (self.t >= t0 - eps) & (self.t <= t1 + eps)


@dataclass(frozen=True)
class LoggedEvent:
    """One ``/events`` message."""

    t: float
    level: str
    message: str
    source: str
    phase: str | None
    details: dict[str, Any]


@dataclass(frozen=True)
class Phase:
    """A phase as the log recorded it (``end`` is ``None`` if the log stops inside it)."""

    name: str
    start: float
    end: float | None
    duration: float


@dataclass
class RunLog:
    """A run read back from its MCAP log.

    Attributes:
        config: the ``/run/config`` message (resolved scenario, versions, seeds).
        plants: ``/plant/<name>`` as `PlantSeries`.
        crm_state: ``/crm/state`` columns: ``t``, ``label``, ``distance``, ``phase``,
            ``coefficients`` (T, n_features, K), plus ``features``; ``None`` if absent.
        mpc: ``/mpc`` columns (``t`` plus every field; numbers as float arrays, equal-length
            lists stacked, others as object arrays); empty dict if absent.
        model, metrics: the last ``/model`` / ``/metrics`` message, or ``None``.
        events: every ``/events`` message in time order.
        records: every other channel (and ``/model``) as a list of ``(t, message)``.
        message_counts: messages read per topic.
        images: every ``foxglove.CompressedImage`` channel as ``(t, data, format)`` tuples
            (decoded bytes, time order); these channels are not in ``records``.
        truncated: the file ended before its footer; ``truncation`` says where.
    """

    path: Path
    config: dict[str, Any]
    plants: dict[str, PlantSeries]
    crm_state: dict[str, Any] | None
    mpc: dict[str, np.ndarray]
    model: dict[str, Any] | None
    metrics: dict[str, Any] | None
    events: list[LoggedEvent]
    records: dict[str, list[tuple[float, dict[str, Any]]]]
    message_counts: dict[str, int]
    truncated: bool = False
    truncation: str | None = None
    topics: tuple[str, ...] = field(default=())
    images: dict[str, list[tuple[float, bytes, str]]] = field(default_factory=dict)

    @property
    def models(self) -> dict[str, dict[str, Any]]:
        """Every ``/model`` message by its ``name`` field (the last one per name)."""
        found: dict[str, dict[str, Any]] = {}
        for _, message in self.records.get("/model", []):
            found[str(message.get("name", "model"))] = message
        return found

    def record_columns(self, topic: str) -> dict[str, np.ndarray]:
        """Columns of any record channel (``t`` = log time), as for ``/mpc``."""
        if topic == "/mpc":
            return self.mpc
        items = self.records.get(topic, [])
        if not items:
            return {}
        columns = record_table([m for _, m in items])
        columns.setdefault("t", np.array([t for t, _ in items]))
        return columns

    @property
    def phases(self) -> list[Phase]:
        """Phases in order, from ``/run/phase``."""
        phases: list[Phase] = []
        for t, message in self.records.get("/run/phase", []):
            name = str(message.get("phase"))
            if message.get("event") == "start":
                phases.append(Phase(name, t, None, float(message.get("duration") or 0.0)))
            elif phases and phases[-1].name == name and phases[-1].end is None:
                phases[-1] = Phase(name, phases[-1].start, t, phases[-1].duration)
        return phases

    @property
    def status(self) -> str:
        """``completed``, ``failed``, ``interrupted`` or ``truncated``."""
        for event in reversed(self.events):
            if event.details.get("kind") == "run_end":
                return str(event.details.get("status", "unknown"))
        return "truncated" if self.truncated else "unknown"

    def errors(self) -> list[LoggedEvent]:
        """Events of level error or fatal."""
        return [e for e in self.events if e.level in ("error", "fatal")]


#: Top-level records that hold schemas, channels or messages (Schema, Channel, Message,
#: Chunk); the rest (header, indexes, statistics, footer, ...) is not needed to read a run.
_CONTENT_OPCODES = frozenset({0x03, 0x04, 0x05, 0x06})


def _top_level_records(data: bytes, end: int) -> Iterator[tuple[int, int, int]]:
    """``(opcode, start, stop)`` of each whole top-level record in ``data[8:end]``."""
    offset = len(MAGIC)
    while offset + _RECORD_HEADER.size <= end:
        opcode, length = _RECORD_HEADER.unpack_from(data, offset)
        stop = offset + _RECORD_HEADER.size + length
        if stop > end:
            return
        yield opcode, offset, stop
        offset = stop


def _valid_prefix(data: bytes, path: Path) -> tuple[int, bool]:
    """Length of the prefix made of whole records, and whether the footer was reached."""
    if not data:
        raise LogReadError(f"log {path} is empty (0 bytes): not an MCAP file")
    if len(data) < len(MAGIC) and MAGIC.startswith(data):
        raise LogReadError(f"log {path} is truncated inside its header ({len(data)} of "
                       f"{len(MAGIC)} magic bytes): nothing to read")
    if not data.startswith(MAGIC):
        raise LogReadError(f"log {path} is not an MCAP file (bad magic bytes)")
    offset = len(MAGIC)
    for opcode, _, stop in _top_level_records(data, len(data)):
        offset = stop
        if opcode == _FOOTER_OPCODE:
            return offset, data[offset:offset + len(MAGIC)] == MAGIC
    return offset, False


def record_table(messages: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """Column arrays from a list of JSON messages: numbers → float arrays (null → NaN),
    equal-shape lists → stacked float arrays, anything else → object arrays."""
    keys: list[str] = []
    for message in messages:
        for key in message:
            if key not in keys:
                keys.append(key)
    columns: dict[str, np.ndarray] = {}
    for key in keys:
        values = [m.get(key) for m in messages]
        numbers = [v for v in values if v is not None]
        if all(isinstance(v, int | float) and not isinstance(v, bool) for v in numbers):
            columns[key] = np.array([np.nan if v is None else v for v in values], dtype=float)
            continue
        if numbers and all(isinstance(v, list) for v in numbers):
            try:
                arrays = [np.asarray(v, dtype=float) for v in numbers]
                shape = arrays[0].shape
                if all(a.shape == shape for a in arrays):
                    filler = np.full(shape, np.nan)
                    columns[key] = np.stack(
                        [filler if v is None else np.asarray(v, dtype=float) for v in values])
                    continue
            except (TypeError, ValueError):
                pass
        column = np.empty(len(values), dtype=object)
        column[:] = values
        columns[key] = column
    return columns


def read_log(path: str | Path) -> RunLog:
    """Read a crm-cosim MCAP log into arrays; a truncated file is read as far as it goes."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise LogReadError(f"log file not found: {path}") from None
    except OSError as error:
        raise LogReadError(f"cannot read log {path}: {error.strerror}") from None
    valid, complete = _valid_prefix(data, path)

    schemas_: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    by_topic: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    stopped: str | None = None
    last_ns = 0
    # Each top-level record is read on its own, so a damaged chunk loses its own messages
    # only (its CRC is checked: damaged bytes must not decode into wrong numbers); channels
    # are resolved at the end (the summary repeats every channel and schema).
    raw_messages: list[tuple[int, int, bytes]] = []
    lost_chunks: list[tuple[int, str]] = []  # (byte offset, reason)
    for opcode, start, end in _top_level_records(data, valid):
        if opcode not in _CONTENT_OPCODES:
            continue
        try:
            for record in StreamReader(io.BytesIO(data[start:end]), skip_magic=True,
                                       validate_crcs=True).records:
                if isinstance(record, Message):
                    raw_messages.append((record.channel_id, record.log_time, record.data))
                elif isinstance(record, Channel):
                    channels.setdefault(record.id, record)
                elif isinstance(record, Schema):
                    schemas_.setdefault(record.id, record)
        except EndOfFile:
            pass  # the end of this record's bytes
        except Exception as error:  # noqa: BLE001 - McapError, struct, zstd/lz4 errors ...
            lost_chunks.append((start, f"{type(error).__name__}: {error}".rstrip(": ")))
    for channel_id, log_time, payload in raw_messages:
        channel = channels.get(channel_id)
        if channel is not None:
            by_topic[channel.topic].append((log_time, payload))
            last_ns = max(last_ns, log_time)
    if lost_chunks:
        where, reason = lost_chunks[0]
        stopped = (f"{len(lost_chunks)} unreadable record(s) skipped with their messages, "
                   f"the first at byte {where} ({reason})")

    decoded: dict[str, list[tuple[float, dict[str, Any]]]] = {}
    damaged: list[tuple[str, float]] = []  # messages whose bytes are not a JSON object
    for topic, items in by_topic.items():
        items.sort(key=lambda item: item[0])
        decoded[topic] = []
        for ns, payload in items:
            message = _json_object(payload)
            if message is None:
                damaged.append((topic, ns / 1e9))
            else:
                decoded[topic].append((ns / 1e9, message))
    for channel in channels.values():
        for key in ("inputs", "outputs"):
            if _json_object(channel.metadata.get(key, "[]").encode(), list) is None:
                damaged.append((f"the metadata of {channel.topic}", 0.0))
                channel.metadata.pop(key)
    if damaged and stopped is None:
        where, t_bad = damaged[0]
        stopped = (f"{len(damaged)} unreadable message(s) skipped, the first on {where} at "
                   f"t = {t_bad:g} s")

    truncated = not complete or stopped is not None
    truncation = None
    if truncated:
        reason = stopped or "the writer did not finish the file (no summary/footer)"
        reach = (f"messages up to t = {last_ns / 1e9:g} s" if by_topic
                 else "no complete message")
        state = "truncated" if not complete else "damaged"
        truncation = (f"log {path.name} is {state}: {reason}; read {valid} of {len(data)} "
                      f"bytes, {reach}")

    plants: dict[str, PlantSeries] = {}
    for channel in channels.values():
        if not channel.topic.startswith("/plant/"):
            continue
        name = channel.topic[len("/plant/"):]
        inputs = tuple(json.loads(channel.metadata.get("inputs", "[]")))
        outputs = tuple(json.loads(channel.metadata.get("outputs", "[]")))
        messages = [m for _, m in decoded.get(channel.topic, [])]
        if not inputs and messages:
            inputs = tuple(messages[0]["inputs"])
        if not outputs and messages:
            outputs = tuple(messages[0]["outputs"])
        t = np.array([m["t"] for m in messages], dtype=float)
        arrays = bool(messages) and any(isinstance(value, list) for key in ("inputs", "outputs")
                                        for value in messages[0][key].values())
        if arrays:  # an array variable's values as the plant's columns name[i,j]
            messages = [{**m, "inputs": _flat(m["inputs"]), "outputs": _flat(m["outputs"])}
                        for m in messages]
        U = np.array([[_number(m["inputs"].get(v)) for v in inputs] for m in messages],
                     dtype=float).reshape(len(messages), len(inputs))
        Y = np.array([[_number(m["outputs"].get(v)) for v in outputs] for m in messages],
                     dtype=float).reshape(len(messages), len(outputs))
        texts: dict[str, list[Any]] = {}
        with contextlib.suppress(ValueError, TypeError, KeyError):
            declared = json.loads(channel.metadata.get("fields", "{}"))
            for which in ("inputs", "outputs"):
                for text_name, number, _ in declared.get(which, []):
                    if number == "string":
                        texts[text_name] = [m[which].get(text_name) for m in messages]
                    elif number == "binary":  # logged as base64 digits
                        texts[text_name] = [None if m[which].get(text_name) is None else
                                            base64.b64decode(m[which][text_name])
                                            for m in messages]
        plants[name] = PlantSeries(name, inputs, outputs, t, U, Y, texts)

    crm_state = None
    if decoded.get("/crm/state"):
        messages = [m for _, m in decoded["/crm/state"]]
        features = tuple(messages[0]["coefficients"])
        crm_state = {
            "t": np.array([m["t"] for m in messages], dtype=float),
            "label": np.array([m["label"] for m in messages], dtype=int),
            "distance": np.array([_number(m.get("distance")) for m in messages], dtype=float),
            "phase": np.array([m.get("phase") for m in messages], dtype=object),
            "coefficients": np.array(
                [[[_number(c) for c in m["coefficients"][f]] for f in features]
                 for m in messages], dtype=float),
            "features": features,
        }

    events = [
        LoggedEvent(t=t, level=LOG_LEVEL_NAMES.get(m.get("level", 0), "unknown"),
                    message=m.get("message", ""), source=m.get("name", ""),
                    phase=m.get("phase"), details=m.get("details") or {})
        for t, m in decoded.get("/events", [])
    ]
    mpc = {}
    if decoded.get("/mpc"):
        mpc = record_table([m for _, m in decoded["/mpc"]])
        mpc.setdefault("t", np.array([t for t, _ in decoded["/mpc"]]))
    config = decoded["/run/config"][0][1] if decoded.get("/run/config") else {}
    model = decoded["/model"][-1][1] if decoded.get("/model") else None
    metrics = decoded["/metrics"][-1][1] if decoded.get("/metrics") else None
    image_topics = {c.topic for c in channels.values()
                    if c.schema_id in schemas_
                    and schemas_[c.schema_id].name == "foxglove.CompressedImage"}
    images = {topic: [(t, _image_bytes(m), str(m.get("format", ""))) for t, m in
                      decoded.get(topic, [])] for topic in sorted(image_topics)}
    fixed = {"/run/config", "/crm/state", "/events", "/mpc", "/metrics"} | image_topics
    records = {topic: items for topic, items in decoded.items()
               if topic not in fixed and not topic.startswith("/plant/")}
    return RunLog(path=path, config=config, plants=plants, crm_state=crm_state, mpc=mpc,
                  model=model, metrics=metrics, events=events, records=records,
                  message_counts={topic: len(items) for topic, items in by_topic.items()},
                  truncated=truncated, truncation=truncation,
                  topics=tuple(c.topic for c in channels.values()), images=images)


def _image_bytes(message: dict[str, Any]) -> bytes:
    """The image bytes of a ``foxglove.CompressedImage`` JSON message (empty if damaged)."""
    try:
        return base64.b64decode(str(message.get("data", "")), validate=True)
    except (ValueError, TypeError):
        return b""


def _json_object(payload: bytes, kind: type = dict) -> Any:
    """The JSON value of a message (``None`` when its bytes are damaged)."""
    try:
        value = json.loads(payload)
    except ValueError:  # includes UnicodeDecodeError
        return None
    return value if isinstance(value, kind) else None


def _number(value: Any) -> float:
    return np.nan if value is None else float(value)  # a boolean is 0 or 1


def _flat(values: dict[str, Any]) -> dict[str, Any]:
    """A message's values with each array spread into its elements, ``name[i,j]``
    (1-based, row-major: the names of a plant's columns)."""
    flat: dict[str, Any] = {}
    for name, value in values.items():
        if not isinstance(value, list):
            flat[name] = value
            continue
        array = np.array(value, dtype=object)
        for index in np.ndindex(*array.shape):
            flat[f"{name}[{','.join(str(i + 1) for i in index)}]"] = array[index]
    return flat

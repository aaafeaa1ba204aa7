"""The MCAP recorder: an observer of the orchestrator that writes everything to one file.

Layout (see the README's "log layout"): ``/run/config`` (once), ``/run/phase`` (phase
starts and ends), ``/plant/<name>`` (every
communication step), ``/crm/state`` (every sample once a model exists), ``/mpc`` and any
other controller record topic, ``/model``, ``/events`` (``foxglove.Log``), ``/metrics``.
Messages are JSON with a JSON Schema per channel; ``log_time`` and ``publish_time`` are the
simulation time in nanoseconds.  Chunks are zstd-compressed; the file gets a summary,
statistics and chunk/message indexes when the run ends, whether it ended well or not.  A
writer that is killed leaves a file [`crm_cosim.recording.read_log`][crm_cosim.recording.read_log]
reads up to the last complete chunk.  The header and ``/run/config`` are flushed to disk when the
recorder is made, and everything written so far (the plant channels, the initial state) at every
phase start, so even a crash in the first step leaves a readable file that names the run.

The file is written by the Foxglove SDK's MCAP writer (Rust, on the official ``mcap``
crate: about 3x the messages per second of the pure-Python ``mcap`` writer, which the
project keeps for reading, replay and recovery).  Each recorder has its own
``foxglove.Context``, so recorders in one process never see each other's channels.  A
`LiveView` given to the recorder gets every message too.
"""

from __future__ import annotations

import base64
import json
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import foxglove
import numpy as np
from foxglove.mcap import MCAPCompression, MCAPWriteOptions

from crm_cosim.cosim.protocols import Event, Observer, RunInfo
from crm_cosim.errors import LogError, RunInterrupted, error_line
from crm_cosim.recording import schemas
from crm_cosim.recording.plant_channel import PlantChannel, text_json

if TYPE_CHECKING:
    from crm_cosim.recording.live import LiveView

# The SDK reports a sink's failed write to this logger, and carries on; the recorder turns
# the log file's failure into one LogError line itself (see _LogStream), so the SDK's
# multi-line report with a Python traceback inside would only repeat it.
logging.getLogger("foxglove.log_sink_set").setLevel(logging.CRITICAL)

#: topics a viewer that connects late still gets (the set-up, the models, the summary)
LATCHED_TOPICS = frozenset({"/run/config", "/model", "/metrics"})

#: Uncompressed size at which a chunk is compressed and written; small enough that a killed
#: writer loses at most a few thousand steps, large enough to compress well.
DEFAULT_CHUNK_SIZE = 256 * 1024


def seconds_to_ns(t: float) -> int:
    """Simulation time in seconds → integer nanoseconds (non-negative, halves rounded up;
    `MCAPRecorder.on_step` inlines this formula, ``write_crm_states`` vectorises it)."""
    return max(0, int(t * 1e9 + 0.5))


class _Topic:
    """One topic's writers: the log's channel and, during a live view, the viewer's."""

    __slots__ = ("log", "mirror", "messages")

    def __init__(self, log: Any, mirror: Any) -> None:
        self.log = log
        self.mirror = mirror
        self.messages = 0


class _LogStream:
    """The log file as the MCAP writer sees it.  A failing write, seek or flush (disk
    full, I/O error) is remembered and makes the writer stop (it raises into the writer,
    which then refuses further writes); `check` turns it into one
    [`LogError`][crm_cosim.errors.LogError] line for the caller, once, so finishing a run whose log
    broke does not fail again."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._file = open(path, "wb")  # noqa: SIM115 - closed in close()
        self.failed: OSError | None = None
        self._reported = False

    def _guard(self, call: Any, *args: Any) -> Any:
        if self.failed is not None:
            raise self.failed
        try:
            return call(*args)
        except OSError as error:
            self.failed = error
            raise

    def write(self, data: bytes) -> int:
        return self._guard(self._file.write, data)

    def seek(self, offset: int, whence: int = 0) -> int:
        return self._guard(self._file.seek, offset, whence)

    def tell(self) -> int:
        return self._file.tell()

    def flush(self) -> None:
        self._guard(self._file.flush)

    def check(self) -> None:
        """Raise the [`LogError`][crm_cosim.errors.LogError] of the first failure, if not raised
        yet."""
        if self.failed is not None and not self._reported:
            self._reported = True
            raise LogError(f"writing log file {self.path} failed: "
                           f"{self.failed.strerror or type(self.failed).__name__}")

    def close(self) -> None:
        try:
            if self.failed is None:
                self._file.flush()
        except OSError as error:
            self.failed = error
        finally:
            try:
                self._file.close()
            except OSError:  # the buffered tail could not be written; already reported
                pass
        self.check()


class MCAPRecorder(Observer):
    """Observer writing a run to an MCAP file.

    The file is created (and ``/run/config`` written) when the recorder is constructed, so
    that even a run failing before its first step leaves a log.  ``on_end`` records how the
    run ended and finishes the file (summary, indexes, footer); with
    ``finish_on_end=False`` the file stays open for late messages (the summary on
    ``/metrics``) until `close`, which also serves callers that never reached the
    orchestrator.  With ``path=None`` nothing is written to disk: the recorder then only
    feeds its ``live`` view (``crm-cosim run --live --no-record``).

    Example::

        recorder = MCAPRecorder("logs/run.mcap", config={"scenario": {...}})
        orchestrator = Orchestrator(plants, 0.001, observers=[recorder])
    """

    def __init__(self, path: str | Path | None, config: dict[str, Any] | None = None,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, compression: str = "zstd",
                 finish_on_end: bool = True, live: LiveView | None = None) -> None:
        self.path = Path(path) if path is not None else None
        self.finish_on_end = finish_on_end
        self.live = live
        self._context = foxglove.Context()
        self._stream = self._writer = None
        if self.path is not None:
            self._stream, self._writer = self._open(self.path, chunk_size, compression)
        self._topics: dict[str, _Topic] = {}
        self._plants: dict[str, PlantChannel] = {}
        self._n_steps = 0
        self._phase: str | None = None
        self._t = 0.0
        self._closed = False
        self._ended = False
        self._error_logged = False
        self._n_messages = 0
        self._write_json("/run/config", 0.0, config or {}, title="crm_cosim.RunConfig")
        self._register("/events", schemas.foxglove_log_schema())
        self.flush()  # a crash in the very first step still leaves a file naming the run

    def _open(self, path: Path, chunk_size: int, compression: str) -> tuple[_LogStream, Any]:
        blocking = next((folder for folder in reversed(path.parents)
                         if folder.exists() and not folder.is_dir()), None)
        if blocking is not None:
            raise LogError(f"cannot create log file {path}: {blocking} is a file, not a "
                           "directory")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            stream = _LogStream(path)
        except OSError as error:
            raise LogError(f"cannot create log file {path}: "
                           f"{error.strerror or error}") from None
        kind = {"zstd": MCAPCompression.Zstd, "lz4": MCAPCompression.Lz4,
                "none": None}[compression]
        # compression in this thread: the CPU cost of a run stays on its own core
        options = MCAPWriteOptions(compression=kind, chunk_size=chunk_size, profile="",
                                   compression_threads=0)
        return stream, foxglove.open_mcap(stream, context=self._context,
                                          writer_options=options)

    @property
    def message_count(self) -> int:
        """Messages written so far (all channels)."""
        return self._n_messages + self._n_steps

    @property
    def closed(self) -> bool:
        """Whether the file has been finished."""
        return self._closed

    # -- channels ------------------------------------------------------------------------
    @property
    def channel_message_counts(self) -> dict[str, int]:
        """Messages written so far per topic (the plant channels count their steps)."""
        counts = {topic: entry.messages for topic, entry in self._topics.items()}
        for name, plant in self._plants.items():
            counts[f"/plant/{name}"] = plant.steps
        return counts

    def _register(self, topic: str, schema: dict[str, Any], metadata: dict[str, str] | None
                  = None) -> _Topic:
        """A JSON channel on ``topic`` (and on the live view), counted in ``_topics``."""
        entry = self._topics[topic] = self._channel(topic, schema, metadata)
        return entry

    def _channel(self, topic: str, schema: dict[str, Any],
                 metadata: dict[str, str] | None) -> _Topic:
        record = foxglove.Schema(name=schema.get("title", topic), encoding="jsonschema",
                                 data=json.dumps(schema).encode())
        channel = foxglove.Channel(topic, schema=record, message_encoding="json",
                                   context=self._context, metadata=metadata or {})
        mirror = None
        if self.live is not None:
            mirror = self.live.channel(topic, record, metadata or {},
                                       latched=topic in LATCHED_TOPICS)
        return _Topic(channel.base.log, mirror)

    def _write_raw(self, entry: _Topic, t: float, data: bytes) -> None:
        ns = seconds_to_ns(t)
        entry.log(data, ns)
        if entry.mirror is not None:
            entry.mirror(data, ns)
        entry.messages += 1
        self._n_messages += 1
        if self._stream is not None:
            self._stream.check()

    def _write_json(self, topic: str, t: float, data: dict[str, Any],
                    title: str | None = None) -> None:
        payload = schemas.to_jsonable(data)
        entry = self._topics.get(topic)
        if entry is None:
            entry = self._register(
                topic, schemas.infer_schema(payload, title=title or f"crm_cosim{topic}"))
        self._write_raw(entry, t, schemas.dumps(payload))

    def write(self, topic: str, t: float, data: dict[str, Any]) -> None:
        """Write one JSON message on ``topic`` at simulation time ``t`` (channel made lazily,
        its schema inferred from this first message)."""
        if self._closed:
            return
        self._write_json(topic, t, data)

    # -- observer hooks ------------------------------------------------------------------
    def on_start(self, info: RunInfo) -> None:
        self._t = info.t_start
        for plant in info.plants:
            topic = f"/plant/{plant.name}"
            metadata = {"inputs": json.dumps(list(plant.inputs)),
                        "outputs": json.dumps(list(plant.outputs)),
                        "description": plant.description,
                        "step_size": repr(float(info.step_size))}
            # not in _topics: a plant's channel counts its own steps
            inputs, outputs = plant.fields("inputs"), plant.fields("outputs")
            texts_in, texts_out = plant.text_input_fields, plant.text_output_fields
            if plant.input_fields or plant.output_fields or texts_in or texts_out:
                metadata["fields"] = json.dumps(
                    {which: [[f.name, f.number, list(f.shape)] for f in fields]
                     for which, fields in (("inputs", inputs + texts_in),
                                           ("outputs", outputs + texts_out))})
            entry = self._channel(
                topic, schemas.plant_schema(plant.name, plant.inputs, plant.outputs,
                                            inputs + texts_in if texts_in else
                                            plant.input_fields,
                                            outputs + texts_out if texts_out else
                                            plant.output_fields),
                metadata)
            self._plants[plant.name] = PlantChannel(entry, inputs, outputs,
                                                     plant.text_input_fields,
                                                     plant.text_output_fields)

    def flush(self) -> None:
        """Write the chunk in progress and hand everything to the operating system (a
        killed process then loses nothing written so far; a small chunk compresses less,
        so this is called at the run's milestones, not per step)."""
        if not self._closed and self._writer is not None:
            try:
                self._writer.flush()
            except RuntimeError as error:  # the SDK's report of a failed write
                self._stream.check()
                raise LogError(f"writing log file {self.path} failed: {error}") from None

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        channel = self._plants[plant]
        values = inputs.tolist() + outputs.tolist()
        total = sum(values)
        if total - total == 0.0:  # all finite (NaN/Inf would poison the sum)
            data = (channel.template % (t, *values)).encode() if channel.plain \
                else channel.encode(t, values)
        else:
            data = channel.encode_slow(t, values)
        ns = int(t * 1e9 + 0.5)  # seconds_to_ns, inlined: this runs every step
        channel.log(data, ns)
        if channel.mirror is not None:
            channel.mirror(data, ns)
        channel.steps += 1
        self._t = t
        self._n_steps += 1
        if self._stream is not None and self._stream.failed is not None:
            self._stream.check()

    def on_text(self, t: float, plant: str, inputs: list[Any], outputs: list[Any]) -> None:
        channel = self._plants[plant]
        channel.texts = ([text_json(v) for v in inputs], [text_json(v) for v in outputs])

    def on_record(self, t: float, topic: str, data: dict[str, Any]) -> None:
        if not self._closed:
            self._t = t
            self._write_json(topic, t, data)

    def on_event(self, event: Event) -> None:
        if self._closed:
            return
        if event.level in ("error", "fatal"):
            self._error_logged = True
        self._write_event(event.t, event.level, event.message, event.source,
                          event.phase if event.phase is not None else self._phase,
                          event.details)

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self._phase = name
        self._write_json("/run/phase", t, {"phase": name, "event": "start", "t": t,
                                           "duration": duration}, title="crm_cosim.Phase")
        # before the phase's first step: the plant channels (and the initial state) are on
        # disk even if the plant crashes the process in that step
        self.flush()

    def on_phase_end(self, name: str, t: float) -> None:
        self._write_json("/run/phase", t, {"phase": name, "event": "end", "t": t,
                                           "duration": None}, title="crm_cosim.Phase")
        self._phase = None

    def on_end(self, t: float, error: BaseException | None) -> None:
        if self.finish_on_end:
            self.close(t, error)
        else:
            self.end_run(t, error)

    # -- writing helpers for the composition root ------------------------------------------
    def _write_event(self, t: float, level: str, message: str, source: str,
                     phase: str | None, details: dict[str, Any]) -> None:
        if self._closed:
            return
        ns = seconds_to_ns(t)
        record = {"timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
                  "level": schemas.LOG_LEVELS.get(level, 0), "message": message,
                  "name": source, "file": "", "line": 0, "phase": phase, "details": details}
        self._write_raw(self._topics["/events"], t, schemas.dumps(record))

    def write_image(self, topic: str, t: float, data: bytes, image_format: str = "png",
                    frame_id: str = "") -> None:
        """Write one compressed image (e.g. PNG bytes) as ``foxglove.CompressedImage``."""
        if self._closed:
            return
        entry = self._topics.get(topic)
        if entry is None:
            entry = self._register(topic, schemas.foxglove_compressed_image_schema())
        ns = seconds_to_ns(t)
        record = {"timestamp": {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000},
                  "frame_id": frame_id, "data": base64.b64encode(data).decode("ascii"),
                  "format": image_format}
        self._write_raw(entry, t, schemas.dumps(record))

    def log_event(self, t: float, level: str, message: str, source: str = "runner",
                  **details: Any) -> None:
        """Write an event that did not come through the orchestrator (e.g. the model fit)."""
        if level in ("error", "fatal"):
            self._error_logged = True
        self._write_event(t, level, message, source, self._phase, details)

    def write_crm_states(self, t: np.ndarray, labels: np.ndarray, coefficients: np.ndarray,
                         distances: np.ndarray, features: Sequence[str],
                         phase: str | None = None) -> None:
        """Write ``/crm/state`` for samples at times ``t``.

        ``coefficients`` is (T, n_features, K); ``labels`` and ``distances`` are (T,).
        """
        if self._closed or len(t) == 0:
            return
        coefficients = np.asarray(coefficients, dtype=float)
        n_features, n_clusters = coefficients.shape[1:]
        entry = self._topics.get("/crm/state")
        if entry is None:
            entry = self._register(
                "/crm/state", schemas.crm_state_schema(features, n_clusters),
                {"features": json.dumps(list(features)), "n_clusters": str(n_clusters)})
        # derived data: 7 significant digits (3x faster to format than repr)
        row = "[" + ",".join(["%.7g"] * n_clusters) + "]"
        fields = ",".join(f"{schemas.json_key(f)}:{row}" for f in features)
        template = ('{"t":%r,"phase":' + json.dumps(phase).replace("%", "%%")
                    + ',"label":%d,"distance":%.7g,"coefficients":{' + fields + "}}")
        t = np.asarray(t, dtype=float)
        distances = np.asarray(distances, dtype=float)
        flat = coefficients.reshape(len(t), n_features * n_clusters)
        finite = (np.isfinite(flat).all(axis=1) & np.isfinite(distances)).tolist()
        stamps = np.maximum(np.floor(t * 1e9 + 0.5), 0).astype(np.int64).tolist()
        rows = np.column_stack([t, np.asarray(labels, dtype=float), distances, flat])
        log, mirror = entry.log, entry.mirror
        for ok, ns, row in zip(finite, stamps, rows.tolist(), strict=True):
            row[1] = int(row[1])
            if ok:
                data = (template % tuple(row)).encode()
            else:
                values = np.asarray(row[3:]).reshape(n_features, n_clusters)
                data = schemas.dumps({"t": row[0], "phase": phase, "label": row[1],
                                      "distance": row[2],
                                      "coefficients": dict(zip(features, values,
                                                               strict=True))})
            log(data, ns)
            if mirror is not None:
                mirror(data, ns)
        self._n_messages += len(t)
        entry.messages += len(t)
        if self._stream is not None:
            self._stream.check()

    def end_run(self, t: float | None = None, error: BaseException | None = None) -> None:
        """Record how the run ended (a ``run_end`` event, and the error); idempotent.  The
        file stays open for late messages (``/metrics``) until `close`."""
        if self._closed or self._ended:
            return
        self._ended = True
        t = self._t if t is None else t
        if isinstance(error, RunInterrupted | KeyboardInterrupt):
            self._write_event(t, "warning", f"run interrupted at t = {t:g} s", "runner",
                              self._phase, {"kind": "run_end", "status": "interrupted"})
        elif error is not None:
            message = error_line(error)
            if not self._error_logged:
                self._write_event(t, "error", message, "runner", self._phase,
                                  {"kind": "error", "type": type(error).__name__})
            self._write_event(t, "error", f"run failed at t = {t:g} s: {message}",
                              "runner", self._phase, {"kind": "run_end", "status": "failed"})
        else:
            self._write_event(t, "info", f"run completed at t = {t:g} s", "runner",
                              None, {"kind": "run_end", "status": "completed"})

    def close(self, t: float | None = None, error: BaseException | None = None) -> None:
        """Record how the run ended (if not done yet) and finish the file; idempotent."""
        if self._closed:
            return
        try:
            self.end_run(t, error)
        finally:
            self._closed = True
            if self._writer is not None:
                try:
                    self._writer.close()
                except RuntimeError:  # a failed write, reported by the stream just below
                    pass
                finally:
                    self._stream.close()

"""The runner's observers of the orchestrator: the sample store the fits read, the
``/crm/state`` writer, progress bars, Python warnings into the log, and the controller
wrapper that keeps ``/mpc`` records for the summary."""

from __future__ import annotations

import math
import sys
import time
import warnings
from typing import Any

import numpy as np

from crm_cosim.cosim.protocols import Observer, RunContext, RunInfo
from crm_cosim.recording import MCAPRecorder
from crm_cosim.runner.data import TIME_EPS, ModelColumns, RunData
from crm_cosim.runner.fitting import crm_states


# ------------------------------------------------------------------------- observers
class SampleStore(Observer):
    """Keeps every step of every plant in growing numpy buffers (the fit reads these)."""

    def __init__(self) -> None:
        self.names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {}
        self._t: dict[str, np.ndarray] = {}
        self._u: dict[str, np.ndarray] = {}
        self._y: dict[str, np.ndarray] = {}
        self.count: dict[str, int] = {}
        self.phases: list[tuple[str, float, float | None]] = []

    def on_start(self, info: RunInfo) -> None:
        for plant in info.plants:
            self.names[plant.name] = (plant.inputs, plant.outputs)
            self._t[plant.name] = np.empty(4096)
            self._u[plant.name] = np.empty((4096, len(plant.inputs)))
            self._y[plant.name] = np.empty((4096, len(plant.outputs)))
            self.count[plant.name] = 0

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self.phases.append((name, t, None))

    def on_phase_end(self, name: str, t: float) -> None:
        if self.phases and self.phases[-1][0] == name:
            self.phases[-1] = (name, self.phases[-1][1], t)

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        k = self.count[plant]
        buffer = self._t[plant]
        if k == buffer.size:
            self._t[plant] = np.resize(buffer, 2 * k)
            self._u[plant] = np.resize(self._u[plant], (2 * k, self._u[plant].shape[1]))
            self._y[plant] = np.resize(self._y[plant], (2 * k, self._y[plant].shape[1]))
        self._t[plant][k] = t
        self._u[plant][k] = inputs
        self._y[plant][k] = outputs
        self.count[plant] = k + 1

    def data(self, mpc: dict[str, dict[str, np.ndarray]] | None = None,
             images: dict[str, list[tuple[float, bytes, str]]] | None = None) -> RunData:
        """Everything stored so far as a `RunData` (views, not copies)."""
        return RunData({p: self.arrays(p) for p in self.names}, dict(self.names),
                       list(self.phases), dict(mpc or {}), dict(images or {}))

    def arrays(self, plant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``t`` (T,), inputs applied over the step ending at t (T, m), outputs (T, n)."""
        k = self.count[plant]
        return self._t[plant][:k], self._u[plant][:k], self._y[plant][:k]


class ClusterStateWriter(Observer):
    """Writes ``/crm/state`` for each new sample of the model's plant, in batches."""

    batch = 2000

    def __init__(self, recorder: MCAPRecorder, store: SampleStore) -> None:
        self.recorder, self.store = recorder, store
        self.model: Any = None
        self.columns: ModelColumns | None = None
        self.written = 0
        self.phase: str | None = None

    def attach(self, model: Any, columns: ModelColumns, start_index: int,
               phases: list[tuple[str, float, float | None]]) -> None:
        """Start writing for ``model``; samples before ``start_index`` are written now,
        each tagged with its phase."""
        self.model, self.columns = model, columns
        t, _, Y = self.store.arrays(columns.plant)
        t, Y = t[:start_index], Y[:start_index]
        # a step ending at a phase's end belongs to that phase; the initial state to the first
        ends = np.array([math.inf if end is None else end for _, _, end in phases])
        owner = np.minimum(np.searchsorted(ends + TIME_EPS, t, side="left"), len(phases) - 1)
        for index, (name, _, _) in enumerate(phases):
            mask = owner == index
            self._write(t[mask], Y[mask], name)
        self.written = start_index

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self.phase = name

    def _write(self, t: np.ndarray, Y: np.ndarray, phase: str | None) -> None:
        if len(t) == 0:
            return
        X = Y[:, self.columns.features]
        finite = np.all(np.isfinite(X), axis=1)
        if not finite.all():
            t, X = t[finite], X[finite]
            if len(t) == 0:
                return
        labels, W, distance = crm_states(self.model, X)
        self.recorder.write_crm_states(t, labels, W, distance, self.columns.feature_names,
                                       phase)

    def flush(self) -> None:
        """Write every sample not yet written."""
        if self.model is None:
            return
        t, _, Y = self.store.arrays(self.columns.plant)
        if len(t) > self.written:
            self._write(t[self.written:], Y[self.written:], self.phase)
            self.written = len(t)

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        if self.model is not None and plant == self.columns.plant \
                and self.store.count[plant] - self.written >= self.batch:
            self.flush()

    def on_phase_end(self, name: str, t: float) -> None:
        self.flush()

    def on_end(self, t: float, error: BaseException | None) -> None:
        self.flush()


def clock(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` from an hour on) of a duration in seconds."""
    whole = int(round(max(seconds, 0.0)))
    hours, rest = divmod(whole, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class ProgressBars(Observer):
    """One progress bar per phase on stderr: simulated time, percentage, rate, the wall
    time elapsed and the time left at the phase's rate so far."""

    def __init__(self, stream: Any = None, width: int = 30) -> None:
        self.stream = stream or sys.stderr
        self.width = width
        self._name = ""
        self._t0 = 0.0
        self._duration = 1.0
        self._wall = 0.0
        self._next = 0.0
        self._plant: str | None = None

    def on_start(self, info: RunInfo) -> None:
        self._plant = info.plants[0].name if info.plants else None

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self._name, self._t0, self._duration = name, t, max(duration, 1e-12)
        self._wall = time.perf_counter()
        self._next = 0.0
        self._draw(t)

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        if self._name and plant == self._plant:
            now = time.perf_counter()
            if now >= self._next:
                self._next = now + 0.1
                self._draw(t)

    def _draw(self, t: float, final: bool = False) -> None:
        done = min(max((t - self._t0) / self._duration, 0.0), 1.0)
        filled = int(round(done * self.width))
        elapsed = time.perf_counter() - self._wall
        rate = (t - self._t0) / elapsed if elapsed > 0 else 0.0
        bar = "█" * filled + "░" * (self.width - filled)
        # the remaining time at the phase's mean rate so far (unknown before any progress)
        left = "done" if final else (
            f"{clock(elapsed * (1.0 - done) / done)} left" if done > 0 else "--:-- left")
        self.stream.write(f"\r{self._name:>12} {bar} {t - self._t0:7.2f}/{self._duration:g} s "
                          f"{100 * done:3.0f}% {rate:6.2f} sim-s/s {clock(elapsed)} {left}   ")
        if final:
            self.stream.write("\n")
        self.stream.flush()

    def on_phase_end(self, name: str, t: float) -> None:
        self._draw(t, final=True)
        self._name = ""

    def message(self, text: str) -> None:
        """A line between phases (e.g. while a model is fitted)."""
        self.stream.write(f"{text}\n")
        self.stream.flush()


class WarningsToLog:
    """While a run records, Python warnings (numpy overflow, ...) become ``/events``
    warnings at the current simulation time instead of lines on stderr; without a log they
    are shown as usual."""

    def __init__(self) -> None:
        self.recorder: MCAPRecorder | None = None
        self.clock: Any = None
        self._show = warnings.showwarning

    def show(self, message: Any, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        recorder = self.recorder
        if recorder is None or recorder.closed:
            self._show(message, category, filename, lineno, file, line)
            return
        t = float(getattr(self.clock, "time", 0.0) or 0.0)
        recorder.log_event(t, "warning", f"{category.__name__}: {message}", source="python",
                           kind="python_warning", file=filename, line=lineno)


class RecordingController:
    """Wraps an MPC controller to keep its ``/mpc`` records for the summary."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.inputs, self.outputs, self.period = inner.inputs, inner.outputs, inner.period
        self.records: list[dict[str, Any]] = []

    def start(self, t: float, context: RunContext) -> None:
        """Start the inner controller with a context that also keeps its records."""
        keep = self.records
        topic = getattr(self.inner, "topic", "/mpc")

        class _Tee:
            def emit_event(self, level: str, message: str, **details: Any) -> None:
                context.emit_event(level, message, **details)

            def emit_record(self, record_topic: str, data: dict[str, Any]) -> None:
                if record_topic == topic:
                    keep.append(data)  # converted once, for the summary, at the end
                context.emit_record(record_topic, data)

        self.inner.start(t, _Tee())

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        return self.inner(t, y)


def jsonish(data: dict[str, Any]) -> dict[str, Any]:
    from crm_cosim.recording.schemas import to_jsonable

    return to_jsonable(data)

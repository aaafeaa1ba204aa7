"""The small protocols through which the orchestrator meets controllers and observers.

A *controller* is a function of time and measured outputs returning inputs (excitation
signals, the MPC).  An *observer* receives everything that happens in a run (the MCAP
recorder, progress bars, metrics).  Controllers never call observers directly: they
publish through the `RunContext` the orchestrator hands them, and the orchestrator
forwards to every observer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol, runtime_checkable

import numpy as np

Level = Literal["debug", "info", "warning", "error", "fatal"]


@dataclass(frozen=True)
class Event:
    """Something that happened at simulation time ``t`` (phase start/end, warning, error).

    ``source`` says where (a plant name, ``"controller"``, ``"orchestrator"``);
    ``details`` carries structured data (e.g. ``{"variable": "x", "value": "nan"}``).
    """

    t: float
    level: Level
    message: str
    source: str = "orchestrator"
    phase: str | None = None
    details: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class SignalField:
    """One variable of a plant's ``inputs`` or ``outputs`` as a log records it: its name,
    what its values are (``"float"``, ``"integer"``, ``"boolean"``; for a variable of
    ``text_inputs``/``text_outputs``, ``"string"`` or ``"binary"``) and its shape (``()``
    for a scalar; an array's values are consecutive in the plant's array, row-major)."""

    name: str
    number: str = "float"
    shape: tuple[int, ...] = ()

    @property
    def size(self) -> int:
        """The number of values."""
        return math.prod(self.shape) if self.shape else 1


@dataclass(frozen=True)
class PlantInfo:
    """Static description of one plant, given to observers at start.  ``input_fields``
    and ``output_fields`` describe the variables behind ``inputs``/``outputs`` (types and
    shapes); empty means one float scalar per name.  ``text_input_fields`` and
    ``text_output_fields`` name its String and Binary variables, whose values observers
    get through `Observer.on_text`."""

    name: str
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    description: str = ""
    input_fields: tuple[SignalField, ...] = ()
    output_fields: tuple[SignalField, ...] = ()
    #: the String and Binary variables (``text_inputs``/``text_outputs`` of the plant)
    text_input_fields: tuple[SignalField, ...] = ()
    text_output_fields: tuple[SignalField, ...] = ()

    def fields(self, which: str) -> tuple[SignalField, ...]:
        """The fields of ``"inputs"`` or ``"outputs"`` (one float scalar per name when
        none were given)."""
        given = self.input_fields if which == "inputs" else self.output_fields
        return given or tuple(SignalField(name) for name in getattr(self, which))


@dataclass(frozen=True)
class RunInfo:
    """Static description of a run, given to observers at start."""

    step_size: float
    plants: tuple[PlantInfo, ...]
    t_start: float = 0.0


class RunContext(Protocol):
    """Handed to a controller when a phase starts: its way to publish to observers."""

    def emit_event(self, level: Level, message: str, **details: Any) -> None:
        """Report an event (e.g. a solver fallback) at the current simulation time."""
        ...

    def emit_record(self, topic: str, data: dict[str, Any]) -> None:
        """Publish a structured record (e.g. one MPC solve on ``"/mpc"``) at the current time."""
        ...


@runtime_checkable
class Controller(Protocol):
    """Maps time and the measured outputs to the inputs it drives.

    ``outputs`` names the measured plant outputs (``"plant.var"`` or plain ``"var"`` when
    unambiguous) it reads, in the order of the ``y`` array; ``inputs`` names the plant
    inputs it writes, in the order of the returned array.  ``period`` is the sampling
    period (a multiple of the communication step; ``None`` = every step); between samples
    the orchestrator holds the last input.
    """

    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    period: float | None

    def start(self, t: float, context: RunContext) -> None:
        """Called when a phase using this controller starts at time ``t``."""
        ...

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """Inputs to apply from ``t`` until the next sample, given outputs ``y`` at ``t``."""
        ...


class Observer:
    """Base observer: every hook is a no-op, override what you need.

    Arrays passed to `on_step` are owned by the orchestrator and reused between
    steps: copy what you keep.
    """

    def on_start(self, info: RunInfo) -> None:
        """The run starts (plants instantiated and initialised)."""

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        """A named phase starts at ``t``."""

    def on_step(
        self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray
    ) -> None:
        """After each communication step of ``plant``: inputs applied over the step that
        ended at ``t`` and the outputs at ``t``."""

    def on_text(self, t: float, plant: str, inputs: list[Any], outputs: list[Any]) -> None:
        """Before `on_step` of a plant with String or Binary variables: their values
        (``str``/``bytes``, in the order of its ``text_input_fields`` and
        ``text_output_fields``); the lists are the plant's own, copy what you keep."""

    def on_record(self, t: float, topic: str, data: dict[str, Any]) -> None:
        """A structured record published by a controller (e.g. an MPC solve)."""

    def on_event(self, event: Event) -> None:
        """An event (phase boundaries, warnings, fallbacks, errors)."""

    def on_phase_end(self, name: str, t: float) -> None:
        """A named phase ended at ``t`` (also called when it ended in an error)."""

    def on_end(self, t: float, error: BaseException | None) -> None:
        """The run ended at ``t``; ``error`` is what stopped it, if anything.  Always called."""

"""The lockstep orchestrator: plants stepped on one fixed communication grid.

Per communication step ``t -> t + h``:

1. if the controller samples at ``t`` (every ``period / h`` steps), it gets the measured
   outputs at ``t`` and returns inputs, held until its next sample (sample and hold);
2. connections copy outputs at ``t`` to the connected inputs (``"plantA.y" -> "plantB.u"``);
3. every plant does one step with its inputs held; outputs are checked for NaN/Inf;
4. observers get ``on_step`` per plant, then the stop flag is checked.

Named phases ([`Orchestrator.run_phase`][crm_cosim.cosim.orchestrator.Orchestrator.run_phase]) run
one after another on the same plant state.  A plant that ends the simulation itself (an FMU that
asks to terminate: it raises `PlantTerminated`) ends the run there, as a normal end: the
phase ends at that time, `Orchestrator.termination` says who and why (an ``info``
event too), and later phases are not run
([`Orchestrator.skip_phase`][crm_cosim.cosim.orchestrator.Orchestrator.skip_phase]).  Whatever
happens, [`Orchestrator.close`][crm_cosim.cosim.orchestrator.Orchestrator.close] (also the context
manager's exit) calls ``on_end`` on every observer exactly once; a failed run closes itself.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from crm_cosim.cosim.naming import connection_problem, resolve_variable
from crm_cosim.cosim.plant import Plant, PlantTerminated
from crm_cosim.cosim.protocols import Controller, Event, Level, Observer, RunInfo
from crm_cosim.errors import (
    ControllerError,
    CrmCosimError,
    PlantError,
    RunInterrupted,
    UsageError,
    error_line,
)
from crm_cosim.timegrid import steps_in


def _steps_in(duration: float, step: float, what: str) -> int:
    """``duration / step`` as an integer, or a one-line error when it is not one."""
    n = steps_in(duration, step)
    if n is None:
        raise UsageError(f"{what} ({duration:g}) is not a positive multiple of the "
                         f"communication step ({step:g})")
    return n


@dataclass(frozen=True)
class PhaseResult:
    """What a phase did: its name, start and end time, number of steps; ``ended_by`` is
    the line of the plant that ended the run in or before this phase (else ``None``)."""

    name: str
    t_start: float
    t_end: float
    steps: int
    ended_by: str | None = None


class _Context:
    """The `RunContext` handed to controllers."""

    def __init__(self, orchestrator: Orchestrator) -> None:
        self._orchestrator = orchestrator

    def emit_event(self, level: Level, message: str, **details: Any) -> None:
        """Report an event at the current simulation time."""
        o = self._orchestrator
        o._broadcast_event(Event(o.time, level, message, "controller", o.phase, details))

    def emit_record(self, topic: str, data: dict[str, Any]) -> None:
        """Publish a record at the current simulation time."""
        o = self._orchestrator
        for observer in o.observers:
            observer.on_record(o.time, topic, data)


class Orchestrator:
    """Steps several plants in lockstep with a fixed communication step.

    Outputs are copied to the inputs they are connected to at the start of every step (a
    one-step delay in feedback loops, as usual in Jacobi-type co-simulation).

    Args:
        plants: the plants (``Plant`` objects, names unique), stepped in this order; one plant
            alone is accepted too.
        step_size: the communication step in seconds (> 0; a multiple of every plant's
            required step).
        connections: ``"plant.output"`` to ``"plant.input"``: a mapping source→destination or a
            sequence of pairs; an input is driven by one output at most.
        observers: objects that receive every hook of ``Observer`` (start, step, phase, end).
        t_start: the time of the first step.
    """

    def __init__(self, plants: Sequence[Plant] | Plant, step_size: float,
                 connections: Mapping[str, str] | Iterable[tuple[str, str]] = (),
                 observers: Sequence[Observer] = (), t_start: float = 0.0) -> None:
        if isinstance(plants, Plant):
            plants = [plants]
        self.plants: tuple[Plant, ...] = tuple(plants)
        if not self.plants:
            raise UsageError("the orchestrator needs at least one plant")
        names = [p.name for p in self.plants]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise UsageError(f"plant names must be unique; repeated: {', '.join(duplicates)}")
        if not (step_size > 0 and math.isfinite(step_size)):
            raise UsageError(f"the communication step must be > 0, got {step_size}")
        self.step_size = float(step_size)
        for plant in self.plants:
            if plant.required_step:
                try:
                    _steps_in(self.step_size, plant.required_step, "x")
                except UsageError:
                    raise UsageError(
                        f"mismatched step sizes: plant {plant.name!r} needs a communication "
                        f"step that is a multiple of {plant.required_step:g}, the "
                        f"orchestrator's is {self.step_size:g}") from None
        self._by_name = {p.name: p for p in self.plants}
        pairs = list(connections.items()) if isinstance(connections, Mapping) \
            else list(connections)
        self._connections: list[tuple[np.ndarray, int, np.ndarray, int]] = []
        self.connections: tuple[tuple[str, str], ...] = tuple(pairs)
        driven: set[tuple[str, int]] = set()
        for source, destination in pairs:
            src_plant, src_values, src_index, src_kind = self._connection_end(source, "output")
            dst_plant, dst_values, dst_index, dst_kind = self._connection_end(destination,
                                                                              "input")
            problem = connection_problem(source, src_kind, destination, dst_kind)
            if problem:
                raise UsageError(problem)
            key = (dst_plant.name, dst_index if dst_kind == "number" else f"text{dst_index}")
            if key in driven:
                raise UsageError(f"input {destination!r} is connected twice")
            driven.add(key)
            self._connections.append((src_values, src_index, dst_values, dst_index))
        self._driven = driven
        self.observers: tuple[Observer, ...] = tuple(observers)
        self.time = float(t_start)
        self.t_start = float(t_start)
        self.phase: str | None = None
        self._step_index = 0  # steps since t_start: times are t_start + k*h, no drift
        self._started = False
        self._closed = False
        self._stop_requested = False
        self._termination_reported = False
        #: the signal of the plant that ended the run (``None`` while it goes on)
        self.termination: PlantTerminated | None = None

    # ---- names ---------------------------------------------------------------------

    def _connection_end(self, name: str, what: str) -> tuple[Plant, Any, int, str]:
        """A connection's source (``what = "output"``) or destination: its plant, the
        values it is in (the plant's float array, or its list of String/Binary values),
        its index there, and ``"number"``, ``"string"`` or ``"binary"``."""
        try:
            plant, index = self._resolve(name, what)
            return plant, plant.outputs if what == "output" else plant.inputs, index, "number"
        except UsageError as error:
            texts = {p.name: (tuple(f.name for f in p.text_input_fields),
                              tuple(f.name for f in p.text_output_fields))
                     for p in self.plants}
            try:
                owner, index = resolve_variable(name, texts, 0 if what == "input" else 1)
            except ValueError:
                raise error from None
            plant = self._by_name[owner]
            fields = plant.text_output_fields if what == "output" else plant.text_input_fields
            values = plant.text_outputs if what == "output" else plant.text_inputs
            return plant, values, index, fields[index].number

    def _resolve(self, name: str, what: str) -> tuple[Plant, int]:
        """``"plant.var"`` or a plain ``"var"`` that exactly one plant has → (plant, index)."""
        names = {p.name: (p.input_names, p.output_names) for p in self.plants}
        try:
            plant, index = resolve_variable(name, names, 0 if what == "input" else 1)
        except ValueError as error:
            raise UsageError(str(error)) from None
        return self._by_name[plant], index

    # ---- life cycle ----------------------------------------------------------------

    def __enter__(self) -> Orchestrator:
        return self

    def __exit__(self, exc_type: Any, exc: BaseException | None, tb: Any) -> None:
        self.close(exc)

    def request_stop(self) -> None:
        """Ask the run to stop at the next step (safe from signal handlers and threads):
        the phase then ends with [`RunInterrupted`][crm_cosim.errors.RunInterrupted]."""
        self._stop_requested = True

    def start(self) -> None:
        """Initialise the plants at ``t_start`` and call ``on_start``; done by the first
        [`run_phase`][crm_cosim.cosim.orchestrator.Orchestrator.run_phase] if not called before."""
        if self._closed:
            raise UsageError("the orchestrator is closed")
        if self._started:
            return
        self._started = True
        for plant in self.plants:
            try:
                plant.initialize(self.t_start)
                self._check_finite(plant)
            except PlantTerminated as stop:  # ended at once: later phases are not run
                self._plant_ended(stop, self.t_start)
            except CrmCosimError as error:
                self._broadcast_event(Event(self.time, "error", error.one_line(), plant.name))
                self.close(error)
                raise
        info = RunInfo(self.step_size, tuple(p.info() for p in self.plants), self.t_start)
        try:
            for observer in self.observers:
                observer.on_start(info)
        except BaseException as error:
            self.close(error)
            raise
        for plant in self.plants:
            for notice in plant.notices:
                self._broadcast_event(Event(self.time, "warning", notice, plant.name))
        self._report_termination(None)

    def report_state(self, observers: Sequence[Observer] | None = None) -> None:
        """Hand every plant's current values to ``observers`` (default: the run's) as a
        sample at the current time (``on_text`` for plants with String or Binary
        variables, then ``on_step``): e.g. the initial state after `start`."""
        for observer in self.observers if observers is None else observers:
            for plant in self.plants:
                if plant.text_input_fields or plant.text_output_fields:
                    observer.on_text(self.time, plant.name, plant.text_inputs,
                                     plant.text_outputs)
            for plant in self.plants:
                observer.on_step(self.time, plant.name, plant.inputs, plant.outputs)

    def close(self, error: BaseException | None = None) -> None:
        """End the run: ``on_end(t, error)`` on every observer (once), then terminate the
        plants.  Safe to call repeatedly."""
        if self._closed:
            return
        self._closed = True
        first_failure: BaseException | None = None
        for observer in self.observers:
            try:
                observer.on_end(self.time, error)
            except Exception as failure:  # every observer gets on_end regardless
                first_failure = first_failure or failure
        for plant in self.plants:
            try:
                plant.terminate()
            except Exception as failure:
                first_failure = first_failure or failure
        if first_failure is not None and error is None:
            raise first_failure

    # ---- events --------------------------------------------------------------------

    def _plant_ended(self, stop: PlantTerminated, t_end: float) -> bool:
        """Keep the first plant's end of the run; whether it reached ``t_end`` (the end of
        the step: the step then completes and is recorded)."""
        if self.termination is None:
            self.termination = stop
        return stop.t >= t_end - 1e-9 * max(1.0, abs(t_end))

    def _report_termination(self, phase: str | None) -> None:
        """The ``info`` event of the plant that ended the run (once)."""
        stop = self.termination
        if stop is None or self._termination_reported:
            return
        self._termination_reported = True
        self._broadcast_event(Event(self.time, "info", str(stop), stop.plant, phase,
                                    {"kind": "plant_terminated", "plant": stop.plant,
                                     "t": stop.t, "reason": stop.reason}))

    def skip_phase(self, name: str) -> PhaseResult:
        """Report phase ``name`` as not run because a plant ended the run (an ``info``
        event); what [`run_phase`][crm_cosim.cosim.orchestrator.Orchestrator.run_phase] does
        then."""
        if self.termination is None:
            raise UsageError(f"phase {name!r} can only be skipped after a plant ended the run")
        line = str(self.termination)
        self._broadcast_event(Event(self.time, "info", f"phase {name!r} not run: {line}",
                                    phase=name, details={"kind": "phase_not_run"}))
        return PhaseResult(name, self.time, self.time, 0, line)

    def _broadcast_event(self, event: Event) -> None:
        for observer in self.observers:
            observer.on_event(event)

    def _check_finite(self, plant: Plant) -> None:
        """Raise the plant's error when an output is NaN/Inf (at the orchestrator's time)."""
        if not math.isfinite(sum(plant.outputs.tolist())):
            failure = self._nonfinite_output(plant)
            if failure is not None:
                raise failure.error

    def _nonfinite_output(self, plant: Plant) -> _StepError | None:
        """The error naming the first NaN/Inf output of ``plant``, or ``None`` when the
        outputs are finite (their sum only overflowed)."""
        for name, value in zip(plant.output_names, plant.outputs.tolist(), strict=True):
            if not math.isfinite(value):
                return _StepError(PlantError(
                    f"plant {plant.name!r}: output {name!r} is {value} at t={self.time:.6g}"),
                    plant.name, {"plant": plant.name, "variable": name, "value": str(value)})
        return None

    # ---- running -------------------------------------------------------------------

    def _bind_controller(self, controller: Controller | None) -> tuple[Any, ...]:
        if controller is None:
            return (None, 0, (), (), np.empty(0))
        period = controller.period
        every = 1 if period is None else _steps_in(period, self.step_size,
                                                    "the controller period")
        reads = [self._resolve(n, "output") for n in controller.outputs]
        writes = [self._resolve(n, "input") for n in controller.inputs]
        for name, (plant, index) in zip(controller.inputs, writes, strict=True):
            if (plant.name, index) in self._driven:
                raise UsageError(f"controller input {name!r} is also driven by a connection")
        read_slots = tuple((p.outputs, i) for p, i in reads)
        write_slots = tuple((p.inputs, i) for p, i in writes)
        return (controller, every, read_slots, write_slots, np.zeros(len(reads)))

    def run_phase(self, name: str, duration: float,
                  controller: Controller | None = None) -> PhaseResult:
        """Run the phase ``name`` for ``duration`` (a multiple of the step) under
        ``controller`` (``None``: inputs keep their values), continuing from the current
        plant state.  Errors end the run (see the module docstring)."""
        if self._closed:
            raise UsageError("the orchestrator is closed; create a new one for a new run")
        n_steps = _steps_in(duration, self.step_size, f"the duration of phase {name!r}")
        bound = self._bind_controller(controller)
        self.start()
        if self.termination is not None:
            return self.skip_phase(name)
        t0 = self.time
        k0 = self._step_index
        self.phase = name
        try:
            for observer in self.observers:
                observer.on_phase_start(name, t0, duration)
            self._broadcast_event(Event(t0, "info", f"phase {name!r} starts", phase=name,
                                        details={"duration": duration}))
            if controller is not None:
                try:
                    controller.start(t0, _Context(self))
                except Exception as error:
                    failure = error if isinstance(error, CrmCosimError) else ControllerError(
                        f"controller failed to start phase {name!r} at t={t0:.6g}: "
                        f"{error_line(error)}")
                    raise _StepError(failure, "controller", {"call": "start"}) from error
            self._loop(n_steps, bound)
            self._report_termination(name)
        except BaseException as raw:
            error = self._fail(name, raw)
            if error is raw:
                raise
            raise error from None
        try:
            for observer in self.observers:
                observer.on_phase_end(name, self.time)
            self._broadcast_event(Event(self.time, "info", f"phase {name!r} ends", phase=name))
        except BaseException as error:
            self.close(error)
            raise
        self.phase = None
        ended_by = None if self.termination is None else str(self.termination)
        return PhaseResult(name, t0, self.time, self._step_index - k0, ended_by)

    def _fail(self, phase: str, error: BaseException) -> BaseException:
        """Report a failed phase to the observers, close the run, return the error the
        caller should see."""
        source, details = "orchestrator", {}
        if isinstance(error, _StepError):
            source, details = error.source, error.details
            error = error.error
        if isinstance(error, KeyboardInterrupt):
            error = RunInterrupted(f"run interrupted at t={self.time:.6g} in phase {phase!r}")
        level: Level = "warning" if isinstance(error, RunInterrupted) else "error"
        message = error_line(error)
        try:
            self._broadcast_event(Event(self.time, level, message, source, phase, details))
            for observer in self.observers:
                observer.on_phase_end(phase, self.time)
        finally:
            self.close(error)
        return error

    def _loop(self, n_steps: int, bound: tuple[Any, ...]) -> None:
        controller, every, read_slots, write_slots, y = bound
        plants = self.plants
        observers = self.observers
        connections = self._connections
        text_plants = tuple(p for p in plants if p.text_input_fields or p.text_output_fields)
        h = self.step_size
        t_start = self.t_start
        k = self._step_index
        isfinite = math.isfinite
        ended = False  # a plant ended the run at the end of this step
        for step in range(n_steps):
            t = t_start + k * h
            if controller is not None and step % every == 0:
                for j, (buffer, index) in enumerate(read_slots):
                    y[j] = buffer[index]
                try:
                    u = controller(t, y)
                except CrmCosimError as error:
                    raise _StepError(error, "controller", {"call": "controller"}) from error
                except Exception as error:
                    raise _StepError(ControllerError(
                        f"controller raised at t={t:.6g}: {error_line(error)}"), "controller",
                        {"call": "controller"}) from error
                if len(u) != len(write_slots):
                    raise _StepError(ControllerError(
                        f"controller returned {len(u)} inputs at t={t:.6g}, expected "
                        f"{len(write_slots)}"), "controller", {})
                for j, (buffer, index) in enumerate(write_slots):
                    value = u[j]
                    if not isfinite(value):
                        raise _StepError(ControllerError(
                            f"controller returned {value} for input "
                            f"{controller.inputs[j]!r} at t={t:.6g}"), "controller",
                            {"variable": controller.inputs[j], "value": str(value)})
                    buffer[index] = value
            for source, i, destination, j in connections:
                destination[j] = source[i]
            k += 1
            self._step_index = k
            for plant in plants:
                try:
                    plant.step(t, h)
                except PlantTerminated as stop:
                    ended = True
                    if not self._plant_ended(stop, t + h):  # short of the step's end:
                        self.time = t                       # the run ends at its start
                        self._step_index = k - 1
                        return
                except CrmCosimError as error:
                    self.time = t
                    details = {"plant": plant.name, "variable": None,
                               "call": getattr(error, "call", "step")}
                    raise _StepError(error, plant.name, details) from None
                # one sum is finite iff all terms are (or it overflowed: checked inside)
                if not isfinite(sum(plant.outputs.tolist())):
                    self.time = t + h
                    failure = self._nonfinite_output(plant)
                    if failure is not None:
                        raise failure
            self.time = t_next = t_start + k * h
            for observer in observers:
                for plant in text_plants:
                    observer.on_text(t_next, plant.name, plant.text_inputs, plant.text_outputs)
                for plant in plants:
                    observer.on_step(t_next, plant.name, plant.inputs, plant.outputs)
            if ended:
                return
            if self._stop_requested:
                raise RunInterrupted(f"run stopped on request at t={t_next:.6g} in phase "
                                     f"{self.phase!r}")


class _StepError(Exception):
    """Internal: wraps the error of a step with where it happened."""

    def __init__(self, error: BaseException, source: str, details: dict[str, Any]) -> None:
        super().__init__(str(error))
        self.error = error
        self.source = source
        self.details = details

"""FMUs as plants, through FMPy: [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] and
the plants it makes.

[`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] reads and checks an FMU (FMI 2.0 or
3.0) for a plant (`CheckedFMU`) and, from its
[`FMUSettings`][crm_cosim.cosim.settings.FMUSettings], makes one of three plants, each a
`Plant` the orchestrator steps alike:

* `CoSimulationPlant` (``kind = "cs"``): the FMU steps itself;
* `ModelExchangePlant` (``kind = "me"``): the plant integrates the FMU between communication points
  with the inputs held, by an [`Integrator`][crm_cosim.cosim.integrators.Integrator] (CVODE, RK4 or
  your own), and handles its time, state and step events;
* [`IsolatedPlant`][crm_cosim.cosim.isolated_plant.IsolatedPlant] (``isolation = "process"``):
  either of the two, in a worker process of its own.

The first two load the FMU into this process ([`FMUPlant`][crm_cosim.cosim.fmu_plant.FMUPlant] is
their common part) and speak to it through a binding of its FMI version
(`crm_cosim.cosim.fmi_binding`). Their ``inputs``/``outputs`` arrays are views on the ctypes buffers
the FMI calls read and write, so stepping allocates nothing.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.cosim import fmi
from crm_cosim.cosim.checked_fmu import CheckedFMU, kind_refused_line
from crm_cosim.cosim.extraction import extraction_folder, release
from crm_cosim.cosim.fmi_values import TextLayout
from crm_cosim.cosim.integrators import ContinuousStates, Integrator
from crm_cosim.cosim.isolated_plant import IsolatedPlant
from crm_cosim.cosim.plant import FMU_TERMINATION, Plant, PlantTerminated
from crm_cosim.cosim.pythonfmu import forget_python_imports
from crm_cosim.cosim.settings import FMUSettings, settings_from
from crm_cosim.errors import FMUError, PlantError


def open_fmu_plant(path: str | Path, name: str | None = None, *,
                   inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None,
                   parameters: Mapping[str, Any] | None = None,
                   settings: FMUSettings | None = None,
                   **options: Any) -> CoSimulationPlant | ModelExchangePlant | IsolatedPlant:
    """The FMU at ``path`` (an ``.fmu`` file or an extracted folder) as a plant.

    ``name`` defaults to the model name.  ``inputs``/``outputs`` name the variables the
    orchestrator drives and reads (default: every scalar Real/Float64 input and output;
    outputs may also name locals and parameters); ``parameters`` sets parameters and start
    values by name before initialisation.  How it runs is ``settings`` (an
    [`FMUSettings`][crm_cosim.cosim.settings.FMUSettings], e.g. a scenario's plant table), with
    ``options``, its fields by name, over them: ``kind="me"``,
    ``integrator=RK4(step=1e-3)``, ``isolation="process"``, ``step_timeout=60.0``, ...

    Returns a `CoSimulationPlant` or a `ModelExchangePlant` in this
    process, or an [`IsolatedPlant`][crm_cosim.cosim.isolated_plant.IsolatedPlant] running either in
    a worker process.  A missing or unreadable FMU, a kind it does not offer, a missing
    binary, an unknown name and a refused setting raise
    [`FMUError`][crm_cosim.errors.FMUError]; failing FMI calls during a run raise
    [`PlantError`][crm_cosim.errors.PlantError], and so do the crash, exit or hang of an
    isolated FMU.
    """
    fmu, description = fmi.read_fmu(path)
    settings = settings_from(settings, options,
                             lambda kind: kind_refused_line(fmu, kind, fmi.kinds(description)))
    checked = CheckedFMU(fmu, description, settings, name, inputs=inputs, outputs=outputs,
                         parameters=parameters)
    if settings.isolation == "process":
        return IsolatedPlant(checked)
    if settings.kind == "me":
        return ModelExchangePlant(checked)
    return CoSimulationPlant(checked)


class FMUPlant(Plant):
    """An FMU loaded into this process (the part common to `CoSimulationPlant` and
    `ModelExchangePlant`; made by [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant]).

    [`initialize`][crm_cosim.cosim.fmu_plant.FMUPlant.initialize] extracts the FMU (into
    `extract_to`, default a fresh temporary folder), loads, instantiates and initialises it;
    [`terminate`][crm_cosim.cosim.fmu_plant.FMUPlant.terminate] frees it and deletes the extracted
    files.  FMU states (needs ``canGetAndSetFMUstate``):
    [`get_state`][crm_cosim.cosim.fmu_plant.FMUPlant.get_state],
    [`set_state`][crm_cosim.cosim.fmu_plant.FMUPlant.set_state],
    [`free_state`][crm_cosim.cosim.fmu_plant.FMUPlant.free_state], and as bytes
    (``canSerializeFMUstate``)
    [`serialize_state`][crm_cosim.cosim.fmu_plant.FMUPlant.serialize_state],
    [`deserialize_state`][crm_cosim.cosim.fmu_plant.FMUPlant.deserialize_state].

    Args:
        checked: the FMU with its model description, settings and variables already checked
            (what [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] makes first).
    """

    def __init__(self, checked: CheckedFMU) -> None:
        self.path = checked.path
        self.model_description = checked.model_description
        self.fmi_version = checked.fmi_version
        self.settings = checked.settings
        self.name = checked.name
        self.input_names = checked.input_names
        self.output_names = checked.output_names
        self.input_fields, self.output_fields = checked.input_fields, checked.output_fields
        self.notices = tuple(line for line in (checked.notice(),) if line)
        self.parameters = checked.parameters
        self.description = checked.description
        self.required_step = checked.required_step
        self._start_values = checked.start_values
        self.model_description_variables = checked.variables
        self.binding = checked.binding_class(self.path, self.model_description,
                                             self.settings.kind, self.name)
        cls = checked.binding_class
        self._input_layout = cls.layout(checked.inputs_with_shapes,
                                        split_discrete=self.settings.kind == "me")
        self._output_layout = cls.layout(checked.outputs_with_shapes)
        self.inputs = self._input_layout.values
        self.outputs = self._output_layout.values
        self.inputs[:] = checked.input_starts()
        self._text_input_layout = TextLayout(checked.text_inputs)
        self._text_output_layout = TextLayout(checked.text_outputs)
        self.text_input_fields = checked.text_input_fields
        self.text_output_fields = checked.text_output_fields
        self.text_inputs = self._text_input_layout.values
        self.text_inputs[:] = checked.text_input_starts()
        self.text_outputs = self._text_output_layout.values
        self._texts_written: list[Any] | None = None
        self._has_text_inputs = bool(self._text_input_layout.entries)
        self._n_in, self._n_out = len(self.inputs), len(self.outputs)
        self._unzip_dir: str | None = None
        #: where [`initialize`][crm_cosim.cosim.fmu_plant.FMUPlant.initialize] extracts the FMU
        #: (``None``: a fresh temporary folder)
        self.extract_to: str | None = None
        self._time = 0.0
        self._initialized = False

    @property
    def unzip_dir(self) -> str | None:
        """The folder the FMU runs from (``None`` before
        [`initialize`][crm_cosim.cosim.fmu_plant.FMUPlant.initialize] and after
        [`terminate`][crm_cosim.cosim.fmu_plant.FMUPlant.terminate])."""
        return self._unzip_dir

    @property
    def log_messages(self) -> tuple[str, ...]:
        """The FMU's recent log messages (the last 20)."""
        return tuple(self.binding.log.messages)

    # -- life cycle --------------------------------------------------------------------

    def initialize(self, t_start: float) -> None:
        """Extract, load and instantiate the FMU, apply the parameters, initialise at
        ``t_start`` and read the initial outputs."""
        from fmpy import extract

        if self._initialized:
            raise PlantError(f"plant {self.name!r} is already initialised")
        self._unzip_dir = (str(self.path) if self.path.is_dir()
                           else extract(str(self.path), unzipdir=self.extract_to
                                        or extraction_folder(self)))
        try:
            self._load(t_start)
        except (PlantError, FMUError):
            self.terminate()
            raise
        except OSError as error:
            self.terminate()
            raise FMUError(f"FMU {self.path.name}: cannot load its binary: {error}") from None
        self._initialized = True

    def _load(self, t_start: float) -> None:
        binding = self.binding
        binding.load(str(self._unzip_dir), t_start)
        binding.bind(self._input_layout, self._output_layout)
        structural = {key: value for key, value in self._start_values.items()
                      if self.model_description_variables[key].causality
                      == "structuralParameter"}
        if structural:  # FMI 3: set in configuration mode, before everything else
            binding.enter_configuration_mode(t_start)
            for key, (setter, reference, value) in structural.items():
                binding.set_start_value(key, setter, reference, value, t_start)
            binding.exit_configuration_mode(t_start)
        for key, (setter, reference, value) in self._start_values.items():
            if key not in structural:
                binding.set_start_value(key, setter, reference, value, t_start)
        if self._n_in:  # every input, discrete ones too: allowed before initialisation
            binding.write_all(self._input_layout, t_start)
        self._write_texts(t_start)
        binding.initialize(t_start)
        self._time = t_start
        self._start(t_start)
        self._read_outputs(t_start)

    def _start(self, t_start: float) -> None:
        """What the kind needs after initialisation (the Co-Simulation step, the
        integrator)."""
        raise NotImplementedError

    def _read_outputs(self, t: float) -> None:
        if self._n_out:
            self.binding.read_all(self._output_layout, t)
        self._read_texts(t)

    def _read_texts(self, t: float) -> None:
        """Fill `text_outputs` from the FMU (when it has String or Binary outputs)."""
        if self._text_output_layout.entries:
            self.binding.read_texts(self._text_output_layout, t)

    def _texts_changed(self) -> bool:
        """Whether `text_inputs` changed since they were last written."""
        return self._has_text_inputs and self.text_inputs != self._texts_written

    def _write_texts(self, t: float) -> None:
        """Set the String and Binary inputs (when they changed since the last time)."""
        if self._texts_changed():
            self.binding.write_texts(self._text_input_layout, t)
            self._texts_written = list(self.text_inputs)

    def _not_initialised(self) -> PlantError:
        return PlantError(f"plant {self.name!r} is not initialised (or already terminated)")

    def terminate(self) -> None:
        """Terminate and free the FMU instance and delete its extracted files."""
        self.__dict__.pop("step", None)  # a bound step must never outlive the instance
        self.binding.release()
        if self._unzip_dir and not self.path.is_dir():
            if self.binding.from_pythonfmu:
                forget_python_imports(self._unzip_dir)  # its files go now: see the function
            release(self._unzip_dir)
        self._unzip_dir = None
        self._initialized = False

    # -- FMU state (for look-ahead by controllers) --------------------------------------

    def get_state(self) -> Any:
        """Snapshot of the FMU state; free it with
        [`free_state`][crm_cosim.cosim.fmu_plant.FMUPlant.free_state]."""
        if self.binding.fmu is None:
            raise self._not_initialised()
        return self.binding.get_state(self._time)

    def set_state(self, state: Any, t: float) -> None:
        """Restore a snapshot taken at time ``t`` and read the outputs there."""
        if self.binding.fmu is None:
            raise self._not_initialised()
        self.binding.set_state(state, t)
        self._time = t
        # the FMU's inputs are the snapshot's now: write the plant's again at the next step
        self._texts_written = None
        self._restored(t)
        self._read_outputs(t)

    def _restored(self, t: float) -> None:
        """What the kind must redo after an FMU state was restored at ``t``."""

    def free_state(self, state: Any) -> None:
        """Release a snapshot from [`get_state`][crm_cosim.cosim.fmu_plant.FMUPlant.get_state]."""
        self.binding.free_state(state, self._time)

    def serialize_state(self, state: Any) -> bytes:
        """A snapshot from [`get_state`][crm_cosim.cosim.fmu_plant.FMUPlant.get_state] as bytes: it
        can be kept, sent elsewhere and restored with
        [`deserialize_state`][crm_cosim.cosim.fmu_plant.FMUPlant.deserialize_state]."""
        return self.binding.serialize_state(state, self._time)

    def deserialize_state(self, data: bytes) -> Any:
        """A snapshot (as from [`get_state`][crm_cosim.cosim.fmu_plant.FMUPlant.get_state]) from the
        bytes of [`serialize_state`][crm_cosim.cosim.fmu_plant.FMUPlant.serialize_state]; restore it
        with [`set_state`][crm_cosim.cosim.fmu_plant.FMUPlant.set_state], free it with
        [`free_state`][crm_cosim.cosim.fmu_plant.FMUPlant.free_state]."""
        return self.binding.deserialize_state(data, self._time)


class CoSimulationPlant(FMUPlant):
    """A Co-Simulation FMU in this process: each step sets the inputs, does one FMI step
    and reads the outputs, through three pre-bound foreign calls (no allocation)."""

    def _start(self, t_start: float) -> None:
        # the binding's closure shadows the method below: the hot path
        step = self.binding.co_simulation_step(self._input_layout, self._output_layout)
        if self._text_input_layout.entries or self._text_output_layout.entries:
            step = self._with_texts(step)
        self.step = step

    def _with_texts(self, step: Any) -> Any:
        """``step`` with the String and Binary inputs set before it and outputs read
        after it (also when the FMU ended the run in it)."""
        write, read = self._write_texts, self._read_texts

        def step_with_texts(t: float, h: float) -> None:
            write(t)
            try:
                step(t, h)
            except PlantTerminated as stop:
                read(stop.t)
                raise
            read(t + h)
        return step_with_texts


    def step(self, t: float, h: float) -> None:
        """One communication step (this method only runs before
        [`initialize`][crm_cosim.cosim.fmu_plant.FMUPlant.initialize] or after
        [`terminate`][crm_cosim.cosim.fmu_plant.FMUPlant.terminate], and says so)."""
        raise self._not_initialised()


class ModelExchangePlant(FMUPlant):
    """A Model Exchange FMU in this process, integrated between communication points with
    the inputs held constant by its `integrator` (a copy of the settings'; see
    `crm_cosim.cosim.integrators`).

    Time events (``nextEventTime``) end an integration interval exactly; state events (an
    integrator's) and step events (``completedIntegratorStep``) are handled in event mode
    at the time reached; an FMU that asks to terminate (``terminateSimulation``) raises
    `PlantTerminated` with the outputs at that time.  The
    integrator is restarted after every event, when an input changed and when an FMU
    state is restored.
    """

    integrator: Integrator
    system: ContinuousStates

    def _start(self, t_start: float) -> None:
        binding = self.binding
        n_states, n_indicators = binding.state_counts(t_start)
        self.system = ContinuousStates(self.name, n_states, n_indicators,
                                       binding.continuous_calls(), binding.guard,
                                       binding.last_message)
        self.system.time = t_start
        self._next_event = math.inf
        self._event_iteration(t_start, initial=True)
        if self.system.nx:
            self.system.get_states()
        if self.system.nz:
            self.system.event_indicators()
        self._held = self.inputs.copy()
        self._held_discrete = self._input_layout.discrete_values()
        self.integrator = copy.deepcopy(self.settings.make_integrator())
        self.integrator.start(self.system, t_start)

    def step(self, t: float, h: float) -> None:
        """One communication step from ``t``: integrate to ``t + h`` with the current
        `inputs` held."""
        if self.binding.fmu is None:
            raise self._not_initialised()
        if self._n_in:
            layout = self._input_layout
            self.binding.write_all(layout, t, layout.continuous_blocks)
            texts = self._texts_changed()
            if texts or not np.array_equal(self.inputs, self._held):
                if texts or (layout.discrete_blocks and not np.array_equal(
                        layout.discrete_values(), self._held_discrete)):
                    # FMI sets discrete inputs in event mode only: their change is an event
                    self._held_discrete = layout.discrete_values()
                    self._event_iteration(t, inputs=layout.discrete_blocks, texts=texts)
                # a new input acts exactly from t on (CVODE, for one, integrates past the
                # output time internally)
                self._held[:] = self.inputs
                self.integrator.restart(t)
        self._integrate(t, t + h)
        self._time = t + h
        self._read_outputs(t + h)

    def _restored(self, t: float) -> None:
        self.system.time = t
        self.system.get_states()
        self.integrator.restart(t)
        self._held[:] = np.nan  # unlike any input: every input is written at the next step
        self._held_discrete = np.full_like(self._held_discrete, np.nan)

    def _event_iteration(self, t: float, initial: bool = False,
                         inputs: Sequence[Any] = (), texts: bool = False) -> None:
        """Event mode: set the ``inputs`` blocks (discrete inputs) and, with ``texts``,
        the String and Binary inputs, iterate the discrete states, then back to
        continuous-time mode."""
        binding = self.binding
        if not initial:
            binding.enter_event_mode(t)
        for block in inputs:
            binding.write(block, t)
        if texts:
            self._write_texts(t)
        while True:
            needs_update, terminate, values_changed, next_defined, next_time = \
                binding.update_discrete_states(t)
            if terminate:
                raise self._terminated(t)
            if not needs_update:
                break
        self._next_event = float(next_time) if next_defined else math.inf
        binding.enter_continuous_time_mode(t)
        if not initial and values_changed and self.system.nx:
            self.system.get_states()
        if not initial and self.system.nz:  # the sign reference for the next step
            self.system.event_indicators()

    def _terminated(self, t: float) -> PlantTerminated:
        """The FMU asked to terminate at ``t``: the signal, with the outputs there."""
        self._time = t
        self._read_outputs(t)
        return PlantTerminated(self.name, t, FMU_TERMINATION)

    def _integrate(self, t: float, t_end: float) -> None:
        binding, integrator = self.binding, self.integrator
        eps = 1e-12 * max(1.0, abs(t_end))
        while t < t_end - eps:
            t_next = min(t_end, self._next_event)
            time_event = self._next_event <= t_end + eps
            state_event, t_reached = integrator.advance(t, t_next)
            step_event, terminate = binding.completed_integrator_step(t_reached)
            if terminate:
                raise self._terminated(t_reached)
            at_time_event = time_event and t_reached >= self._next_event - eps
            if state_event or step_event or at_time_event:
                self._event_iteration(t_reached)
                integrator.restart(t_reached)
            t = t_reached

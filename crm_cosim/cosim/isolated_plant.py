"""An FMU plant in a worker process of its own:
[`IsolatedPlant`][crm_cosim.cosim.isolated_plant.IsolatedPlant].

Made by [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] for ``isolation = "process"``.
Its ``inputs`` and ``outputs`` are views on the block of memory it shares with its worker
(`crm_cosim.cosim.isolation`); the worker (`crm_cosim.cosim.worker`) makes the
in-process plant from the same FMU and settings and steps it.  A crash, an ``exit()`` or a
hang of the FMU is then a [`PlantError`][crm_cosim.errors.PlantError] here, not the end of this
process.
"""

from __future__ import annotations

from typing import Any

from crm_cosim.cosim.checked_fmu import CheckedFMU
from crm_cosim.cosim.extraction import extraction_folder, release
from crm_cosim.cosim.isolation import WorkerChannel
from crm_cosim.cosim.plant import Plant, PlantTerminated
from crm_cosim.errors import PlantError


class IsolatedPlant(Plant):
    """An FMU plant stepped in a worker process, value for value what it would be in this
    one (the worker runs the same [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] with
    ``isolation = "none"``).

    Everything the FMU's model description decides was checked here (``checked``), so an
    unknown name is an error before any worker exists.
    [`initialize`][crm_cosim.cosim.isolated_plant.IsolatedPlant.initialize] starts the worker (the
    FMU is extracted into a folder made here, which goes even when the worker crashes;
    `crm_cosim.cosim.extraction`); a step that takes longer than the settings' ``step_timeout``, or
    a start and initialisation longer than their ``init_timeout``, kills it.  FMU
    states are numbers the worker keeps
    ([`get_state`][crm_cosim.cosim.isolated_plant.IsolatedPlant.get_state], ...); their bytes
    ([`serialize_state`][crm_cosim.cosim.isolated_plant.IsolatedPlant.serialize_state]) restore in
    an in-process plant too.

    Args:
        checked: the FMU with its model description, settings and variables already checked
            (what [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] makes first).
    """

    def __init__(self, checked: CheckedFMU) -> None:
        self.path = checked.path
        self.fmi_version = checked.fmi_version
        self.settings = checked.settings
        self.name = checked.name
        self.input_names = checked.input_names
        self.output_names = checked.output_names
        self.input_fields, self.output_fields = checked.input_fields, checked.output_fields
        self.notices = tuple(line for line in (checked.notice(),) if line)
        self.parameters = checked.parameters
        # the worker's plant is asked for the same variables (an array by its own name)
        self._variables = ([v.name for v in checked.input_variables],
                           [v.name for v in checked.output_variables])
        self.description = checked.description + ", in a worker process"
        self.required_step = checked.required_step
        self._channel = WorkerChannel(self.name, self.path, len(self.input_names),
                                      len(self.output_names),
                                      self.settings.timeout_seconds,
                                      self.settings.init_timeout_seconds)
        self.inputs, self.outputs = self._channel.inputs, self._channel.outputs
        self.inputs[:] = checked.input_starts()
        self.text_input_fields = checked.text_input_fields
        self.text_output_fields = checked.text_output_fields
        self.text_inputs: list[Any] = checked.text_input_starts()
        self.text_outputs: list[Any] = [f.number == "string" and "" or b""
                                        for f in self.text_output_fields]
        self._texts_sent: list[Any] | None = None
        self._unzip_dir: str | None = None
        self._initialized = False

    @property
    def worker_pid(self) -> int | None:
        """The process id of the worker (``None`` before
        [`initialize`][crm_cosim.cosim.isolated_plant.IsolatedPlant.initialize]; the last one's
        after it ended)."""
        return self._channel.pid

    @property
    def unzip_dir(self) -> str | None:
        """The folder the worker extracts the FMU into (``None`` before
        [`initialize`][crm_cosim.cosim.isolated_plant.IsolatedPlant.initialize], after
        [`terminate`][crm_cosim.cosim.isolated_plant.IsolatedPlant.terminate], and for an FMU that
        is a folder already)."""
        return self._unzip_dir

    def initialize(self, t_start: float) -> None:
        """Start the worker and have it make and initialise the in-process plant."""
        if self._initialized:
            raise PlantError(f"plant {self.name!r} is already initialised")
        if not self.path.is_dir():
            self._unzip_dir = extraction_folder(self)
        spec = dict(path=str(self.path.resolve()), name=self.name,
                    inputs=self._variables[0], outputs=self._variables[1],
                    parameters=self.parameters, settings=self.settings.in_process())
        self.step = self._channel.step  # shadows the method below: the hot path
        if self.text_input_fields or self.text_output_fields:
            self.step = self._step_with_texts  # a round trip each for their values
        self._initialized = True
        self._channel.start(spec, self.inputs.tolist(), self._unzip_dir, t_start,
                            self.text_inputs)
        self._texts_sent = list(self.text_inputs)
        self._fetch_texts()

    def _step_with_texts(self, t: float, h: float) -> None:
        """A step of a plant with String or Binary variables: their inputs sent first
        when they changed, their outputs fetched after (also when the FMU ended the
        run)."""
        channel = self._channel
        if self.text_inputs and self.text_inputs != self._texts_sent:
            channel.call("set_text_inputs", list(self.text_inputs), t=t)
            self._texts_sent = list(self.text_inputs)
        try:
            channel.step(t, h)
        except PlantTerminated:
            self._fetch_texts()
            raise
        self._fetch_texts()

    def _fetch_texts(self) -> None:
        if self.text_output_fields:
            self.text_outputs[:] = self._channel.call("text_outputs", t=self._channel.time)

    def step(self, t: float, h: float) -> None:
        """One communication step (this method only runs before
        [`initialize`][crm_cosim.cosim.isolated_plant.IsolatedPlant.initialize] or after
        [`terminate`][crm_cosim.cosim.isolated_plant.IsolatedPlant.terminate], and says so)."""
        raise PlantError(f"plant {self.name!r} is not initialised (or already terminated)")

    def terminate(self) -> None:
        """Stop the worker (killing it if it does not stop) and delete the extracted
        files."""
        self.__dict__.pop("step", None)
        self._channel.close()
        if self._unzip_dir:
            release(self._unzip_dir)
        self._unzip_dir = None
        self._initialized = False

    # -- FMU state ---------------------------------------------------------------------

    def get_state(self) -> Any:
        """Snapshot of the FMU state (a number the worker knows); free it with
        [`free_state`][crm_cosim.cosim.isolated_plant.IsolatedPlant.free_state]."""
        return self._channel.call("get_state", t=self._channel.time)

    def set_state(self, state: Any, t: float) -> None:
        """Restore a snapshot taken at time ``t``."""
        self._channel.call("set_state", state, t, t=t)
        self._channel.time = t

    def free_state(self, state: Any) -> None:
        """Release a snapshot from
        [`get_state`][crm_cosim.cosim.isolated_plant.IsolatedPlant.get_state]."""
        self._channel.call("free_state", state, t=self._channel.time)

    def serialize_state(self, state: Any) -> bytes:
        """A snapshot's bytes (they restore in any plant of the same FMU)."""
        return self._channel.call("serialize_state", state, t=self._channel.time)

    def deserialize_state(self, data: bytes) -> Any:
        """A snapshot from the bytes of
        [`serialize_state`][crm_cosim.cosim.isolated_plant.IsolatedPlant.serialize_state]."""
        return self._channel.call("deserialize_state", bytes(data), t=self._channel.time)

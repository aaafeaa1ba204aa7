"""The plant protocol the orchestrator steps: two float arrays, ``inputs`` (written before
each step, in the order of ``input_names``) and ``outputs`` (filled by ``initialize`` and
each ``step``, in the order of ``output_names``), both allocated once.  Implementations:
the FMU plants [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] makes
(`CoSimulationPlant`,
`ModelExchangePlant`,
[`IsolatedPlant`][crm_cosim.cosim.isolated_plant.IsolatedPlant]) and
[`ReplayPlant`][crm_cosim.cosim.replay_plant.ReplayPlant] (a recorded log, open loop)."""

from __future__ import annotations

from typing import Any

import numpy as np

from crm_cosim.cosim.protocols import PlantInfo, SignalField

#: the reason of a `PlantTerminated` raised for an FMU that asked to terminate
FMU_TERMINATION = "the FMU requested termination"


class PlantTerminated(Exception):  # noqa: N818 (a signal, not an error)
    """Raised by a plant's `Plant.initialize` or `Plant.step` when the plant
    ended the simulation itself (an FMU that asked to terminate): not an error.

    ``t`` is the time the plant reached (its `Plant.outputs` are those at ``t``) and
    ``reason`` says why.  The orchestrator turns it into the end of the run, completed at
    that time (`termination`).
    """

    def __init__(self, plant: str, t: float, reason: str) -> None:
        super().__init__(f"plant {plant!r} ended the run at t={t:.6g}: {reason}")
        self.plant = plant
        self.t = float(t)
        self.reason = reason

    def __reduce__(self) -> tuple[Any, ...]:
        return (PlantTerminated, (self.plant, self.t, self.reason))


class Plant:
    """A steppable plant: inputs in, outputs out, one communication step at a time.

    Subclasses set `name`, `input_names`, `output_names`,
    `description`, allocate `inputs`/`outputs`, and implement
    `initialize`, `step` and `terminate`.  ``required_step`` is a
    communication step the plant needs (the orchestrator's step must be a multiple of it),
    or ``None``.
    """

    name: str
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    description: str = ""
    required_step: float | None = None
    inputs: np.ndarray
    outputs: np.ndarray

    #: lines worth a warning before the run (e.g. variables the plant does not exchange);
    #: the orchestrator logs each as a warning event at start
    notices: tuple[str, ...] = ()
    #: the variables behind `inputs`/`outputs` (empty: one float per name)
    input_fields: tuple[SignalField, ...] = ()
    output_fields: tuple[SignalField, ...] = ()

    #: String and Binary variables (values ``str``/``bytes``): their fields, and their
    #: values as lists that `step` writes from and reads into (an FMU plant's)
    text_input_fields: tuple[SignalField, ...] = ()
    text_output_fields: tuple[SignalField, ...] = ()
    text_inputs: list[Any]
    text_outputs: list[Any]

    def info(self) -> PlantInfo:
        """Static description handed to observers."""
        return PlantInfo(self.name, self.input_names, self.output_names, self.description,
                         self.input_fields, self.output_fields, self.text_input_fields,
                         self.text_output_fields)

    def initialize(self, t_start: float) -> None:
        """Prepare for stepping from ``t_start`` and fill `outputs` at ``t_start``."""
        raise NotImplementedError

    def step(self, t: float, h: float) -> None:
        """Apply `inputs` over ``[t, t + h]`` and fill `outputs` at ``t + h``
        (or raise `PlantTerminated` with the outputs at the time reached)."""
        raise NotImplementedError

    def terminate(self) -> None:
        """Release resources; called once when the run ends (also after errors)."""

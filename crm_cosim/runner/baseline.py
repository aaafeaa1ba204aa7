"""The unforced baseline of a control window: fresh plants replay the recorded inputs up to
the window, then get zero input over it."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from crm_cosim.cosim.protocols import Observer, RunContext
from crm_cosim.runner.build import build_plants
from crm_cosim.runner.data import TIME_EPS, PlantArrays, RunData, phase_spec
from crm_cosim.runner.observers import SampleStore
from crm_cosim.scenario import (
    Scenario,
)
from crm_cosim.scenario.checks import PlantFileInfo


def start_recording(orchestrator: Any, observers: Sequence[Observer]) -> None:
    """Start the plants and hand their initial state to the observers as a first sample,
    so the stored and logged samples hold ``x(t_start)`` too."""
    orchestrator.start()
    orchestrator.report_state(observers)


class RecordedInputs:
    """Controller that re-applies the inputs a run recorded (zero-order hold) and applies
    zero from ``zero_from`` on: the unforced plant over a control window, started from the
    very state the controlled run had there (the plants are deterministic)."""

    outputs: tuple[str, ...] = ()
    period = None

    def __init__(self, data: RunData, zero_from: float) -> None:
        self.inputs = tuple(f"{plant}.{u}" for plant, (ins, _) in data.names.items()
                            for u in ins)
        self._recorded = [(data.arrays[plant][0], data.arrays[plant][1])
                          for plant, (ins, _) in data.names.items() if ins]
        self.zero_from = zero_from
        self._zero = np.zeros(len(self.inputs))

    def start(self, t: float, context: RunContext) -> None:
        """Nothing to reset: the inputs are a function of time."""

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        if t >= self.zero_from - TIME_EPS:
            return self._zero
        parts = []
        for times, U in self._recorded:
            # the input applied over [t_k, t_k+1) is recorded with the step ending at t_k+1
            k = min(int(np.searchsorted(times, t - TIME_EPS)) + 1, len(U) - 1)
            parts.append(U[k])
        return np.concatenate(parts)


def unforced_baselines(scenario: Scenario, info: dict[str, PlantFileInfo], data: RunData
                       ) -> dict[tuple[float, float], dict[str, PlantArrays]]:
    """The unforced plant over every control window of the controllers that ask for it.

    Fresh plants are run from the start with the recorded inputs up to the window, then
    with zero input to its end (so the baseline starts from the controlled run's state).
    Returns the baseline's store arrays per window ``(start, end)``.  Scenarios with
    connections between plants are skipped (their inputs are not all controller-driven).
    """
    from crm_cosim.cosim.orchestrator import Orchestrator

    if scenario.connections:
        return {}
    wanted = {name for name, spec in scenario.all_controllers.items()
              if spec.unforced_baseline}
    windows = sorted({(start, end) for phase, start, end in data.phases if end is not None
                      and wanted & set(phase_spec(scenario, phase).controllers)})
    baselines = {}
    for start, end in windows:
        store = SampleStore()
        with Orchestrator(build_plants(scenario, info), scenario.step_size,
                          observers=[store]) as orchestrator:
            start_recording(orchestrator, [store])
            controller = RecordedInputs(data, start)
            if start - orchestrator.time > TIME_EPS:
                orchestrator.run_phase("replay", start - orchestrator.time, controller)
            orchestrator.run_phase("unforced", end - start, controller)
        baselines[(start, end)] = {p: store.arrays(p) for p in store.names}
    return baselines

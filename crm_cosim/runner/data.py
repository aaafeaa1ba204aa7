"""A run's samples as the models and summaries see them: phase windows, the columns of a
model's features and inputs, and the zero-order-hold sample rule."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from crm_cosim.cosim.naming import resolve_variable
from crm_cosim.errors import (
    ScenarioError,
)
from crm_cosim.scenario import (
    ModelSpec,
    PhaseSpec,
    Scenario,
)

TIME_EPS = 1e-9

#: a plant's samples: times (T,), the inputs applied over the step ending at each time
#: (T, m), the outputs (T, n)
PlantArrays = tuple[np.ndarray, np.ndarray, np.ndarray]
#: a plant's variable names: (inputs, outputs)
PlantNames = tuple[tuple[str, ...], tuple[str, ...]]
#: a phase as it ran: (name, start, end); end is None for a phase still open (a cut log)
Phase = tuple[str, float, float | None]


@dataclass
class RunData:
    """A run's signals: one container for the live run and a log read back (as do-mpc's
    ``Data`` serves simulator, controller and plots), so summary and figures cannot tell
    them apart.

    Attributes:
        arrays: per plant, its `PlantArrays`.
        names: per plant, its input and output names.
        phases: the phases in the order they ran.
        mpc: per controller, its ``/mpc`` records as columns.
        images: per plant, its recorded images ``(t, bytes, format)``.
    """

    arrays: dict[str, PlantArrays]
    names: dict[str, PlantNames]
    phases: list[Phase]
    mpc: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    images: dict[str, list[tuple[float, bytes, str]]] = field(default_factory=dict)

    def columns(self, spec: ModelSpec) -> ModelColumns:
        """Where a model's features and inputs are in the plants' arrays."""
        return model_columns(spec, self.names)

    def model_samples(self, columns: ModelColumns, windows: Sequence[tuple[float, float]]
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``t, X, U`` of a model over consecutive windows."""
        return model_data(self.arrays[columns.plant], columns, windows)

    def phase_windows(self, names: Sequence[str]) -> list[tuple[float, float]]:
        """The windows of the finished phases among ``names``, in run order."""
        return [(start, end) for phase, start, end in self.phases
                if phase in names and end is not None]


def samples(t: np.ndarray, U_applied: np.ndarray, Y: np.ndarray, start: float, end: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples of a window ``[start, end)``: times, outputs, and the input applied *from*
    each sample on (zero-order hold), as a model is fitted on ``(x(t_k), u(t_k))``.

    The input from ``t_k`` on is the one recorded with the next step, so the window's last
    sample (at ``end``) is not included.
    """
    mask = (t >= start - TIME_EPS) & (t < end - TIME_EPS)
    index = np.flatnonzero(mask)
    index = index[index + 1 < len(t)]
    return t[index], Y[index], U_applied[index + 1]


def resolve(name: str, store_names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]],
            which: int) -> tuple[str, int]:
    """``plant.var`` or ``var`` → (plant, column index) among inputs (0) or outputs (1)."""
    try:
        return resolve_variable(name, store_names, which)
    except ValueError as error:
        raise ScenarioError(str(error)) from None


@dataclass
class ModelColumns:
    """Where a model's features and inputs live in the plants' arrays."""

    plant: str
    features: list[int]
    inputs: list[int]
    feature_names: list[str]
    input_names: list[str]


def model_columns(spec: ModelSpec, names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]]
                  ) -> ModelColumns:
    """Map a model's variables to one plant's columns (a model reads one plant)."""
    features = [resolve(f, names, 1) for f in spec.features]
    inputs = [resolve(u, names, 0) for u in spec.inputs]
    plants = {p for p, _ in features + inputs}
    if len(plants) != 1:
        raise ScenarioError(f"a model must read one plant, got variables of "
                            f"{', '.join(sorted(plants))}")
    return ModelColumns(plants.pop(), [i for _, i in features], [i for _, i in inputs],
                        [f.split(".", 1)[-1] for f in spec.features],
                        [u.split(".", 1)[-1] for u in spec.inputs])


def model_data(store_arrays: tuple[np.ndarray, np.ndarray, np.ndarray], columns: ModelColumns,
               windows: Sequence[tuple[float, float]]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``t, X, U`` of the model over consecutive phase windows."""
    t_all, U_all, Y_all = store_arrays
    parts = [samples(t_all, U_all, Y_all, start, end) for start, end in windows]
    t = np.concatenate([p[0] for p in parts])
    X = np.concatenate([p[1][:, columns.features] for p in parts])
    U = np.concatenate([p[2][:, columns.inputs] for p in parts])
    return t, X, U


def control_windows(scenario: Scenario, controller: str,
                    phases: list[tuple[str, float, float | None]]) -> list[tuple[float, float]]:
    """The time windows of the phases a controller drives; a phase still open (a log cut
    in it) reaches to the last sample (``end = inf``)."""
    return [(start, math.inf if end is None else end) for phase, start, end in phases
            if controller in phase_spec(scenario, phase).controllers]


def phase_spec(scenario: Scenario, name: str) -> PhaseSpec:
    return next(p for p in scenario.phases if p.name == name)

"""Ready-made observers: in-memory trajectories of a run, per plant and phase."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from crm_cosim.cosim.protocols import Observer, RunInfo


@dataclass(frozen=True)
class Trajectory:
    """Samples of one plant: times ``t`` (n,), inputs ``U`` (n, n_in) applied over the step
    that ended at ``t``, outputs ``Y`` (n, n_out) at ``t``, with the variable names."""

    t: np.ndarray
    U: np.ndarray
    Y: np.ndarray
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]

    def output(self, name: str) -> np.ndarray:
        """The column of output ``name``."""
        return self.Y[:, self.output_names.index(name)]

    def input(self, name: str) -> np.ndarray:
        """The column of input ``name``."""
        return self.U[:, self.input_names.index(name)]


class TrajectoryRecorder(Observer):
    """Keeps every step of every plant in memory (numpy blocks that grow by doubling).

    ``trajectory(plant, phase=None)`` returns a `Trajectory` of all steps, or of one
    phase's steps (times ``t0 + h, ..., t_end``).
    """

    def __init__(self, capacity: int = 4096) -> None:
        self._capacity = max(int(capacity), 16)
        self._data: dict[str, np.ndarray] = {}
        self._count: dict[str, int] = {}
        self._shape: dict[str, tuple[int, int]] = {}
        self._names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {}
        self._phases: dict[str, tuple[int, int | None]] = {}
        self._current: str | None = None

    def on_start(self, info: RunInfo) -> None:
        for plant in info.plants:
            width = 1 + len(plant.inputs) + len(plant.outputs)
            self._data[plant.name] = np.empty((self._capacity, width))
            self._count[plant.name] = 0
            self._shape[plant.name] = (len(plant.inputs), len(plant.outputs))
            self._names[plant.name] = (plant.inputs, plant.outputs)

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        first = next(iter(self._count.values()), 0)
        self._phases[name] = (first, None)
        self._current = name

    def on_phase_end(self, name: str, t: float) -> None:
        if name in self._phases:
            first, _ = self._phases[name]
            self._phases[name] = (first, next(iter(self._count.values()), 0))
        self._current = None

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        k = self._count[plant]
        data = self._data[plant]
        if k == data.shape[0]:
            data = np.concatenate([data, np.empty_like(data)])
            self._data[plant] = data
        row = data[k]
        n_in = inputs.shape[0]
        row[0] = t
        row[1:1 + n_in] = inputs
        row[1 + n_in:] = outputs
        self._count[plant] = k + 1

    @property
    def phases(self) -> tuple[str, ...]:
        """Names of the phases seen, in order."""
        return tuple(self._phases)

    def trajectory(self, plant: str, phase: str | None = None) -> Trajectory:
        """The recorded samples of ``plant`` (all, or one phase's)."""
        if plant not in self._data:
            known = ", ".join(self._data) or "(none)"
            raise KeyError(f"no plant named {plant!r} was recorded; plants: {known}")
        rows = self._data[plant][: self._count[plant]]
        if phase is not None:
            if phase not in self._phases:
                raise KeyError(f"no phase named {phase!r} was recorded; phases: "
                               f"{', '.join(self._phases) or '(none)'}")
            first, last = self._phases[phase]
            rows = rows[first:last]
        n_in, _ = self._shape[plant]
        inputs, outputs = self._names[plant]
        rows = rows.copy()
        return Trajectory(rows[:, 0], rows[:, 1:1 + n_in], rows[:, 1 + n_in:], inputs, outputs)

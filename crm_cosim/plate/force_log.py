"""The plate force log: a recorded run of the plate FMU under training (Schroeder) forcing.

The log is made by the project: `record_plate_run` steps the built-in plate FMU with
the cosim orchestrator under a Schroeder-phased jet signal and returns the samples;
`write_force_log` stores them as CSV (``time, u_jet, C_L, C_L_dot, C_D``), the
format the [`ReplayPlant`][crm_cosim.cosim.replay_plant.ReplayPlant] replays.  Row ``k`` holds the
outputs at ``t_k`` and the jet input applied from ``t_k`` on (zero-order hold), which is
how a model is fitted on ``(x(t_k), u(t_k))``.

Regenerate the shipped log (``data/plate_force_log.csv`` in this package) with
``python -m crm_cosim.plate.force_log``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.control.excitation import SchroederSweep, Signal, SignalController
from crm_cosim.cosim.protocols import Observer

from ..errors import LogError

COLUMNS = ("time", "u_jet", "C_L", "C_L_dot", "C_D")
FEATURES = ("C_L", "C_L_dot", "C_D")
SHIPPED_LOG = Path(__file__).resolve().parent / "data" / "plate_force_log.csv"
"""The shipped log: ``data/plate_force_log.csv`` in this package (package data)."""

TRAINING_SIGNAL = SchroederSweep(period=20.0, n_harmonics=5, amplitude=1.0)
"""Jet ratio u_jet/U for training: 5 harmonics of a 20 c/U base period (0.05-0.25 U/c, up to
the shedding frequency), rms u_jet = U (mean C_mu = 0.0154, peaks 1.8 U: the paper's jet is
"of the same order" as the free stream), the plate scenarios' training signal (see
docs/manual/plate.md)."""
LOG_PARAMETERS: dict[str, Any] = {"cells_per_chord": 16, "collision": "cumulant",
                                  "structure": "flexible", "jet": "momentum_source",
                                  "filter_cutoff": 1.0, "spinup_time": 80.0}
LOG_DURATION = 40.0
LOG_STEP = 0.05


@dataclass(frozen=True)
class ForceLog:
    """Samples of one plate run: ``time`` (T,), ``u_jet`` (T,), ``X`` (T, 3) features."""

    time: np.ndarray
    u_jet: np.ndarray
    X: np.ndarray

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """Every CSV column by name."""
        return {"time": self.time, "u_jet": self.u_jet,
                **{name: self.X[:, i] for i, name in enumerate(FEATURES)}}


class _Samples(Observer):
    def __init__(self) -> None:
        self.t: list[float] = []
        self.u: list[float] = []
        self.y: list[np.ndarray] = []

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        self.t.append(float(t))
        self.u.append(float(inputs[0]) if len(inputs) else float("nan"))
        self.y.append(np.array(outputs, dtype=float))


def samples_to_log(t: Sequence[float], u_applied: Sequence[float],
                   y: np.ndarray) -> ForceLog:
    """Pair x(t_k) with the input applied from t_k on (the next step's input)."""
    t = np.asarray(t, dtype=float)
    u_applied = np.asarray(u_applied, dtype=float)
    y = np.asarray(y, dtype=float)
    return ForceLog(time=t[:-1], u_jet=u_applied[1:], X=y[:-1])


def record_plate_run(duration: float = LOG_DURATION, step_size: float = LOG_STEP,
                     signal: Signal = TRAINING_SIGNAL,
                     parameters: Mapping[str, Any] | None = None,
                     fmu: str | Path | None = None) -> ForceLog:
    """Run the plate FMU under ``signal`` for ``duration`` c/U and return its samples."""
    from crm_cosim.builtin import built_in_fmu
    from crm_cosim.cosim.fmu_plant import open_fmu_plant
    from crm_cosim.cosim.orchestrator import Orchestrator

    path = Path(fmu) if fmu is not None else built_in_fmu("plate", "2.0", kind="CS")
    plant = open_fmu_plant(path, name="plate", inputs=["u_jet"], outputs=list(FEATURES),
                           parameters=dict(LOG_PARAMETERS if parameters is None else parameters))
    recorder = _Samples()
    orchestrator = Orchestrator([plant], step_size, observers=[recorder])
    try:
        orchestrator.start()
        recorder.on_step(orchestrator.time, plant.name, plant.inputs, plant.outputs)
        orchestrator.run_phase("train", duration, SignalController("plate.u_jet", signal))
    finally:
        orchestrator.close()
    return samples_to_log(recorder.t, recorder.u, np.array(recorder.y))


def write_force_log(log: ForceLog, path: str | Path) -> Path:
    """Write ``log`` as CSV with full float precision (round-trips exactly)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    columns = log.columns
    with path.open("w", encoding="utf-8") as handle:
        handle.write(",".join(COLUMNS) + "\n")
        for k in range(len(log.time)):
            handle.write(",".join(repr(float(columns[c][k])) for c in COLUMNS) + "\n")
    return path


def read_force_log(path: str | Path) -> ForceLog:
    """Read a force-log CSV written by `write_force_log`."""
    path = Path(path)
    try:
        with path.open(encoding="utf-8") as handle:
            header = handle.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise LogError(f"{path}: not a readable force log ({exc})") from None
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise LogError(f"{path}: force log lacks the columns {', '.join(missing)}")
    col = {name: data[:, header.index(name)] for name in COLUMNS}
    return ForceLog(time=col["time"], u_jet=col["u_jet"],
                    X=np.column_stack([col[name] for name in FEATURES]))


def replay_force_log(path: str | Path, step_size: float = LOG_STEP) -> ForceLog:
    """Step a `ReplayPlant` of the CSV through the orchestrator; return its samples.

    The replayed outputs are ``u_jet`` and the features, sampled on the communication grid
    (the "replayed DNS force log" plant path).
    """
    from crm_cosim.cosim.orchestrator import Orchestrator
    from crm_cosim.cosim.replay_plant import ReplayPlant

    recorded = read_force_log(path)
    plant = ReplayPlant(path, name="plate_log", outputs=["u_jet", *FEATURES])
    recorder = _Samples()
    orchestrator = Orchestrator([plant], step_size, observers=[recorder],
                                t_start=float(recorded.time[0]))
    duration = float(recorded.time[-1] - recorded.time[0])
    try:
        orchestrator.start()
        recorder.on_step(orchestrator.time, plant.name, plant.inputs, plant.outputs)
        orchestrator.run_phase("replay", round(duration / step_size) * step_size)
    finally:
        orchestrator.close()
    y = np.array(recorder.y)
    return ForceLog(time=np.array(recorder.t), u_jet=y[:, 0], X=y[:, 1:])


def main() -> None:  # pragma: no cover - regenerates the shipped file
    """Record the shipped force log from the plate FMU."""
    log = record_plate_run()
    print(write_force_log(log, SHIPPED_LOG), len(log.time), "rows")


if __name__ == "__main__":  # pragma: no cover
    main()

"""Co-simulation: FMU plants (`open_fmu_plant` and its settings and integrators),
log-replay plants, the lockstep orchestrator.

The names below are imported lazily (PEP 562), so that ``crm_cosim.cosim.fmi`` (all a
scenario check needs) can be imported without loading the plants and FMPy's runtime.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {
    "Trajectory": "observers", "TrajectoryRecorder": "observers",
    "Orchestrator": "orchestrator", "PhaseResult": "orchestrator",
    "open_fmu_plant": "fmu_plant", "FMUPlant": "fmu_plant",
    "CoSimulationPlant": "fmu_plant", "ModelExchangePlant": "fmu_plant",
    "IsolatedPlant": "isolated_plant", "FMUSettings": "settings",
    "Integrator": "integrators", "CVode": "integrators", "RK4": "integrators",
    "ContinuousStates": "integrators", "Plant": "plant", "PlantTerminated": "plant",
    "ReplayPlant": "replay_plant",
    "describe_fmu": "fmi", "read_fmu": "fmi",
    "Controller": "protocols", "Event": "protocols", "Observer": "protocols",
    "PlantInfo": "protocols", "RunContext": "protocols", "RunInfo": "protocols",
}

__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'crm_cosim.cosim' has no attribute {name!r}")
    return getattr(importlib.import_module(f"crm_cosim.cosim.{home}"), name)

"""Control: excitation signals, the CRM-based MPC and its settings, targets, closed-loop
metrics.

The MPC classes are imported lazily (``from crm_cosim.control import ClusterMPC`` works),
so that using only the excitation signals does not import CasADi.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "MPCController": "crm_cosim.control.controller",
    "ClusterMPC": "crm_cosim.control.mpc",
    "MPCResult": "crm_cosim.control.mpc",
    "MPCSettings": "crm_cosim.control.settings",
    "ClusterMap": "crm_cosim.control.clusters",
    "lobe_center": "crm_cosim.control.clusters",
    "lobe_members": "crm_cosim.control.clusters",
    "TARGET_KINDS": "crm_cosim.control.targets",
    "BoundTarget": "crm_cosim.control.targets",
    "ClusterTarget": "crm_cosim.control.targets",
    "FeatureGoalTarget": "crm_cosim.control.targets",
    "FixedTarget": "crm_cosim.control.targets",
    "FlipperTarget": "crm_cosim.control.targets",
    "HoppingTarget": "crm_cosim.control.targets",
    "LobeTarget": "crm_cosim.control.targets",
    "PointTarget": "crm_cosim.control.targets",
    "TargetError": "crm_cosim.control.targets",
    "TargetEvent": "crm_cosim.control.targets",
    "TargetSettings": "crm_cosim.control.targets",
    "TourTarget": "crm_cosim.control.targets",
    "SteadyStateVerdict": "crm_cosim.control.steady_state",
    "admissible_steady_state": "crm_cosim.control.steady_state",
    "TriggeredTarget": "crm_cosim.control.targets",
    "make_target": "crm_cosim.control.targets",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'crm_cosim.control' has no attribute {name!r}")

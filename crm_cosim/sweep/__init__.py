"""Sweeps: many ordinary scenario runs, varied by dotted keys, on a Dask cluster.

The names below are imported lazily (PEP 562), so that reading a sweep file does not load
Dask.
"""

from __future__ import annotations

import importlib
from typing import Any

_HOMES = {"SweepSpec": "spec", "SweepError": "spec", "load_sweep": "spec",
          "run_sweep": "engine", "SweepOutcome": "engine", "read_sweep": "table"}

__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'crm_cosim.sweep' has no attribute {name!r}")
    return getattr(importlib.import_module(f"crm_cosim.sweep.{home}"), name)

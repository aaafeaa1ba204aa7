"""Spin-up checkpoints: a developed (periodically shedding) flow, computed once per case.

[`developed_flow`][crm_cosim.plate.checkpoints.developed_flow] returns a
[`PlateFlow`][crm_cosim.plate.flow.PlateFlow] ``spinup_time`` after its impulsive start, read from
an ``.npz`` checkpoint when one exists.  The checkpoint's name is a hash of
[`PlateConfig.key`][crm_cosim.plate.config.PlateConfig.key] (every parameter that changes the flow
and the solver version) and the spin-up time, and it lives in `cache_dir`
(``crm_cosim.toolchain.cache_dir("plate")``): the same file for the solver in the tree and the copy
inside a plate FMU.
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

from .. import toolchain
from .config import PlateConfig, PlateParameterError
from .flow import PlateFlow


def cache_dir() -> Path:
    """Where spin-up checkpoints live: `crm_cosim.toolchain.cache_dir` ``("plate")``
    (``$CRM_COSIM_CACHE_DIR/plate``, default ``~/.cache/crm-cosim/plate``)."""
    return toolchain.cache_dir("plate")


def checkpoint_path(config: PlateConfig, spinup_time: float) -> Path:
    """Checkpoint file of the developed flow of ``config`` after ``spinup_time``."""
    digest = hashlib.sha256(f"{config.key()},spinup={spinup_time!r}".encode()).hexdigest()
    return cache_dir() / f"spinup-{digest[:20]}.npz"


def developed_flow(
    config: PlateConfig, spinup_time: float = 80.0, use_cache: bool = True
) -> PlateFlow:
    """A solver in developed (periodically shedding) flow, ``spinup_time`` after the start.

    The spin-up is computed once per parameter set and cached as an ``.npz`` checkpoint.
    """
    if not math.isfinite(spinup_time) or spinup_time < 0:
        raise PlateParameterError(f"plate spin-up time must be >= 0, got {spinup_time}")
    flow = PlateFlow(config)
    path = checkpoint_path(flow.config, spinup_time)
    if use_cache and path.is_file():
        try:
            flow.load(path)
            return flow
        except (OSError, ValueError, KeyError):
            pass  # unreadable or stale checkpoint: recompute and overwrite it
    flow.advance(spinup_time, 0.0)
    if use_cache:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
            flow.save(tmp)
            os.replace(tmp, path)
        except OSError:
            pass  # a read-only cache only costs the next run another spin-up
    return flow

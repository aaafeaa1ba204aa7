"""Compiled CasADi solvers, kept on disk so that each is compiled once.

:func:`compiled_nlpsol` builds an ``nlpsol`` whose functions CasADi compiles with the
system C compiler (``jit`` with the ``shell`` compiler) and saves it, compiled code
embedded (``jit_serialize = "embed"``), under :func:`cache_dir`.  The file's name is a
digest of everything the solver is made of: the CasADi version, the plugin, the options
and the serialised NLP (its expressions hold the model's coefficients and the MPC's
weights, so a refit or another weight is another solver).  The next MPC of the same model
and settings loads it in about 50 ms instead of compiling for seconds.

The folder keeps the :data:`KEEP` most recently used solvers.
A solver whose options hold a Python callback (the SQP time cap) cannot be serialised:
it is compiled every time and not cached.  A cache file that cannot be read is compiled
again and replaced; a cache folder that cannot be written only costs the next compile.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

KEEP = 64  # compiled solvers kept (about 2.5 MB each); the least recently used go first
JIT_FLAGS = ["-O1"]  # -O2 compiles about 1.5x longer for no measurable gain here


def cache_dir() -> Path:
    """Where compiled solvers live: ``$CRM_COSIM_CACHE_DIR/mpc`` or ``~/.cache/crm-cosim/mpc``."""
    root = os.environ.get("CRM_COSIM_CACHE_DIR")
    base = Path(root) if root else Path.home() / ".cache" / "crm-cosim"
    return base / "mpc"


def _has_callback(value: Any) -> bool:
    if isinstance(value, ca.Function):
        return True
    if isinstance(value, dict):
        return any(_has_callback(v) for v in value.values())
    if isinstance(value, list | tuple):
        return any(_has_callback(v) for v in value)
    return False


def _digest(name: str, plugin: str, nlp: dict[str, Any], options: dict[str, Any]) -> str:
    problem = ca.Function("nlp", [nlp["x"], nlp["p"]],
                          [nlp["f"], nlp.get("g", nlp["x"][:0])]).serialize()
    text = json.dumps([ca.__version__, name, plugin, options], sort_keys=True, default=repr)
    return hashlib.sha256((text + "\n" + problem).encode()).hexdigest()


def compiled_nlpsol(name: str, plugin: str, nlp: dict[str, Any],
                    options: dict[str, Any]) -> ca.Function:
    """``ca.nlpsol(name, plugin, nlp, options)`` with its functions compiled to C, from
    the cache when this exact solver was compiled before.  Raises ``RuntimeError`` when
    compiling fails (no compiler, a compiler error): the caller falls back."""
    jit_options = {**options, "jit": True, "compiler": "shell",
                   "jit_options": {"flags": JIT_FLAGS, "verbose": False},
                   "jit_cleanup": True}
    if _has_callback(options):
        return _build(name, plugin, nlp, jit_options)
    jit_options["jit_serialize"] = "embed"
    path = cache_dir() / f"{name}-{_digest(name, plugin, nlp, jit_options)[:24]}.casadi"
    if path.is_file():
        try:
            solver = ca.Function.load(str(path))
            with contextlib.suppress(OSError):
                os.utime(path)  # recently used: kept by _prune
            return solver
        except RuntimeError:
            path.unlink(missing_ok=True)
    solver = _build(name, plugin, nlp, jit_options)
    _save(solver, path)
    return solver


def _build(name: str, plugin: str, nlp: dict[str, Any],
           options: dict[str, Any]) -> ca.Function:
    solver = ca.nlpsol(name, plugin, nlp, options)
    # some CasADi releases compile on the first call: force it here, so that a broken
    # compiler shows now (and falls back) rather than in the first control step
    solver(x0=0.0, p=0.0, lbx=-1.0, ubx=1.0)
    return solver


def _save(solver: ca.Function, path: Path) -> None:
    temporary: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, suffix=".part")
        os.close(handle)
        solver.save(temporary)
        os.replace(temporary, path)  # atomic: a concurrent reader never sees half a file
        _prune(path.parent)
    except (OSError, RuntimeError):
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)


def _prune(folder: Path) -> None:
    """Delete all but the :data:`KEEP` most recently used compiled solvers."""
    files = sorted(folder.glob("*.casadi"), key=lambda f: f.stat().st_mtime, reverse=True)
    for stale in files[KEEP:]:
        with contextlib.suppress(OSError):
            stale.unlink()

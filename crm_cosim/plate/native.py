"""The immersed boundary and the filament's strongly coupled step as one compiled C function.

`PlateFlow._immersed_forcing` in numpy is ~40 small array calls per lattice step (a
few microseconds each), which cost about as much as the lattice step itself at 32 cells per
chord.  ``coupling.c`` (next to this module, shipped as package data) does the same
arithmetic (up to the order of sums, i.e. to round-off) in one C call: placing the markers
(``ImmersedBoundary.locate``, with the support cells rebuilt when a marker's nearest cell
changes, ``_support``), the flow at the markers (``predict``), the compliance, the
filament's BDF2 step with the flow's reaction implicit (``Filament.step`` with
``damping``), and spreading the force (``apply``).  What it exploits: each marker has 9
support cells and depends on two filament nodes, so the operators are applied sparsely,
and ``reach^T C reach`` (``reach = mapping @ prefix``) is ``prefix^T (mapping^T C mapping)
prefix``: two running sums instead of dense products.

This module loads it: the source is compiled once with the C compiler of
`crm_cosim.toolchain.c_compiler` (``$CC``, else ``cc``, ``gcc`` or ``clang``) and
cached on disk under a hash of the source and the command, in
`crm_cosim.toolchain.cache_dir` ``("plate", "native")`` (default
``~/.cache/crm-cosim/plate/native``); `library` returns ``None`` when no compiler
works (or ``CRM_COSIM_PLATE_NATIVE=0``), and the solver then keeps the numpy path.
`NativeCoupling` is the C function's context for one filament and lattice.

Only the standard library and numpy are needed (scipy's LAPACK optionally), so it runs
inside the stand-alone plate FMU too.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shlex
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .. import toolchain

C_SOURCE_FILE = Path(__file__).resolve().with_name("coupling.c")
"""The C source of the coupled step (package data)."""
C_SOURCE = C_SOURCE_FILE.read_text()
"""Its text, read on import (a module that outlives its files, e.g. an FMU's unpacked
resources, still compiles it)."""

_FLAGS = ("-O3", "-std=c99", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")


class Coupling(ctypes.Structure):
    """The C function's context (``coupling_t``)."""

    _fields_ = [(name, ctypes.c_int64) for name in ("n", "m", "ncells", "has_prev")] \
        + [(name, ctypes.c_double) for name in ("ds", "angle", "root", "anchor_x",
                                                 "anchor_y", "blow_y")] \
        + [(name, ctypes.c_void_p) for name in (
            "tail", "stiffness", "map_w", "weight", "spacing", "map_p", "base", "cells",
            "col", "pull", "foff", "box")] + [("box_size", ctypes.c_int64)] \
        + [(name, ctypes.c_int64) for name in ("nx", "plane", "stride_x", "stride_y",
                                               "stride_q", "x_max", "y_max",
                                               "support_changed")] \
        + [(name, ctypes.c_void_p) for name in ("state", "state_out", "out", "gesv", "work",
                                                "pivots")] + [("work_size", ctypes.c_int64)]


def cache_dir() -> Path:
    """Where the compiled library lives (next to the plate's spin-up checkpoints)."""
    return toolchain.cache_dir("plate", "native")


def compile_library(source: str | None = None, compiler: str | Sequence[str] | None = None,
                    directory: Path | None = None) -> ctypes.CDLL | None:
    """Compile ``source`` (default: `C_SOURCE`) to a shared library, or load the one
    cached under the hash of the source and the command; ``None`` if there is no working
    compiler.  ``compiler`` is a command (a string split like a shell would, or a list);
    default: `crm_cosim.toolchain.c_compiler`."""
    if compiler is None:
        command = toolchain.c_compiler()
    else:
        command = shlex.split(compiler) if isinstance(compiler, str) else list(compiler)
        found = shutil.which(command[0]) if command else None
        command = [found, *command[1:]] if found else None
    if not command:
        return None
    source = C_SOURCE if source is None else source
    key = hashlib.sha256("\0".join([source, *command, *_FLAGS, platform.machine(),
                                    platform.system()]).encode()).hexdigest()[:24]
    directory = cache_dir() if directory is None else Path(directory)
    target = directory / f"plate_coupling_{key}.so"
    try:
        if not target.exists():
            directory.mkdir(parents=True, exist_ok=True)
            with tempfile.TemporaryDirectory(dir=directory) as tmp:
                c_file = Path(tmp) / "coupling.c"
                c_file.write_text(source)
                built = Path(tmp) / "coupling.so"
                result = subprocess.run([*command, *_FLAGS, "-o", str(built), str(c_file),
                                         "-lm"], capture_output=True, timeout=120)
                if result.returncode != 0 or not built.exists():
                    return None
                os.replace(built, target)  # atomic: concurrent builders agree
        lib = ctypes.CDLL(str(target))
        function = lib.coupled_step
    except (OSError, subprocess.SubprocessError, AttributeError):
        return None
    function.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    function.restype = ctypes.c_int64
    lib.work_doubles.argtypes = [ctypes.c_void_p]
    lib.work_doubles.restype = ctypes.c_int64
    return lib


def lapack_gesv() -> int | None:
    """The address of scipy's LAPACK ``dgesv`` (what ``Filament.step`` calls), or ``None``
    without scipy."""
    try:
        from scipy.linalg import cython_lapack
    except ImportError:  # pragma: no cover - a stand-alone FMU host without scipy
        return None
    capsule = cython_lapack.__pyx_capi__.get("dgesv")
    if capsule is None:  # pragma: no cover
        return None
    api = ctypes.pythonapi
    api.PyCapsule_GetName.restype = ctypes.c_char_p
    api.PyCapsule_GetName.argtypes = [ctypes.py_object]
    api.PyCapsule_GetPointer.restype = ctypes.c_void_p
    api.PyCapsule_GetPointer.argtypes = [ctypes.py_object, ctypes.c_char_p]
    return api.PyCapsule_GetPointer(capsule, api.PyCapsule_GetName(capsule))


@functools.cache
def library() -> ctypes.CDLL | None:
    """The compiled coupling (once per process), or ``None`` without a working compiler
    or with ``CRM_COSIM_PLATE_NATIVE=0``."""
    if os.environ.get("CRM_COSIM_PLATE_NATIVE", "1").strip() in ("0", "false", "no", "off"):
        return None
    return compile_library()


def _pointer(array: np.ndarray) -> int:
    return array.ctypes.data


class NativeCoupling:
    """The context of `coupled_step` for one filament, its markers and lattice.

    ``mapping`` is the markers × nodes linear interpolation (two neighbouring nodes per
    marker), ``weight`` the nodal gravity forces; the filament is the structure module's.
    ``pdf_strides`` (x, y, population, in elements) and ``force_shape`` (the Fortran-ordered
    body-force field's) locate the support cells, which must stay in
    ``[2, x_max] x [2, y_max]``.  The C function rebuilds the support itself when a marker's
    nearest cell changes (`support` reads it).
    """

    def __init__(self, lib: ctypes.CDLL, filament: object, mapping: np.ndarray,
                 weight: np.ndarray, spacing: np.ndarray, pdf_strides: tuple[int, int, int],
                 force_shape: tuple[int, int, int], x_max: int, y_max: int,
                 lapack: bool = False) -> None:
        n, m = filament.n_segments, mapping.shape[0]
        p = np.array([int(np.flatnonzero(row).min()) for row in mapping], dtype=np.int64)
        p = np.minimum(p, n - 1)
        w = np.stack([mapping[np.arange(m), p], mapping[np.arange(m), p + 1]], axis=1)
        others = mapping.copy()
        others[np.arange(m), p] = 0.0
        others[np.arange(m), p + 1] = 0.0
        if np.any(others):
            raise ValueError("native coupling: a marker must depend on two neighbouring nodes")
        # the C code takes the tail-mass matrix as its diagonal (S_ij = S_kk, k = max(i, j))
        # and the stiffness matrix as its two diagonals (it is symmetric tridiagonal)
        tail, stiffness = filament._tail_mass, filament.stiffness_matrix
        index = np.arange(n)
        if not (np.array_equal(tail, np.diag(tail)[np.maximum.outer(index, index)])
                and np.array_equal(stiffness, stiffness.T)
                and not np.any(np.triu(stiffness, 2))):
            raise ValueError("native coupling: the filament's matrices lack their structure")
        self._function = lib.coupled_step
        self._work_doubles = lib.work_doubles
        self._arrays = {  # kept alive: the context points into them
            "tail": np.ascontiguousarray(np.diag(tail)), "stiffness": np.concatenate(
                [np.diag(stiffness), np.diag(stiffness, 1), [0.0]]),
            "map_w": np.ascontiguousarray(w), "map_p": p,
            "weight": np.ascontiguousarray(weight, dtype=np.float64),
            "spacing": np.ascontiguousarray(spacing, dtype=np.float64),
            "base": np.full((m, 2), np.iinfo(np.int64).min, dtype=np.int64),
            "cells": np.zeros(9 * m, dtype=np.int64), "col": np.zeros(9 * m, dtype=np.int64),
            "pull": np.zeros((9 * m, 9), dtype=np.int64),
            "foff": np.zeros((9 * m, 2), dtype=np.int64),
            # the markers are about a cell apart along the plate: their stencils' bounding
            # box is at most (m + 2) cells wide and high
            "box": np.zeros((m + 3) ** 2, dtype=np.int64),
            "state": np.zeros((6, n)), "out": np.zeros(4),
            "pivots": np.zeros(max(n, m), dtype=np.int64), "work": np.zeros(0),
        }
        self.state = self._arrays["state"]
        self.out = self._arrays["out"]
        sx, sy, sq = (int(x) for x in pdf_strides)
        ctx = Coupling(n=n, m=m, ncells=0, has_prev=0, ds=filament.ds, angle=filament.angle,
                       root=filament._root_stiffness, anchor_x=float(filament.anchor[0]),
                       anchor_y=float(filament.anchor[1]), blow_y=0.0, nx=force_shape[0],
                       plane=force_shape[0] * force_shape[1], stride_x=sx, stride_y=sy,
                       stride_q=sq, x_max=x_max, y_max=y_max, box_size=(m + 3) ** 2)
        for name, array in self._arrays.items():
            setattr(ctx, name, _pointer(array))
        ctx.state_out = _pointer(self.state[4])
        ctx.gesv = lapack_gesv() if lapack else None
        #: Whether the filament's system is solved by LAPACK (else by the C code's LU).
        self.lapack = bool(ctx.gesv)
        self.ctx = ctx
        self._ref = ctypes.byref(ctx)
        self._reserve()
        self.filament = filament

    @property
    def support_changed(self) -> bool:
        """Whether the last `step` rebuilt the support."""
        return bool(self.ctx.support_changed)

    def support(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Copies of the support: the markers' nearest cells (m, 2), the support cells
        (x + nx y, increasing), each marker's 9 columns in that list (9 m,), each cell's 9
        pull offsets (cells, 9) — `ImmersedBoundary.set_support`'s arguments."""
        arrays, count = self._arrays, self.ctx.ncells
        return (arrays["base"].copy(), arrays["cells"][:count].copy(), arrays["col"].copy(),
                arrays["pull"][:count].copy())

    def _reserve(self) -> None:
        """Scratch space for the largest support."""
        size = self._work_doubles(self._ref)
        self._arrays["work"] = np.zeros(size)
        self.ctx.work = _pointer(self._arrays["work"])
        self.ctx.work_size = size

    def step(self, pdfs_address: int, force_address: int, blow_y: float) -> int:
        """One coupled step from the filament's state; returns the C function's code (the
        new angles and rates are in ``state[4]``, ``state[5]``)."""
        f = self.filament
        state, ctx = self.state, self.ctx
        state[0] = f.theta
        state[1] = f.omega
        previous = f._previous
        if previous is None:
            ctx.has_prev = 0
        else:
            ctx.has_prev = 1
            state[2] = previous[0]
            state[3] = previous[1]
        ctx.blow_y = blow_y
        return self._function(self._ref, pdfs_address, force_address)

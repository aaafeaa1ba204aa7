"""Workarounds for FMUs exported by PythonFMU (the built-in plate FMU among them): its
library's exit handlers write into freed memory unless its interpreter is finalised before
the library is unloaded, and its extracted folder's modules stay in ``sys.modules``."""

from __future__ import annotations

import ctypes
import sys
from pathlib import Path
from typing import Any

_PYTHONFMU_RELEASE = "finalizePythonInterpreter"


def release_pythonfmu_runtime(library: Any) -> bool:
    """Reset the global interpreter helper of a loaded PythonFMU FMU library (``ctypes``
    library), so its exit handlers cannot write into freed memory; ``True`` if it was one.

    Call it after the library's last ``fmi2FreeInstance`` (calling it earlier is harmless:
    live instances hold their own reference, and the next instantiation makes a new one)."""
    try:
        release = getattr(library, _PYTHONFMU_RELEASE)
        library.fmi2Instantiate  # noqa: B018 - an FMI 2 library, not any library
    except AttributeError:
        return False
    release.argtypes, release.restype = [], None
    release()
    return True


def release_loaded_pythonfmu_runtimes() -> int:
    """`release_pythonfmu_runtime` for every FMU library still mapped in this process
    (Linux; e.g. after ``fmpy.simulate_fmu``, which unloads nothing here); returns how many.

    Finds them in ``/proc/self/maps`` by their ``binaries/<platform>/`` path and reopens each
    with ``RTLD_NOLOAD``, so nothing is loaded that was not."""
    import os

    try:
        maps = Path("/proc/self/maps").read_text().splitlines()
    except OSError:
        return 0
    paths = []
    for line in maps:
        fields = line.split(maxsplit=5)
        if len(fields) < 6:
            continue
        path = fields[5].removesuffix(" (deleted)")
        if "/binaries/" in path and path.endswith(".so") and path not in paths:
            paths.append(path)
    released = 0
    for path in paths:
        try:
            library = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            continue
        try:
            released += release_pythonfmu_runtime(library)
        finally:
            import _ctypes

            _ctypes.dlclose(library._handle)  # the reference RTLD_NOLOAD added
    return released


def forget_python_imports(folder: str | Path) -> int:
    """Drop the ``sys.path`` entries and modules that lie in ``folder``; returns how many
    modules.  A PythonFMU library puts its FMU's ``resources/`` first on the host
    interpreter's ``sys.path`` and never takes it out, so modules first imported while the
    FMU ran (``pythonfmu`` itself among them) come from the extracted copy; once that is
    deleted, later imports of the same names (e.g. building an FMU) would find nothing."""
    import importlib
    import os

    root = os.path.realpath(folder)

    def inside(path: str) -> bool:
        real = os.path.realpath(path)
        return real == root or real.startswith(root + os.sep)

    sys.path[:] = [entry for entry in sys.path if not (entry and inside(entry))]
    stale = [name for name, module in sys.modules.items()
             if isinstance(getattr(module, "__file__", None), str) and inside(module.__file__)]
    for name in stale:
        del sys.modules[name]
    importlib.invalidate_caches()
    return len(stale)

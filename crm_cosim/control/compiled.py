"""Compiled NLP functions for CasADi solvers, kept on disk so that each is compiled once.

`compiled_nlpsol` asks CasADi for the C code of the functions a solver evaluates
(``generate_dependencies``: the objective and constraints, their derivatives, the
Lagrangian's Hessian), compiles it with the system C compiler into a shared library under
`cache_dir`, named by a digest of the code and the compiler's command, and builds
the solver on that library.  The code holds the model's coefficients and the MPC's
weights, so a refit or another weight is another library; the next MPC of the same model
and settings finds its library and skips the compile (seconds).  The solver's own options
(its time-cap callback too) are not in the library, so every MPC can be cached.

The folder keeps the `KEEP` most recently used libraries.  A folder that cannot be
written costs only the next compile (the library is then built in a temporary folder).
Nothing is left in the working directory: CasADi writes the code there (it accepts no
other folder), and it is moved out at once.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import secrets
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

from crm_cosim import toolchain

KEEP = 64  # compiled libraries kept; the least recently used go first
COMPILE_FLAGS = ("-O1", "-fPIC", "-shared")  # -O2 compiles about 1.5x longer, no faster


def cache_dir() -> Path:
    """Where compiled libraries live: ``toolchain.cache_dir("mpc")``."""
    return toolchain.cache_dir("mpc")


def compiled_nlpsol(name: str, plugin: str, nlp: dict[str, Any],
                    options: dict[str, Any]) -> ca.Function:
    """``ca.nlpsol(name, plugin, nlp, options)`` evaluating compiled C code, from the
    cache when this exact code was compiled before.  Raises ``RuntimeError`` when the
    code cannot be compiled (no compiler, a compiler error): the caller falls back."""
    cc = toolchain.c_compiler()
    if cc is None:
        raise RuntimeError("no C compiler (set CC, or install cc, gcc or clang)")
    source = _generated_code(ca.nlpsol(name, plugin, nlp, options))
    command = [*cc, *COMPILE_FLAGS]
    digest = hashlib.sha256(" ".join(command).encode() + b"\n" + source).hexdigest()
    library = cache_dir() / f"nlp-{digest[:24]}.so"
    if library.is_file():
        with contextlib.suppress(OSError):
            os.utime(library)  # recently used: kept by _prune
        try:
            return ca.nlpsol(name, plugin, str(library), options)
        except RuntimeError:
            library.unlink(missing_ok=True)  # damaged: compiled again below
    with tempfile.TemporaryDirectory(prefix="crm-cosim-nlp-") as scratch:
        built = _compile(command, source, Path(scratch))
        if _store(built, library):
            return ca.nlpsol(name, plugin, str(library), options)
        # the cache cannot be written: load from the scratch folder (the loaded library
        # stays valid after its file is deleted)
        return ca.nlpsol(name, plugin, str(built), options)


def _generated_code(solver: ca.Function) -> bytes:
    """The C code of the solver's functions; a unique file name (another process may
    share the working directory), replaced in the code by a fixed one (the code names
    some symbols after its file, and the digest must not see the random part)."""
    stem = f"crm_cosim_nlp_{os.getpid()}_{secrets.token_hex(4)}"
    try:
        solver.generate_dependencies(f"{stem}.c")  # written to the working directory
        return Path(f"{stem}.c").read_bytes().replace(stem.encode(), b"crm_cosim_nlp")
    finally:
        with contextlib.suppress(OSError):
            os.unlink(f"{stem}.c")


def _compile(command: list[str], source: bytes, folder: Path) -> Path:
    code, built = folder / "nlp.c", folder / "nlp.so"
    code.write_bytes(source)
    try:
        subprocess.run([*command, str(code), "-o", str(built), "-lm"], check=True,
                       capture_output=True, timeout=600)
    except (OSError, subprocess.SubprocessError) as exc:
        raise RuntimeError(f"compiling the MPC's NLP failed: {exc}") from None
    return built


def _store(built: Path, library: Path) -> bool:
    """Move a compiled library into the cache (atomically); ``False`` if it cannot be."""
    temporary: str | None = None
    try:
        library.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=library.parent, suffix=".part")
        os.close(handle)
        shutil.copyfile(built, temporary)
        os.replace(temporary, library)  # a concurrent reader never sees half a file
    except OSError:
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
        return False
    _prune(library.parent)
    return True


def _prune(folder: Path) -> None:
    """Delete all but the `KEEP` most recently used compiled libraries."""
    files = sorted(folder.glob("nlp-*.so"), key=lambda f: f.stat().st_mtime, reverse=True)
    for stale in files[KEEP:]:
        with contextlib.suppress(OSError):
            stale.unlink()

"""The machine rules every compiled or cached part shares: where caches live and which C
compiler is used.

One home for both, so the MPC's compiled NLP, the built-in FMUs and the plate's coupling
and spin-up checkpoints agree:

* `cache_dir` — ``$CRM_COSIM_CACHE_DIR/<part>`` when that is set, else the platform's per-user
  cache: ``$XDG_CACHE_HOME/crm-cosim/<part>`` (default ``~/.cache/crm-cosim/<part>``) on Linux and
  other Unixes, ``~/Library/Caches/crm-cosim`` on macOS, ``%LOCALAPPDATA%\\crm-cosim`` on Windows;
* `c_compiler` — ``$CC`` (a command with arguments, as make reads it) when it is set, else the first
  of ``cc``, ``gcc`` and ``clang`` on the ``PATH``.

The module imports only the standard library: the plate FMU ships it and runs it in a
host where crm-cosim is not installed.
"""

from __future__ import annotations

import os
import shlex
import shutil
import sys
from pathlib import Path

#: the compilers tried, in order, when ``$CC`` is not set
COMPILERS = ("cc", "gcc", "clang")


def user_cache_root() -> Path:
    """The platform's per-user cache folder for crm-cosim (``$CRM_COSIM_CACHE_DIR`` aside)."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Caches"
    else:
        base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "crm-cosim"


def cache_dir(*parts: str) -> Path:
    """The cache folder of one part (``cache_dir("mpc")``, ``cache_dir("plate", "native")``):
    under ``$CRM_COSIM_CACHE_DIR`` when that is set, else under `user_cache_root`.
    Not created here: a writer makes it when it first writes."""
    root = os.environ.get("CRM_COSIM_CACHE_DIR")
    base = Path(root).expanduser() if root else user_cache_root()
    return base.joinpath(*parts)


def c_compiler() -> list[str] | None:
    """The C compiler command as a list (``$CC`` split like a shell would, else the first of
    `COMPILERS` on the ``PATH``, as its full path); ``None`` when there is none."""
    configured = os.environ.get("CC", "").strip()
    if configured:
        command = shlex.split(configured)
        found = shutil.which(command[0])
        return [found, *command[1:]] if found else None
    for name in COMPILERS:
        found = shutil.which(name)
        if found:
            return [found]
    return None

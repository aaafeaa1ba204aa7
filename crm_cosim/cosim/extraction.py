"""The folders FMUs are extracted into: named after the process that made them, removed by
it, and removed by a later run when that process is gone.

An FMU plant extracts its FMU into ``<temp>/crm-cosim-fmu-<pid>-<random>``
(`extraction_folder`).  The plant deletes it when it terminates, and a finaliser
deletes it when the plant is dropped without terminating (an orchestrator never closed) or
at the interpreter's exit.  A process that is killed (SIGKILL, a crash) runs neither, so
each new folder first removes the stale ones (`remove_stale_folders`): folders of
this pattern owned by this user whose process no longer exists.  A folder whose process
lives (or whose number a new process reuses) is left alone.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import weakref
from pathlib import Path
from typing import Any

PREFIX = "crm-cosim-fmu-"
_OWNED = re.compile(re.escape(PREFIX) + r"(\d+)-")
#: the finaliser of each folder this process made and has not released
_FINALIZERS: dict[str, weakref.finalize] = {}


def _process_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process: it exists
        return True
    except OSError:
        return True
    return True


def remove_stale_folders(root: str | Path | None = None) -> list[Path]:
    """Remove the extraction folders under ``root`` (default: the temporary folder) whose
    process is gone and that belong to this user; returns those removed."""
    removed = []
    base = Path(root or tempfile.gettempdir())
    try:
        entries = list(base.iterdir())
    except OSError:
        return removed
    uid = os.getuid() if hasattr(os, "getuid") else None
    for entry in entries:
        match = _OWNED.match(entry.name)
        if match is None or int(match.group(1)) == os.getpid():
            continue
        try:
            info = entry.lstat()
        except OSError:
            continue
        if not entry.is_dir() or entry.is_symlink() or (uid is not None
                                                        and info.st_uid != uid):
            continue
        if not _process_exists(int(match.group(1))):
            shutil.rmtree(entry, ignore_errors=True)
            removed.append(entry)
    return removed


def extraction_folder(owner: Any) -> str:
    """A new extraction folder of this process, deleted when ``owner`` (the plant) is
    garbage-collected or the interpreter exits, unless `release` ran first; the
    stale folders of processes that are gone are removed first."""
    remove_stale_folders()
    folder = tempfile.mkdtemp(prefix=f"{PREFIX}{os.getpid()}-")
    _FINALIZERS[folder] = weakref.finalize(owner, _remove, folder)
    return folder


def _remove(folder: str) -> None:
    _FINALIZERS.pop(folder, None)
    shutil.rmtree(folder, ignore_errors=True)


def release(folder: str | None) -> None:
    """Delete an extraction folder now (a plant's terminate) and forget its finaliser."""
    if folder:
        finalizer = _FINALIZERS.pop(folder, None)
        if finalizer is not None:
            finalizer.detach()
        shutil.rmtree(folder, ignore_errors=True)

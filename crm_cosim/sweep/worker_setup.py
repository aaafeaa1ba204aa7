"""Preloaded into every worker of the local cluster (Dask's ``preload``).

The local cluster's worker processes share the terminal's process group, so a Ctrl-C
reaches them too; only the sweep itself should decide what a Ctrl-C does (cancel what is
pending, keep what finished), so its workers ignore SIGINT.
"""

from __future__ import annotations

import signal
import threading
from typing import Any


def dask_setup(worker: Any) -> None:
    """Dask's preload hook: ignore SIGINT in this worker process."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

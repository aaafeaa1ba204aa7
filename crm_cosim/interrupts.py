"""How Ctrl-C (SIGINT) reaches a command: a run's `InterruptGate`, and the switch-off
once a command is stopping anyway.  Used by the runner and the CLI (so neither imports the
other for it)."""

from __future__ import annotations

import contextlib
import math
import os
import signal
import threading
import time
from collections.abc import Iterator
from typing import Any


def ignore_further_interrupts() -> None:
    """The command is already stopping: more Ctrl-C presses must not turn the exit into a
    traceback or a death by SIGINT."""
    try:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        pass


#: code where a KeyboardInterrupt must not be raised: an import (it would leave modules
#: half-initialised) and threadpoolctl's ctypes callback (a ctypes callback swallows the
#: exception and prints its traceback: seen when a Ctrl-C hit the fit's BLAS probe)
_UNSAFE_FRAMES = ("<frozen importlib", "threadpoolctl.py")


def _importing(frame: Any) -> bool:
    """Whether the interrupted code is inside an import or a known ctypes callback (see
    ``_UNSAFE_FRAMES``), where the signal must be delivered again a little later."""
    while frame is not None:
        name = frame.f_code.co_filename
        if name.startswith(_UNSAFE_FRAMES[0]) or name.endswith(_UNSAFE_FRAMES[1:]):
            return True
        frame = frame.f_back
    return False


class InterruptGate:
    """How Ctrl-C (SIGINT) reaches a run without ever cutting a log write in half.

    While a phase runs, the first Ctrl-C asks the orchestrator to stop at the next step;
    more presses within ``force_after`` seconds are ignored (the stop is under way, and a
    ``KeyboardInterrupt`` raised inside the recorder could leave a chunk half written);
    a press after that, when the step still has not returned (a hung plant), stops at
    once.  Between phases (a model fit has no step to stop at) a Ctrl-C stops at once,
    except inside `deferred` sections (log writes), where it is raised at their end,
    and inside an import, where the signal is delivered again 50 ms later.
    """

    force_after = 1.0

    def __init__(self) -> None:
        self.orchestrator: Any = None
        self.requested = False
        self._requested_at = math.inf
        self._depth = 0
        self._pending = False

    def on_sigint(self, signum: int, frame: Any) -> None:
        """The SIGINT handler."""
        now = time.monotonic()
        if self.orchestrator is not None and self.orchestrator.phase is not None:
            if not self.requested:
                self.requested, self._requested_at = True, now
                self.orchestrator.request_stop()
                return
            if now - self._requested_at < self.force_after:
                return
        self.requested = True
        if self._depth:
            self._pending = True
            return
        if _importing(frame):
            # inside an import (the fit's first ``import sklearn``) or a ctypes callback:
            # deliver the signal again shortly, once that code has returned
            timer = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
            timer.daemon = True
            timer.start()
            return
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A section that a Ctrl-C does not interrupt; it takes effect at the end."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if not self._depth and self._pending:
            self._pending = False
            raise KeyboardInterrupt

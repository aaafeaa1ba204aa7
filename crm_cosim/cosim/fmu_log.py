"""An FMU's log messages: the `LogCollector` each binding keeps for its error lines,
and the one FMI 2 logger of the process that hands every message to its instance's
collector."""

from __future__ import annotations

import itertools
from typing import Any

#: FMI status codes by name (the same in FMI 2 and 3)
STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


class LogCollector:
    """Keeps an FMU's recent log messages, to name the cause in error lines."""

    def __init__(self) -> None:
        self.messages: list[str] = []
        #: the status of the last message (``None`` before any)
        self.last_status: int | None = None

    def add(self, status: int, category: bytes | None, message: bytes | None) -> None:
        """Keep one message (the last 20 are kept)."""
        self.last_status = status
        text = message.decode("utf-8", "replace") if message else ""
        label = category.decode("utf-8", "replace") if category else ""
        self.messages.append(f"[{STATUS.get(status, status)}{'/' + label if label else ''}]"
                             f" {' '.join(text.split())}")
        del self.messages[:-20]

    def last_error(self) -> str:
        """The last error, fatal or discard message, else the last message, else ``""``."""
        for message in reversed(self.messages):
            if message.startswith(("[error", "[fatal", "[discard")):
                return message
        return self.messages[-1] if self.messages else ""


#: the log collector of each live FMI 2 instance, by the ``componentEnvironment`` it got
_COLLECTORS: dict[int, LogCollector] = {}
_collector_keys = itertools.count(1)
_FMI2_LOGGER: Any = None


def register_fmi2_collector(collector: LogCollector) -> int:
    """Route the FMI 2 messages of the instance that gets the returned
    ``componentEnvironment`` to ``collector``."""
    key = next(_collector_keys)
    _COLLECTORS[key] = collector
    return key


def forget_fmi2_collector(key: int | None) -> None:
    """Stop routing messages to the collector registered as ``key``."""
    _COLLECTORS.pop(key, None)


def fmi2_logger() -> Any:
    """The one FMI 2 logger of this process, which hands each message to its instance's
    collector (by ``componentEnvironment``).

    FMPy's printf proxy (``fmpy.logging.addLoggerProxy``) keeps a single *process-wide*
    pointer to the Python logger it formats for, replaced by every call.  With one logger
    per plant, every FMU's messages went to the plant instantiated last, and once that
    plant was garbage collected the pointer dangled: the next message of any FMU in the
    process (FMPy's default callbacks included) jumped into freed memory.  One logger that
    lives as long as the process, dispatching by environment, is right for every plant;
    messages of instances that are not ours go to FMPy's default printer, as before."""
    global _FMI2_LOGGER
    if _FMI2_LOGGER is None:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE, printLogMessage

        def dispatch(env: Any, instance: bytes, status: int, category: bytes,
                     message: bytes) -> None:
            collector = _COLLECTORS.get(env) if env else None
            if collector is not None:
                collector.add(status, category, message)
            else:
                printLogMessage(env, instance, status, category, message)

        _FMI2_LOGGER = fmi2CallbackLoggerTYPE(dispatch)
    return _FMI2_LOGGER

"""How Ctrl-C reaches a run: a stop at the next step, never a KeyboardInterrupt inside a
log write (a burst of Ctrl-C once left a half-written chunk and a damaged log)."""

from __future__ import annotations

import pytest

from crm_cosim.experiment import InterruptGate


class _Orchestrator:
    def __init__(self) -> None:
        self.phase: str | None = "control"
        self.stops = 0

    def request_stop(self) -> None:
        self.stops += 1


def test_in_a_phase_the_first_press_stops_at_the_next_step_and_a_burst_is_ignored():
    gate, orchestrator = InterruptGate(), _Orchestrator()
    gate.orchestrator = orchestrator
    for _ in range(10):
        gate.on_sigint(2, None)  # none raises
    assert gate.requested and orchestrator.stops == 1


def test_a_press_after_force_after_stops_a_hung_step_at_once(monkeypatch):
    import crm_cosim.experiment as experiment

    clock = {"now": 100.0}
    monkeypatch.setattr(experiment.time, "monotonic", lambda: clock["now"])
    gate, orchestrator = InterruptGate(), _Orchestrator()
    gate.orchestrator = orchestrator
    gate.on_sigint(2, None)
    clock["now"] += gate.force_after / 2
    gate.on_sigint(2, None)
    clock["now"] += gate.force_after
    with pytest.raises(KeyboardInterrupt):
        gate.on_sigint(2, None)


def test_between_phases_a_press_stops_at_once_but_not_inside_a_log_write():
    gate, orchestrator = InterruptGate(), _Orchestrator()
    gate.orchestrator = orchestrator
    orchestrator.phase = None  # e.g. while a model is fitted
    with pytest.raises(KeyboardInterrupt):
        gate.on_sigint(2, None)
    written = []
    with pytest.raises(KeyboardInterrupt):
        with gate.deferred():
            gate.on_sigint(2, None)
            written.append("the whole record")  # the section runs to its end
    assert written == ["the whole record"]
    with gate.deferred():  # nothing pending: nothing raised
        pass


def test_a_press_inside_an_import_is_delivered_again_later(monkeypatch):
    """A KeyboardInterrupt inside ``import sklearn`` (the fit's first import) left modules
    half-initialised: a traceback, or death by SIGINT, instead of exit 130."""
    from types import SimpleNamespace

    import crm_cosim.experiment as experiment

    timers = []

    class Timer:
        def __init__(self, delay, function, args):
            timers.append((delay, function, args))
            self.daemon = False

        def start(self):
            pass

    monkeypatch.setattr(experiment.threading, "Timer", Timer)
    gate, orchestrator = InterruptGate(), _Orchestrator()
    gate.orchestrator = orchestrator
    orchestrator.phase = None
    inner = SimpleNamespace(f_code=SimpleNamespace(co_filename="sklearn/__init__.py"),
                            f_back=SimpleNamespace(
                                f_code=SimpleNamespace(co_filename="<frozen importlib._bootstrap>"),
                                f_back=None))
    gate.on_sigint(2, inner)  # no KeyboardInterrupt now
    assert gate.requested and len(timers) == 1 and timers[0][0] == 0.05
    outside = SimpleNamespace(f_code=SimpleNamespace(co_filename="crm_cosim/model/crm.py"),
                              f_back=None)
    with pytest.raises(KeyboardInterrupt):
        gate.on_sigint(2, outside)  # the re-delivered press, once the import is done

"""The orchestrator: a foreign FMU in closed loop, connections, phases, sample and hold,
observers and the run context, request_stop, and every error case (message asserted,
observers got on_end exactly once)."""

from __future__ import annotations

import math
import zipfile

import numpy as np
import pytest

from crm_cosim.control.excitation import Constant, SignalController, Sine
from crm_cosim.cosim.fmu_plant import open_fmu_plant
from crm_cosim.cosim.orchestrator import Orchestrator
from crm_cosim.cosim.plant import Plant
from crm_cosim.errors import (
    ControllerError,
    FMUError,
    PlantError,
    RunInterrupted,
    UsageError,
)
from crm_cosim.reference import TRAIN_SIGNAL, X0, simulate_lorenz

DT = 0.001


class StateFeedback:
    """u = -k_x x - k_v v on the Van der Pol oscillator, sampled every ``period``."""

    inputs = ("vdp.u",)
    outputs = ("vdp.x", "vdp.v")

    def __init__(self, kx: float, kv: float, period: float | None = None) -> None:
        self.k = np.array([kx, kv])
        self.period = period
        self.samples: list[float] = []

    def start(self, t, context):
        self.context = context

    def __call__(self, t, y):
        self.samples.append(t)
        return np.array([-self.k @ y])


def amplitude(rows: np.ndarray, last: int) -> float:
    return float(np.abs(rows[-last:, 2]).max())


def test_foreign_pythonfmu_fmu_closed_loop(python_fmu, recorder):
    vdp = open_fmu_plant(python_fmu("VanDerPol"), "vdp", parameters={"mu": 1.5})
    assert vdp.input_names == ("u",) and set(vdp.output_names) == {"x", "v"}
    controller = StateFeedback(kx=0.0, kv=3.0, period=0.05)
    with Orchestrator([vdp], 0.01, observers=[recorder]) as orchestrator:
        orchestrator.run_phase("open", 10.0, None)
        orchestrator.run_phase("control", 10.0, controller)
    rows = recorder.array("vdp")  # t, u, x, v  (outputs in FMU order)
    x_col = 2 + vdp.output_names.index("x")
    open_loop = np.abs(rows[500:1000, x_col]).max()
    closed_loop = np.abs(rows[-200:, x_col]).max()
    assert open_loop > 1.8          # the limit cycle of amplitude ~2
    assert closed_loop < 0.05       # damped by the feedback
    # sample and hold: one controller call per 5 steps, input constant in between
    assert len(controller.samples) == 200
    np.testing.assert_allclose(np.diff(controller.samples), 0.05)
    u = rows[1000:, 1]
    assert np.all(u.reshape(-1, 5) == u.reshape(-1, 5)[:, :1])


def test_two_connected_plants_equal_the_single_cascade_model(lorenz_fmi2, recorder):
    """lorenzA.x drives lorenzB.u: B must equal one RK4 run of the 6-state cascade with
    A's output held over each step (the connection's ZOH)."""
    a = open_fmu_plant(lorenz_fmi2, "A")
    b = open_fmu_plant(lorenz_fmi2, "B", parameters={"x0": 1.0, "y0": 1.0, "z0": 1.0})
    with Orchestrator([a, b], DT, connections={"A.x": "B.u"}, observers=[recorder]) as o:
        o.run_phase("cascade", 0.5, SignalController("A.u", TRAIN_SIGNAL))
    t = np.arange(501) * DT
    xa = simulate_lorenz(X0, t, TRAIN_SIGNAL)
    xb = simulate_lorenz(np.ones(3), t, lambda times: np.interp(times, t, xa[:, 0]))
    np.testing.assert_allclose(recorder.array("A")[:, 2:], xa[1:], atol=1e-12)
    np.testing.assert_allclose(recorder.array("B")[:, 1], xa[:-1, 0], atol=1e-12)
    np.testing.assert_allclose(recorder.array("B")[:, 2:], xb[1:], atol=1e-12)


def test_phases_continue_on_the_same_state_and_all_hooks_are_called(lorenz_fmi2, recorder):
    class Publishing(SignalController):
        def start(self, t, context):
            super().start(t, context)
            self.context = context

        def __call__(self, t, y):
            if abs(t - 0.25) < 1e-9:
                self.context.emit_event("warning", "halfway", variable="u")
                self.context.emit_record("/test", {"t": t})
            return super().__call__(t, y)

    plant = open_fmu_plant(lorenz_fmi2, "lorenz")
    with Orchestrator([plant], DT, observers=[recorder]) as orchestrator:
        first = orchestrator.run_phase("train", 0.5, Publishing("u", TRAIN_SIGNAL))
        second = orchestrator.run_phase("test", 0.5, SignalController("lorenz.u",
                                                                     Sine(2.0, 3.0)))
    assert (first.t_start, first.t_end, first.steps) == (0.0, 0.5, 500)
    assert second.t_start == 0.5 and second.t_end == pytest.approx(1.0)
    assert recorder.calls == ["start", "phase_start:train", "phase_end:train",
                              "phase_start:test", "phase_end:test", "end"]
    assert recorder.info.step_size == DT
    assert recorder.info.plants[0].outputs == ("x", "y", "z")
    warning = [e for e in recorder.events if e.level == "warning"][0]
    assert (warning.t, warning.message, warning.source, warning.phase) == \
        (0.25, "halfway", "controller", "train")
    assert warning.details == {"variable": "u"}
    assert recorder.records == [(0.25, "/test", {"t": 0.25})]
    # signals are functions of absolute time; the state carries over between phases
    rows = recorder.array("lorenz")  # t, u, x, y, z
    np.testing.assert_allclose(rows[500:, 1], Sine(2.0, 3.0)(rows[499:-1, 0]), atol=1e-12)
    t = np.arange(1001) * DT
    u = np.where(t < 0.5 - 1e-12, TRAIN_SIGNAL(t), Sine(2.0, 3.0)(t))
    np.testing.assert_allclose(rows[:, 2:], simulate_lorenz(X0, t, lambda _: u)[1:],
                               atol=1e-12)
    assert recorder.ends == [(pytest.approx(1.0), None)]


def test_controller_names_resolve_and_errors_list_what_exists(lorenz_fmi2):
    plant = open_fmu_plant(lorenz_fmi2, "lorenz")
    orchestrator = Orchestrator([plant], DT)
    with pytest.raises(UsageError, match=r"unknown input variable 'q' \(inputs: u\)"):
        orchestrator.run_phase("p", 0.01, SignalController("q", Constant(1.0)))
    with pytest.raises(UsageError, match=r"plant 'lorenz' has no output 'w' "
                                         r"\(has: x, y, z\)"):
        Orchestrator([open_fmu_plant(lorenz_fmi2, "lorenz")], DT, connections={"lorenz.w": "u"})
    orchestrator.close()


# ---- error cases ---------------------------------------------------------------------


def test_fmu_path_errors(tmp_path, lorenz_fmi2):
    with pytest.raises(FMUError, match=r"^FMU not found: .*missing\.fmu$"):
        open_fmu_plant(tmp_path / "missing.fmu")
    text = tmp_path / "text.fmu"
    text.write_text("hello")
    with pytest.raises(FMUError, match=r"text\.fmu is not an FMU: not a zip archive"):
        open_fmu_plant(text)
    empty = tmp_path / "empty.fmu"
    with zipfile.ZipFile(empty, "w") as archive:
        archive.writestr("readme.txt", "no model description")
    with pytest.raises(FMUError, match=r"is not an FMU: no modelDescription.xml"):
        open_fmu_plant(empty)


def test_no_binary_for_this_platform(tmp_path, lorenz_fmi2):
    foreign = tmp_path / "windows-only.fmu"
    with zipfile.ZipFile(lorenz_fmi2) as source, zipfile.ZipFile(foreign, "w") as target:
        for item in source.infolist():
            name = item.filename
            if name.startswith("binaries/"):
                name = "binaries/win64/lorenz.dll"
            target.writestr(name, source.read(item.filename))
    with pytest.raises(FMUError, match=r"windows-only\.fmu has no binary for this platform "
                                       r"\(linux64\); it has: win64, c-code"):
        open_fmu_plant(foreign)


def test_unknown_variable_names_list_the_existing_ones(lorenz_fmi2):
    with pytest.raises(FMUError, match=r"has no input named 'v'; inputs: u$"):
        open_fmu_plant(lorenz_fmi2, inputs=["v"])
    with pytest.raises(FMUError, match=r"has no output named 'w'; outputs: x, y, z$"):
        open_fmu_plant(lorenz_fmi2, outputs=["x", "w"])
    with pytest.raises(FMUError, match=r"no parameter or start value named 'gamma'; "
                                       r"settable: u, sigma, rho, beta, x0, y0, z0, rk4_step"):
        open_fmu_plant(lorenz_fmi2, parameters={"gamma": 1.0})
    with pytest.raises(FMUError, match=r"does not offer kind 'SE'"):
        open_fmu_plant(lorenz_fmi2, kind="SE")


class FixedStepPlant(Plant):
    """A plant that needs a communication step of 0.01."""

    required_step = 0.01

    def __init__(self) -> None:
        self.name, self.input_names, self.output_names = "fixed", (), ("y",)
        self.inputs, self.outputs = np.zeros(0), np.zeros(1)

    def initialize(self, t_start):
        pass

    def step(self, t, h):
        self.outputs[0] = t + h


def test_mismatched_step_sizes(lorenz_fmi2, recorder):
    with pytest.raises(UsageError, match=r"mismatched step sizes: plant 'fixed' needs a "
                                         r"communication step that is a multiple of 0\.01, "
                                         r"the orchestrator's is 0\.001"):
        Orchestrator([FixedStepPlant()], 0.001)
    Orchestrator([FixedStepPlant()], 0.02).close()  # a multiple is fine
    orchestrator = Orchestrator([open_fmu_plant(lorenz_fmi2, "lorenz")], DT, observers=[recorder])
    with pytest.raises(UsageError, match=r"the controller period \(0\.0015\) is not a "
                                         r"positive multiple of the communication step"):
        orchestrator.run_phase("p", 0.1, SignalController("u", Constant(0.0), period=0.0015))
    with pytest.raises(UsageError, match=r"the duration of phase 'p' \(0\.0105\) is not a "
                                         r"positive multiple"):
        orchestrator.run_phase("p", 0.0105, None)
    orchestrator.close()
    assert recorder.calls == ["end"]


def assert_clean_stop(recorder, source, message, variable=None):
    errors = recorder.errors()
    assert len(errors) == 1, recorder.events
    event = errors[0]
    assert event.source == source and message in event.message
    if variable is not None:
        assert event.details["variable"] == variable
    assert recorder.calls[-2:] == [recorder.calls[-2], "end"]
    assert recorder.calls.count("end") == 1
    assert isinstance(recorder.ends[0][1], Exception)
    return event


def test_nan_output_stops_the_run(python_fmu, recorder):
    plant = open_fmu_plant(python_fmu("Blowup"), "blowup")
    with pytest.raises(PlantError) as caught:
        with Orchestrator([plant], 0.01, observers=[recorder]) as orchestrator:
            orchestrator.run_phase("run", 1.0)
    assert str(caught.value) == "plant 'blowup': output 'y' is nan at t=0.05"
    event = assert_clean_stop(recorder, "blowup", "output 'y' is nan", variable="y")
    assert event.t == pytest.approx(0.05) and event.phase == "run"
    assert recorder.calls[-2] == "phase_end:run"
    assert len(recorder.rows["blowup"]) == 4  # the steps before the NaN were observed


def test_fmu_error_status_stops_the_run(lorenz_fmi2, recorder):
    class Huge(SignalController):
        def __call__(self, t, y):
            value = super().__call__(t, y)
            value[0] = 1e308 if t >= 0.1 - 1e-12 else 0.0
            return value

    plant = open_fmu_plant(lorenz_fmi2, "lorenz")
    orchestrator = Orchestrator([plant], 0.01, observers=[recorder])
    with pytest.raises(PlantError) as caught:
        orchestrator.run_phase("run", 1.0, Huge("u", Constant(0.0)))
    message = str(caught.value)
    assert message.startswith("plant 'lorenz': fmi2DoStep returned error at t=0.1: ")
    assert "the state became non-finite between t=0.1 and t=0.11" in message
    event = assert_clean_stop(recorder, "lorenz", "fmi2DoStep returned error")
    assert event.details == {"plant": "lorenz", "variable": None, "call": "fmi2DoStep"}
    assert event.t == pytest.approx(0.1)
    orchestrator.close()  # closing again does not call on_end again
    assert recorder.calls.count("end") == 1


def test_fmu_rejects_a_non_finite_input_by_status(lorenz_fmi3, recorder):
    plant = open_fmu_plant(lorenz_fmi3, "lorenz")
    plant.initialize(0.0)
    plant.inputs[0] = math.nan
    with pytest.raises(PlantError, match=r"plant 'lorenz': fmi3SetFloat64 returned error at "
                                         r"t=0: .*value is not finite"):
        plant.step(0.0, DT)
    plant.terminate()


def test_controller_exception_stops_the_run(lorenz_fmi2, recorder):
    class Broken(SignalController):
        def __call__(self, t, y):
            if t >= 0.005 - 1e-12:
                raise ZeroDivisionError("gain went to zero")
            return super().__call__(t, y)

    plant = open_fmu_plant(lorenz_fmi2, "lorenz")
    with pytest.raises(ControllerError, match=r"^controller raised at t=0\.005: "
                                              r"ZeroDivisionError: gain went to zero$"):
        with Orchestrator([plant], DT, observers=[recorder]) as orchestrator:
            orchestrator.run_phase("run", 0.1, Broken("u", Constant(1.0)))
    assert_clean_stop(recorder, "controller", "ZeroDivisionError")
    assert len(recorder.rows["lorenz"]) == 5


def test_controller_returning_nan_stops_the_run(lorenz_fmi2, recorder):
    plant = open_fmu_plant(lorenz_fmi2, "lorenz")
    with pytest.raises(ControllerError, match=r"controller returned nan for input 'u' at t=0"):
        with Orchestrator([plant], DT, observers=[recorder]) as orchestrator:
            orchestrator.run_phase("run", 0.1, SignalController("u", Constant(math.nan)))
    assert_clean_stop(recorder, "controller", "returned nan", variable="u")


def test_request_stop_ends_with_run_interrupted(lorenz_fmi2, recorder):
    class StopAfter(SignalController):
        def __call__(self, t, y):
            if t >= 0.02 - 1e-12:
                orchestrator.request_stop()
            return super().__call__(t, y)

    orchestrator = Orchestrator([open_fmu_plant(lorenz_fmi2, "lorenz")], DT, observers=[recorder])
    with pytest.raises(RunInterrupted, match=r"run stopped on request at t=0\.021 in phase "
                                             r"'run'") as caught:
        orchestrator.run_phase("run", 1.0, StopAfter("u", Sine(1.0, 3.0)))
    assert caught.value.exit_code == 130
    warnings = [e for e in recorder.events if e.level == "warning"]
    assert len(warnings) == 1 and "stopped on request" in warnings[0].message
    assert recorder.calls[-2:] == ["phase_end:run", "end"]
    assert isinstance(recorder.ends[0][1], RunInterrupted)
    assert len(recorder.rows["lorenz"]) == 21
    with pytest.raises(UsageError, match="the orchestrator is closed"):
        orchestrator.run_phase("again", 0.1)


def test_keyboard_interrupt_in_a_controller_becomes_run_interrupted(lorenz_fmi2, recorder):
    class CtrlC(SignalController):
        def __call__(self, t, y):
            raise KeyboardInterrupt

    with pytest.raises(RunInterrupted, match=r"run interrupted at t=0 in phase 'run'"):
        with Orchestrator([open_fmu_plant(lorenz_fmi2, "lorenz")], DT,
                          observers=[recorder]) as orchestrator:
            orchestrator.run_phase("run", 0.1, CtrlC("u", Constant(0.0)))
    assert recorder.calls.count("end") == 1


def test_on_end_reaches_every_observer_even_if_one_fails(lorenz_fmi2, recorder):
    class FailingEnd(type(recorder)):
        def on_end(self, t, error):
            super().on_end(t, error)
            raise RuntimeError("disk full")

    first = FailingEnd()
    orchestrator = Orchestrator([open_fmu_plant(lorenz_fmi2, "lorenz")], DT,
                                observers=[first, recorder])
    orchestrator.run_phase("run", 0.01)
    with pytest.raises(RuntimeError, match="disk full"):
        orchestrator.close()
    assert first.calls[-1] == "end" and recorder.calls[-1] == "end"


def test_plant_initialisation_failure_still_ends_observers(lorenz_fmi2, recorder):
    plant = open_fmu_plant(lorenz_fmi2, "lorenz", parameters={"rk4_step": 1e-3})
    # a value the FMU refuses at initialisation (the plant refuses it before, as outside
    # the model description's min; the FMU's own refusal is what is tested here)
    setter, reference, _ = plant._start_values["rk4_step"]
    plant._start_values["rk4_step"] = (setter, reference, -1.0)
    with pytest.raises(PlantError, match=r"plant 'lorenz': fmi2SetReal \(setting 'rk4_step'\) "
                                         r"returned error at t=0: .*rk4_step must be > 0"):
        with Orchestrator([plant], DT, observers=[recorder]) as orchestrator:
            orchestrator.run_phase("run", 0.01)
    assert recorder.calls == ["end"]
    assert recorder.errors()[0].source == "lorenz"


def test_signal_controller_blocks_equal_direct_evaluation():
    signal = TRAIN_SIGNAL + Sine(2.0, 7.0)
    for period in (None, 0.005):
        controller = SignalController(["a", "b"], [signal, Constant(2.0)], period=period,
                                      block=64)
        controller.start(0.25, None)
        times = 0.25 + np.arange(300) * (period or 0.001)
        values = np.array([controller(t, np.empty(0)).copy() for t in times])
        np.testing.assert_allclose(values[:, 0], signal(times), atol=1e-12)
        np.testing.assert_allclose(values[:, 1], 2.0)
    # off-grid times (and use without start) are evaluated directly
    assert controller(0.2512345, np.empty(0))[0] == pytest.approx(signal(0.2512345))
    fresh = SignalController("u", signal)
    assert fresh(1.2345, np.empty(0))[0] == pytest.approx(signal(1.2345))
    with pytest.raises(ValueError, match="2 inputs but 1 signals"):
        SignalController(["a", "b"], signal)


def test_trajectory_recorder_keeps_phases_apart(lorenz_fmi2):
    from crm_cosim.cosim import TrajectoryRecorder
    recorder = TrajectoryRecorder(capacity=16)  # forces the blocks to grow
    plant = open_fmu_plant(lorenz_fmi2, "lorenz")
    with Orchestrator([plant], DT, observers=[recorder]) as orchestrator:
        orchestrator.run_phase("train", 0.1, SignalController("u", TRAIN_SIGNAL))
        orchestrator.run_phase("test", 0.05, SignalController("u", Sine(1.0, 2.0)))
    assert recorder.phases == ("train", "test")
    whole = recorder.trajectory("lorenz")
    train, test = recorder.trajectory("lorenz", "train"), recorder.trajectory("lorenz", "test")
    assert whole.t.shape == (150,) and train.t.shape == (100,) and test.t.shape == (50,)
    np.testing.assert_allclose(train.t, (np.arange(100) + 1) * DT)
    np.testing.assert_allclose(test.input("u"), Sine(1.0, 2.0)(test.t - DT), atol=1e-12)
    t = np.arange(101) * DT
    np.testing.assert_allclose(train.Y, simulate_lorenz(X0, t, TRAIN_SIGNAL)[1:], atol=1e-12)
    assert train.output("z")[0] == train.Y[0, 2] and train.output_names == ("x", "y", "z")
    with pytest.raises(KeyError, match="no phase named 'control'"):
        recorder.trajectory("lorenz", "control")


def test_instantiation_failure_names_the_cause(tmp_path, lorenz_fmi2, recorder):
    wrong = tmp_path / "wrong-guid.fmu"
    with zipfile.ZipFile(lorenz_fmi2) as source, zipfile.ZipFile(wrong, "w") as target:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = data.replace(b"{6d4f0b9e-", b"{00000000-")
            target.writestr(item.filename, data)
    with pytest.raises(PlantError, match=r"plant 'lorenz': fmi2Instantiate failed \(.*\): "
                                         r".*GUID '\{00000000-.*' does not match this binary"):
        with Orchestrator([open_fmu_plant(wrong, "lorenz")], DT, observers=[recorder]) as o:
            o.run_phase("run", 0.01)
    assert recorder.calls == ["end"]


def test_parameter_values_are_checked_against_their_type(lorenz_fmi2):
    with pytest.raises(FMUError, match=r"'rho' is a Real variable; 'high' is not a valid "
                                       r"Real value"):
        open_fmu_plant(lorenz_fmi2, parameters={"rho": "high"})


def test_controller_start_failure_and_observer_failure_end_the_run(lorenz_fmi2, recorder):
    class BadStart(SignalController):
        def start(self, t, context):
            raise RuntimeError("no model loaded")

    with pytest.raises(ControllerError, match=r"^controller failed to start phase 'control' "
                                              r"at t=0: RuntimeError: no model loaded$"):
        with Orchestrator([open_fmu_plant(lorenz_fmi2, "lorenz")], DT, observers=[recorder]) as o:
            o.run_phase("control", 0.1, BadStart("u", Constant(0.0)))
    assert recorder.errors()[0].source == "controller"
    assert recorder.calls == ["start", "phase_start:control", "phase_end:control", "end"]

    class BrokenObserver(type(recorder)):
        def on_phase_start(self, name, t, duration):
            raise OSError("disk full")

    broken = BrokenObserver()
    with pytest.raises(OSError, match="disk full"):
        Orchestrator([open_fmu_plant(lorenz_fmi2, "lorenz")], DT, observers=[broken]).run_phase(
            "p", 0.01)
    assert broken.calls[-1] == "end" and broken.calls.count("end") == 1

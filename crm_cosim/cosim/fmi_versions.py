"""The FMI versions' bindings: `FMI2Binding` and `FMI3Binding` (their calls,
their type tables, their Co-Simulation step closures), and `binding_class`, which
picks one by a model description's version.  What they share is
`FMIBinding`."""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Callable
from typing import Any, ClassVar

from crm_cosim.cosim.fmi_binding import DISCARD, ERROR, FMIBinding
from crm_cosim.cosim.fmi_values import SignalLayout, ValueBlock, ValueType
from crm_cosim.cosim.fmu_log import (
    fmi2_logger,
    forget_fmi2_collector,
    register_fmi2_collector,
)
from crm_cosim.errors import PlantError

_FMI2_LAST_SUCCESSFUL_TIME, _FMI2_TERMINATED = 2, 3  # fmi2StatusKind values


class FMI2Binding(FMIBinding):
    """FMI 2.0 through FMPy's ``FMU2Slave``/``FMU2Model``."""

    TYPES: ClassVar[dict[str, ValueType]] = {
        "Real": ValueType("Real", ctypes.c_double, "fmi2SetReal", "fmi2GetReal", False),
        "Integer": ValueType("Integer", ctypes.c_int, "fmi2SetInteger", "fmi2GetInteger",
                             False, "integer"),
        "Enumeration": ValueType("Enumeration", ctypes.c_int, "fmi2SetInteger",
                                 "fmi2GetInteger", False, "integer"),
        # fmi2Boolean is an int
        "Boolean": ValueType("Boolean", ctypes.c_int, "fmi2SetBoolean", "fmi2GetBoolean",
                             False, "boolean"),
    }
    REAL = "Real"
    STATE_CALLS = ("getFMUstate", "setFMUstate", "freeFMUstate", "serializeFMUstate",
                   "deSerializeFMUstate")

    def _instantiate(self, common: dict[str, Any], t: float) -> None:
        from fmpy.fmi2 import (
            FMU2Model,
            FMU2Slave,
            fmi2CallbackAllocateMemoryTYPE,
            fmi2CallbackFreeMemoryTYPE,
            fmi2CallbackFunctions,
        )
        from fmpy.fmi2 import calloc as fmi_calloc
        from fmpy.fmi2 import free as fmi_free

        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2_logger()
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmi_calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmi_free)
        self._log_key = register_fmi2_collector(self.log)
        callbacks.componentEnvironment = self._log_key
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(callbacks))  # formats printf-style messages
        except Exception:  # the proxy is a convenience; raw messages still arrive
            pass
        self._callbacks = callbacks
        self.fmu = self._open(FMU2Slave if self.kind == "cs" else FMU2Model, common)
        self.guard("fmi2Instantiate", t, self.fmu.instantiate, False, callbacks)

    def _set_up(self, t: float) -> None:
        self.guard("fmi2SetupExperiment", t, self.fmu.setupExperiment, None, t)

    def initialize(self, t_start: float) -> None:
        """Enter and exit initialisation mode (the experiment was set up at load)."""
        self.guard("fmi2EnterInitializationMode", t_start, self.fmu.enterInitializationMode)
        self.guard("fmi2ExitInitializationMode", t_start, self.fmu.exitInitializationMode)

    def _do_step(self, outputs: SignalLayout) -> Callable[[float, float], None]:
        component, do_step, problem = self._component, self._dll.fmi2DoStep, \
            self._fmi2_problem(outputs)

        def step(t: float, h: float) -> None:
            status = do_step(component, t, h, 1)
            if status > 1:
                raise problem(status, t)
        return step

    def _fmi2_problem(self, outputs: SignalLayout) -> Callable[[int, float], BaseException]:
        fail = self.fail

        def problem(status: int, t: float) -> BaseException:
            ended = self._fmi2_terminated_at(t) if status == DISCARD else None
            return fail("fmi2DoStep", status, t) if ended is None \
                else self._terminated(outputs, ended)
        return problem

    def _real_step(self, inputs: ValueBlock, outputs: ValueBlock, layout: SignalLayout
                   ) -> Callable[[float, float], None]:
        """fmi2SetReal, fmi2DoStep, fmi2GetReal on pre-bound buffers (see the base)."""
        component, set_real, get_real = self._component, inputs.raw_set, outputs.raw_get
        do_step = self._dll.fmi2DoStep
        in_vr, in_c, n_in = inputs.references, inputs.buffer, inputs.n
        out_vr, out_c, n_out = outputs.references, outputs.buffer, outputs.n
        fail, problem = self.fail, self._fmi2_problem(layout)

        def step(t: float, h: float) -> None:
            if n_in:
                status = set_real(component, in_vr, n_in, in_c)
                if status > 1:
                    raise fail("fmi2SetReal", status, t)
            status = do_step(component, t, h, 1)
            if status > 1:
                raise problem(status, t)
            if n_out:
                status = get_real(component, out_vr, n_out, out_c)
                if status > 1:
                    raise fail("fmi2GetReal", status, t + h)
        return step

    def _fmi2_terminated_at(self, t: float) -> float | None:
        """After a discarded step from ``t``: when ``fmi2Terminated``, the last successful
        time (else ``t``); else ``None`` (the discard stays an error).  A discard whose
        last log message is an error or fatal one stays an error too: the FMU failed
        (PythonFMU, for one, reports every refused step as terminated)."""
        if (self.log.last_status or 0) >= ERROR:
            return None
        with contextlib.suppress(Exception):  # an FMU that cannot say did not terminate
            if self.fmu.getBooleanStatus(_FMI2_TERMINATED):
                with contextlib.suppress(Exception):
                    return float(self.fmu.getRealStatus(_FMI2_LAST_SUCCESSFUL_TIME))
                return t
        return None

    def _free_instance(self, fmu: Any) -> None:
        fmu.fmi2FreeInstance(fmu.component)

    def _forget_collector(self) -> None:
        forget_fmi2_collector(getattr(self, "_log_key", None))

    def _derivatives_call(self) -> Any:
        return self.fmu.getDerivatives

    def update_discrete_states(self, t: float) -> tuple[bool, bool, bool, bool, float]:
        """``fmi2NewDiscreteStates`` (see the base)."""
        needs_update, terminate, _, values_changed, next_defined, next_time = self.guard(
            "updateDiscreteStates", t, self.fmu.newDiscreteStates)
        return needs_update, terminate, values_changed, next_defined, next_time


class FMI3Binding(FMIBinding):
    """FMI 3.0 through FMPy's ``FMU3Slave``/``FMU3Model``."""

    TYPES: ClassVar[dict[str, ValueType]] = {
        "Float64": ValueType("Float64", ctypes.c_double, "fmi3SetFloat64", "fmi3GetFloat64",
                             True),
        "Float32": ValueType("Float32", ctypes.c_float, "fmi3SetFloat32", "fmi3GetFloat32",
                             True),
        **{name: ValueType(name, ctype, f"fmi3Set{name}", f"fmi3Get{name}", True, "integer")
           for name, ctype in (("Int8", ctypes.c_int8), ("UInt8", ctypes.c_uint8),
                               ("Int16", ctypes.c_int16), ("UInt16", ctypes.c_uint16),
                               ("Int32", ctypes.c_int32), ("UInt32", ctypes.c_uint32),
                               ("Int64", ctypes.c_int64), ("UInt64", ctypes.c_uint64))},
        "Enumeration": ValueType("Enumeration", ctypes.c_int64, "fmi3SetInt64",
                                 "fmi3GetInt64", True, "integer"),
        "Boolean": ValueType("Boolean", ctypes.c_bool, "fmi3SetBoolean", "fmi3GetBoolean",
                             True, "boolean"),
    }
    REAL = "Float64"
    STATE_CALLS = ("getFMUState", "setFMUState", "freeFMUState", "serializeFMUState",
                   "deserializeFMUState")

    def _instantiate(self, common: dict[str, Any], t: float) -> None:
        from fmpy.fmi3 import FMU3Model, FMU3Slave

        collector = self.log

        def log3(env: Any, status: int, category: bytes, message: bytes) -> None:
            collector.add(status, category, message)

        if self.kind == "cs":
            self.fmu = self._open(FMU3Slave, common)
            self.guard("fmi3InstantiateCoSimulation", t, self.fmu.instantiate,
                       False, False, False, False, log3)
        else:
            self.fmu = self._open(FMU3Model, common)
            self.guard("fmi3InstantiateModelExchange", t, self.fmu.instantiate,
                       False, False, log3)

    def initialize(self, t_start: float) -> None:
        """Enter initialisation mode at ``t_start`` and exit it."""
        self.guard("fmi3EnterInitializationMode", t_start, self.fmu.enterInitializationMode,
                   None, t_start)
        self.guard("fmi3ExitInitializationMode", t_start, self.fmu.exitInitializationMode)

    def _step_call(self, outputs: SignalLayout
                   ) -> tuple[Any, tuple[Any, ...], Any, Callable[[int, float], BaseException]]:
        """fmi3DoStep, its output flags (by reference), the terminate and early-return
        flags, and the error or signal of a step that did not end as asked."""
        fail = self.fail
        event_needed, terminate = ctypes.c_bool(False), ctypes.c_bool(False)
        early, last_time = ctypes.c_bool(False), ctypes.c_double(0.0)
        refs = (ctypes.byref(event_needed), ctypes.byref(terminate), ctypes.byref(early),
                ctypes.byref(last_time))
        self._step_flags = (event_needed, terminate, early, last_time)  # alive as the step

        def problem(status: int, t: float) -> BaseException:
            if status > 1:
                return fail("fmi3DoStep", status, t)
            if terminate.value:
                return self._terminated(outputs, last_time.value)
            return PlantError(f"plant {self.name!r}: fmi3DoStep returned early at "
                              f"t={last_time.value:.6g}")
        return self._dll.fmi3DoStep, refs, (terminate, early), problem

    def _do_step(self, outputs: SignalLayout) -> Callable[[float, float], None]:
        component = self._component
        do_step, refs, (terminate, early), problem = self._step_call(outputs)

        def step(t: float, h: float) -> None:
            status = do_step(component, t, h, True, *refs)
            if status > 1 or terminate.value or early.value:
                raise problem(status, t)
        return step

    def _real_step(self, inputs: ValueBlock, outputs: ValueBlock, layout: SignalLayout
                   ) -> Callable[[float, float], None]:
        """fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64 on pre-bound buffers; a step whose
        FMU asks to terminate raises `PlantTerminated`, one
        that ends early otherwise is an error (see the base)."""
        component, set_real, get_real = self._component, inputs.raw_set, outputs.raw_get
        in_vr, in_c, n_in, nv_in = (inputs.references, inputs.buffer, inputs.n_references,
                                    inputs.n)
        out_vr, out_c, n_out, nv_out = (outputs.references, outputs.buffer,
                                        outputs.n_references, outputs.n)
        fail = self.fail
        do_step, refs, (terminate, early), problem = self._step_call(layout)

        def step(t: float, h: float) -> None:
            if n_in:
                status = set_real(component, in_vr, n_in, in_c, nv_in)
                if status > 1:
                    raise fail("fmi3SetFloat64", status, t)
            status = do_step(component, t, h, True, *refs)
            if status > 1 or terminate.value or early.value:
                raise problem(status, t)
            if n_out:
                status = get_real(component, out_vr, n_out, out_c, nv_out)
                if status > 1:
                    raise fail("fmi3GetFloat64", status, t + h)
        return step

    def _free_instance(self, fmu: Any) -> None:
        fmu.fmi3FreeInstance(fmu.component)

    def enter_configuration_mode(self, t: float) -> None:
        """``fmi3EnterConfigurationMode``."""
        self.guard("fmi3EnterConfigurationMode", t, self.fmu.enterConfigurationMode)

    def exit_configuration_mode(self, t: float) -> None:
        """``fmi3ExitConfigurationMode``."""
        self.guard("fmi3ExitConfigurationMode", t, self.fmu.exitConfigurationMode)

    def state_counts(self, t: float) -> tuple[int, int]:
        """The FMU's own counts (its structural parameters may have changed them): the
        model description's are those of the parameters' start values."""
        return (int(self.guard("fmi3GetNumberOfContinuousStates", t,
                               self.fmu.getNumberOfContinuousStates)),
                int(self.guard("fmi3GetNumberOfEventIndicators", t,
                               self.fmu.getNumberOfEventIndicators)))

    def _derivatives_call(self) -> Any:
        return self.fmu.getContinuousStateDerivatives

    def update_discrete_states(self, t: float) -> tuple[bool, bool, bool, bool, float]:
        """``fmi3UpdateDiscreteStates`` (see the base)."""
        needs_update, terminate, _, values_changed, next_defined, next_time = self.guard(
            "updateDiscreteStates", t, self.fmu.updateDiscreteStates)
        return needs_update, terminate, values_changed, next_defined, next_time


def binding_class(fmi_version: str) -> type[FMIBinding]:
    """The binding of an FMI version (``"2.0"``, ``"3.0"``)."""
    return FMI3Binding if str(fmi_version).startswith("3") else FMI2Binding

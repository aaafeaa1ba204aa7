"""One FMU instance through FMPy, per FMI version: `FMI2Binding`, `FMI3Binding`.

A binding loads an FMU's library, instantiates it (collecting its log messages for error
lines), sets start values, initialises it, binds the raw ctypes calls of the per-step path to
a plant's buffers, and frees it.  Every FMI call that can fail goes through
`FMIBinding.guard`, or on the per-step path through a status check, so that a failure is
one [`PlantError`][crm_cosim.errors.PlantError] line naming the call, its status, the time and the
FMU's last message.  The two versions differ in their calls only; the plants
(`crm_cosim.cosim.fmu_plant`) do not know which one they hold.

Values travel in `ValueBlock` objects, one per FMI type;
each binding has a table of the types it exchanges (`FMIBinding.TYPES`: the type's
ctypes type and its FMI set/get functions); today Real (FMI 2) and Float64 (FMI 3), the
types `crm_cosim.cosim.fmi` lets a plant exchange.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar

from crm_cosim.cosim.fmi_values import ValueBlock, ValueType
from crm_cosim.cosim.fmu_log import (
    STATUS,
    LogCollector,
    fmi2_logger,
    forget_fmi2_collector,
    register_fmi2_collector,
)
from crm_cosim.cosim.integrators import RawCalls
from crm_cosim.cosim.plant import FMU_TERMINATION, PlantTerminated
from crm_cosim.cosim.pythonfmu import release_pythonfmu_runtime
from crm_cosim.errors import FMUError, PlantError

_DISCARD, _ERROR, _FATAL = 2, 3, 4
_FMI2_LAST_SUCCESSFUL_TIME, _FMI2_TERMINATED = 2, 3  # fmi2StatusKind values

#: FMUs that returned fatal: FMI forbids any further call (not even freeInstance), and
#: unloading their library can crash the interpreter later (e.g. pythonfmu FMUs whose
#: objects outlive the library), so they stay loaded until the process exits.
_ABANDONED: list[Any] = []


class FMIBinding:
    """One FMU instance through FMPy (the version's calls are the subclasses').

    Made before the FMU is loaded (its `ValueBlock` objects exist from the start);
    `load` loads and instantiates, `initialize` initialises, `bind`
    pre-binds the raw calls, `release` frees everything.  ``kind`` is ``"cs"`` or
    ``"me"``; ``name`` the plant's (the instance name and the error lines').
    """

    #: the FMI types this binding exchanges, by their model-description name
    TYPES: ClassVar[dict[str, ValueType]]
    #: the floating-point type of a plant's ``inputs`` and ``outputs``
    REAL: ClassVar[str]
    #: FMPy's name of the checked floating-point setter (before initialisation)
    SET_REAL: ClassVar[str]
    #: FMPy's names of get, set, free, serialize and deserialize FMU state
    STATE_CALLS: ClassVar[tuple[str, str, str, str, str]]

    def __init__(self, path: Path, description: Any, kind: str, name: str) -> None:
        self.path = path
        self.description = description
        self.kind = kind
        self.name = name
        self.log = LogCollector()
        self.fmu: Any = None
        self.worst_status = 0
        # PythonFMU's library needs its runtime released before exit (see pythonfmu.py)
        self.from_pythonfmu = str(description.generationTool or "").startswith("PythonFMU")
        self._component: Any = None
        self._dll: Any = None

    @classmethod
    def block(cls, references: Sequence[int], type_name: str | None = None) -> ValueBlock:
        """A `ValueBlock` of ``type_name`` (default: the floating-point type)."""
        return ValueBlock(cls.TYPES[type_name or cls.REAL], references)

    # -- errors ------------------------------------------------------------------------

    def fail(self, call: str, status: int | str, t: float) -> PlantError:
        """The error line of FMI call ``call`` that returned ``status`` at ``t``."""
        status_text = STATUS.get(status, status) if isinstance(status, int) else status
        if isinstance(status, int):
            self.worst_status = max(self.worst_status, status)
        cause = self.log.last_error()
        error = PlantError(f"plant {self.name!r}: {call} returned {status_text} at t={t:.6g}"
                           + (f": {cause}" if cause else ""))
        error.call = call.split(" ")[0]  # read by the orchestrator for the error event
        return error

    def guard(self, call: str, t: float, function: Any, *args: Any) -> Any:
        """``function(*args)`` (an FMPy call), its failure as `fail`'s line."""
        from fmpy.fmi1 import FMICallException

        try:
            return function(*args)
        except FMICallException as error:
            where = f"{error.function} ({call})" if call.startswith("setting") \
                else error.function
            raise self.fail(where, error.status, t) from None
        except Exception as error:
            if "Instantiate" not in call:
                raise
            # FMPy raises a plain Exception when the instantiate call returns NULL
            cause = self.log.last_error()
            raise PlantError(f"plant {self.name!r}: {call} failed ({error})"
                             + (f": {cause}" if cause else "")) from None

    def _terminated(self, outputs: ValueBlock, t: float) -> PlantTerminated:
        """The signal of an FMU that asked to terminate at ``t``, ``outputs`` read there."""
        if outputs.n:
            with contextlib.suppress(PlantError):  # else they keep their last values
                self.read(outputs, t)
        return PlantTerminated(self.name, t, FMU_TERMINATION)

    def last_message(self) -> str:
        """The FMU's last error message (else its last message, else ``""``)."""
        return self.log.last_error()

    # -- life cycle --------------------------------------------------------------------

    def load(self, unzip_dir: str, t_start: float) -> None:
        """Load the library from the extracted FMU, instantiate it and switch on its
        problem log categories (FMI 2: and set up the experiment at ``t_start``)."""
        md = self.description
        interface = md.coSimulation if self.kind == "cs" else md.modelExchange
        common = dict(guid=md.guid, unzipDirectory=unzip_dir,
                      modelIdentifier=interface.modelIdentifier, instanceName=self.name)
        self._instantiate(common, t_start)
        if not self.fmu.component:
            raise self.fail("instantiate", "no instance", t_start)
        self._enable_problem_logging(t_start)
        self._set_up(t_start)

    def _instantiate(self, common: dict[str, Any], t: float) -> None:
        raise NotImplementedError

    def _set_up(self, t: float) -> None:
        """What comes between instantiation and start values (FMI 2: setupExperiment)."""

    def _open(self, fmu_class: Any, common: dict[str, Any]) -> Any:
        """Load the FMU's shared library (FMPy raises a plain Exception when it cannot)."""
        work_dir = os.getcwd()
        try:
            return fmu_class(**common)
        except Exception as error:
            raise FMUError(f"FMU {self.path}: cannot load its binary: "
                           f"{' '.join(str(error).split())}") from None
        finally:
            # FMPy changes into the binary's folder to load it and, when loading fails,
            # stays there (a folder deleted next): relative paths, and every process
            # started later (a plant's worker), would then start from nowhere
            os.chdir(work_dir)

    def _enable_problem_logging(self, t: float) -> None:
        """Switch on the FMU's warning/discard/error/fatal log categories, if it declares
        them: some FMUs (pythonfmu's) drop every message while logging is off, so the
        reason for a failed call would be lost from the error line."""
        wanted = [c.name for c in (self.description.logCategories or [])
                  if any(word in c.name.lower() for word in
                         ("warning", "discard", "error", "fatal"))]
        if wanted:
            self.guard(f"fmi{self.description.fmiVersion[0]}SetDebugLogging", t,
                       self.fmu.setDebugLogging, True, wanted)

    def set_start_value(self, key: str, setter: str, reference: int, value: Any,
                        t: float) -> None:
        """Set parameter or start value ``key`` through FMPy's ``setter``."""
        self.guard(f"setting {key!r}", t, getattr(self.fmu, setter), [reference], [value])

    def set_reals_checked(self, block: ValueBlock, t: float) -> None:
        """Write ``block``'s values through FMPy's checked setter (before initialisation,
        where a failure must name FMPy's call)."""
        self.guard(self.SET_REAL, t, getattr(self.fmu, self.SET_REAL),
                   list(block.references), [float(x) for x in block.values])

    def initialize(self, t_start: float) -> None:
        """Enter and exit initialisation mode at ``t_start``."""
        raise NotImplementedError

    def bind(self, *blocks: ValueBlock) -> None:
        """Pre-bind the raw ctypes calls of the per-step path (FMPy set their argtypes)
        to the instance and to each block."""
        self._dll = self.fmu.dll
        self._component = self.fmu.component
        for block in blocks:
            block.raw_set = getattr(self._dll, block.type.setter)
            block.raw_get = getattr(self._dll, block.type.getter)

    def write(self, block: ValueBlock, t: float) -> None:
        """Set the FMU's variables of ``block`` to its values."""
        status = block.raw_set(self._component, block.references, block.n, block.buffer,
                               *block.tail)
        if status > 1:
            raise self.fail(block.type.setter, status, t)

    def read(self, block: ValueBlock, t: float) -> None:
        """Fill ``block``'s values from the FMU."""
        status = block.raw_get(self._component, block.references, block.n, block.buffer,
                               *block.tail)
        if status > 1:
            raise self.fail(block.type.getter, status, t)

    def co_simulation_step(self, inputs: ValueBlock, outputs: ValueBlock
                           ) -> Callable[[float, float], None]:
        """The Co-Simulation step (set inputs, do step, get outputs) as a closure over the
        pre-bound calls and buffers: the hot path, no allocation, no attribute lookups."""
        raise NotImplementedError

    def release(self) -> None:
        """Terminate and free the instance and unload its library (after a fatal status:
        leave it loaded, as FMI requires).  Idempotent."""
        fmu, self.fmu = self.fmu, None
        self._component = None
        if fmu is None:
            return
        if self.worst_status >= _FATAL:
            _ABANDONED.append(fmu)
            if self.from_pythonfmu:
                # no FMI call is allowed, but PythonFMU's runtime must still be released
                # before its library's exit handlers run, or they write into freed memory
                # ("free(): corrupted unsorted chunks", exit 134, seen in a clean CI run)
                atexit.register(release_pythonfmu_runtime, fmu.dll)
            return
        try:
            if getattr(fmu, "component", None):
                if self.worst_status < _ERROR:  # after error only freeInstance is allowed
                    try:
                        fmu.terminate()
                    except Exception:  # freeing is what matters
                        pass
                self._free_instance(fmu)  # FMPy's freeInstance, without its dlclose
            if self.from_pythonfmu:
                release_pythonfmu_runtime(fmu.dll)  # before dlclose: see above
            fmu.freeLibrary()
        except Exception:
            pass
        self._forget_collector()

    def _free_instance(self, fmu: Any) -> None:
        raise NotImplementedError

    def _forget_collector(self) -> None:
        """Stop routing log messages to this instance's collector (FMI 2)."""

    # -- FMU state ---------------------------------------------------------------------

    def _state_call(self, which: int, t: float, *args: Any) -> Any:
        call = self.STATE_CALLS[which]
        return self.guard(call, t, getattr(self.fmu, call), *args)

    def get_state(self, t: float) -> Any:
        """A snapshot of the FMU state (needs ``canGetAndSetFMUstate``)."""
        return self._state_call(0, t)

    def set_state(self, state: Any, t: float) -> None:
        """Restore a snapshot from `get_state`."""
        self._state_call(1, t, state)

    def free_state(self, state: Any, t: float) -> None:
        """Release a snapshot from `get_state`."""
        self._state_call(2, t, state)

    def serialize_state(self, state: Any, t: float) -> bytes:
        """A snapshot's bytes (needs ``canSerializeFMUstate``)."""
        return bytes(self._state_call(3, t, state))

    def deserialize_state(self, data: bytes, t: float) -> Any:
        """A snapshot from the bytes of `serialize_state`."""
        return self._state_call(4, t, bytes(data))

    # -- Model Exchange ----------------------------------------------------------------

    def continuous_calls(self) -> RawCalls:
        """FMPy's calls on the continuous states, derivatives, event indicators, nominals
        and time (each takes a ctypes buffer and its length; raises on an error status)."""
        fmu = self.fmu
        return RawCalls(fmu.getContinuousStates, fmu.setContinuousStates,
                        self._derivatives_call(), fmu.getEventIndicators,
                        fmu.getNominalsOfContinuousStates, fmu.setTime)

    def _derivatives_call(self) -> Any:
        raise NotImplementedError

    def enter_event_mode(self, t: float) -> None:
        """Enter event mode at ``t``."""
        self.guard("enterEventMode", t, self.fmu.enterEventMode)

    def update_discrete_states(self, t: float) -> tuple[bool, bool, bool, bool, float]:
        """One event iteration: (discrete states need update, terminate, continuous states
        changed, next event time defined, next event time)."""
        raise NotImplementedError

    def enter_continuous_time_mode(self, t: float) -> None:
        """Leave event mode at ``t``."""
        self.guard("enterContinuousTimeMode", t, self.fmu.enterContinuousTimeMode)

    def completed_integrator_step(self, t: float) -> tuple[bool, bool]:
        """Tell the FMU an integrator step ended at ``t``: (enter event mode, terminate)."""
        return self.guard("completedIntegratorStep", t, self.fmu.completedIntegratorStep)


class FMI2Binding(FMIBinding):
    """FMI 2.0 through FMPy's ``FMU2Slave``/``FMU2Model``."""

    TYPES: ClassVar[dict[str, ValueType]] = {
        "Real": ValueType("Real", ctypes.c_double, "fmi2SetReal", "fmi2GetReal", False),
    }
    REAL = "Real"
    SET_REAL = "setReal"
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

    def co_simulation_step(self, inputs: ValueBlock, outputs: ValueBlock
                           ) -> Callable[[float, float], None]:
        """fmi2SetReal, fmi2DoStep, fmi2GetReal on pre-bound buffers (see the base)."""
        component, set_real, get_real = self._component, inputs.raw_set, outputs.raw_get
        do_step = self._dll.fmi2DoStep
        in_vr, in_c, n_in = inputs.references, inputs.buffer, inputs.n
        out_vr, out_c, n_out = outputs.references, outputs.buffer, outputs.n
        fail = self.fail

        def problem(status: int, t: float) -> BaseException:
            ended = self._fmi2_terminated_at(t) if status == _DISCARD else None
            return fail("fmi2DoStep", status, t) if ended is None \
                else self._terminated(outputs, ended)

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
        time (else ``t``); else ``None`` (the discard stays an error)."""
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
    }
    REAL = "Float64"
    SET_REAL = "setFloat64"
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

    def co_simulation_step(self, inputs: ValueBlock, outputs: ValueBlock
                           ) -> Callable[[float, float], None]:
        """fmi3SetFloat64, fmi3DoStep, fmi3GetFloat64 on pre-bound buffers; a step whose
        FMU asks to terminate raises `PlantTerminated`, one
        that ends early otherwise is an error (see the base)."""
        component, set_real, get_real = self._component, inputs.raw_set, outputs.raw_get
        do_step = self._dll.fmi3DoStep
        in_vr, in_c, n_in = inputs.references, inputs.buffer, inputs.n
        out_vr, out_c, n_out = outputs.references, outputs.buffer, outputs.n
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

        def step(t: float, h: float) -> None:
            if n_in:
                status = set_real(component, in_vr, n_in, in_c, n_in)
                if status > 1:
                    raise fail("fmi3SetFloat64", status, t)
            status = do_step(component, t, h, True, *refs)
            if status > 1 or terminate.value or early.value:
                raise problem(status, t)
            if n_out:
                status = get_real(component, out_vr, n_out, out_c, n_out)
                if status > 1:
                    raise fail("fmi3GetFloat64", status, t + h)
        return step

    def _free_instance(self, fmu: Any) -> None:
        fmu.fmi3FreeInstance(fmu.component)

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

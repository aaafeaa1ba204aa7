"""An FMU as a plant, through FMPy: FMI 2.0 and 3.0, Co-Simulation and Model Exchange.

A plant owns two float arrays the orchestrator uses directly: :attr:`Plant.inputs` (written
before each step, in the order of :attr:`Plant.input_names`) and :attr:`Plant.outputs`
(filled by :meth:`Plant.initialize` and each :meth:`Plant.step`, in the order of
:attr:`Plant.output_names`).  Both are allocated once; the FMU plant's arrays are views on
the ctypes buffers passed to the FMI calls, so stepping allocates nothing.

Model Exchange FMUs are integrated between communication points with the input held
constant, by one of

* ``integrator="cvode"`` (default): SUNDIALS CVODE (BDF, as shipped with FMPy), relative
  tolerance ``tolerance``, state events located by CVODE's root finding;
* ``integrator="rk4"``: classical fixed-step RK4 with step ``integrator_step`` (default: the
  communication step); event indicators are checked after each RK4 step and an event is
  handled at the end of the step in which an indicator changed sign (no root location).

Time events (``nextEventTime``) end an integration interval exactly in both cases.

With ``isolation="process"`` the FMU is loaded and stepped in a worker process instead
(:mod:`crm_cosim.cosim.isolation`): ``inputs`` and ``outputs`` are then views on the block
of memory it shares with the worker, and a crash, an ``exit()`` or a hang of the FMU is a
:class:`~crm_cosim.errors.PlantError` here, not the end of this process.

Why this module is long: one class binds FMI 2.0 and 3.0, Co-Simulation and Model
Exchange, to one set of ctypes buffers and pre-bound calls (the per-step path allocates
nothing); the ME integrators and the event iteration work on those same buffers.
"""

from __future__ import annotations

import atexit
import ctypes
import itertools
import math
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.cosim import fmi
from crm_cosim.cosim.fmi import missing_binary, read_fmu, start_value_setter
from crm_cosim.cosim.plant import Plant
from crm_cosim.cosim.pythonfmu import forget_python_imports, release_pythonfmu_runtime
from crm_cosim.errors import FMUError, PlantError

_STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


_ERROR, _FATAL = 3, 4

#: seconds an isolated plant's step may take before its worker is killed as hung; far
#: beyond any step of the built-in FMUs (the plate's slowest is a few seconds)
DEFAULT_STEP_TIMEOUT = 300.0


#: FMUs that returned fatal: FMI forbids any further call (not even freeInstance), and
#: unloading their library can crash the interpreter later (e.g. pythonfmu FMUs whose
#: objects outlive the library), so they stay loaded until the process exits.
_ABANDONED: list[Any] = []


class _LogCollector:
    """Keeps the FMU's recent log messages to name the cause in error lines."""

    def __init__(self) -> None:
        self.messages: list[str] = []

    def add(self, status: int, category: bytes | None, message: bytes | None) -> None:
        text = message.decode("utf-8", "replace") if message else ""
        label = category.decode("utf-8", "replace") if category else ""
        self.messages.append(f"[{_STATUS.get(status, status)}{'/' + label if label else ''}]"
                             f" {' '.join(text.split())}")
        del self.messages[:-20]

    def last_error(self) -> str:
        for message in reversed(self.messages):
            if message.startswith(("[error", "[fatal", "[discard")):
                return message
        return self.messages[-1] if self.messages else ""


#: the log collector of each live FMI 2 instance, by the ``componentEnvironment`` it got
_COLLECTORS: dict[int, _LogCollector] = {}
_collector_keys = itertools.count(1)
_FMI2_LOGGER: Any = None


def _register_collector(collector: _LogCollector) -> int:
    key = next(_collector_keys)
    _COLLECTORS[key] = collector
    return key


def _fmi2_logger() -> Any:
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


class FMUPlant(Plant):
    """An FMU (FMI 2.0 or 3.0; Co-Simulation or Model Exchange) as a plant, over FMPy.

    ``inputs``/``outputs`` name the variables the orchestrator drives and reads (default:
    every Real/Float64 input and output).  ``parameters`` sets parameters and start values
    by name before initialisation.  ``kind`` picks ``"CS"`` or ``"ME"`` (default CS when the
    FMU offers it).  For ME, ``integrator`` is ``"cvode"`` or ``"rk4"`` (see the module
    docstring), ``tolerance`` CVODE's relative tolerance, ``integrator_step`` the RK4 step.
    ``isolation`` is ``"none"`` (load the FMU into this process) or ``"process"`` (a
    worker process per plant; a step that takes longer than ``step_timeout`` seconds,
    ``None`` for no limit, kills it).
    Unknown names and missing binaries raise :class:`~crm_cosim.errors.FMUError`; failing
    FMI calls during a run raise :class:`~crm_cosim.errors.PlantError`, and so do the
    crash, exit or hang of an isolated FMU.
    """

    def __init__(self, path: str | Path, name: str | None = None, *,
                 inputs: Sequence[str] | None = None, outputs: Sequence[str] | None = None,
                 parameters: Mapping[str, Any] | None = None, kind: str | None = None,
                 integrator: str = "cvode", tolerance: float = 1e-10,
                 integrator_step: float | None = None, isolation: str = "none",
                 step_timeout: float | None = DEFAULT_STEP_TIMEOUT) -> None:
        self.path, self._md = read_fmu(path)
        md = self._md
        self.fmi_version = str(md.fmiVersion)
        self._fmi3 = self.fmi_version.startswith("3")
        # PythonFMU's library needs its runtime released before exit (see above)
        self._from_pythonfmu = str(md.generationTool or "").startswith("PythonFMU")
        offered = fmi.kinds(md)
        label = f"FMU {self.path.name}"
        if kind is None:
            kind = "CS" if "CS" in offered else "ME" if "ME" in offered else ""
        self.kind = kind.upper()
        if self.kind not in ("CS", "ME") or self.kind not in offered:
            raise FMUError(f"{label} does not offer kind {kind or '(CS/ME)'!r}; it offers: "
                           f"{', '.join(offered) or 'nothing usable'}")
        interface = md.coSimulation if self.kind == "CS" else md.modelExchange
        problem = missing_binary(self.path, md, self.kind)
        if problem:
            raise FMUError(f"{label} {problem}")
        if integrator not in ("cvode", "rk4"):
            raise FMUError(f"unknown ME integrator {integrator!r}; use 'cvode' or 'rk4'")
        if integrator_step is not None and not integrator_step > 0:
            raise FMUError(f"integrator_step must be > 0, got {integrator_step}")
        if isolation not in ("none", "process"):
            raise FMUError(f"unknown isolation {isolation!r}; use 'none' or 'process'")
        if step_timeout is not None and not step_timeout > 0:
            raise FMUError(f"step_timeout must be > 0 seconds (or None), got {step_timeout}")
        self.isolation = isolation
        self.step_timeout = step_timeout
        self.integrator = integrator
        self.tolerance = float(tolerance)
        self.integrator_step = integrator_step
        self._model_identifier = interface.modelIdentifier
        self.name = name or md.modelName
        self._variables = {v.name: v for v in md.modelVariables}
        version = md.fmiVersion

        def pick(requested: Sequence[str] | None, what: str) -> list[Any]:
            if requested is None:
                return fmi.default_io(md.modelVariables, what, version)
            chosen = []
            for var_name in requested:
                variable = self._variables.get(var_name)
                if variable is None:
                    candidates = [v.name for v in md.modelVariables if v.causality == what]
                    raise FMUError(f"{label} has no {what} named {var_name!r}; {what}s: "
                                   f"{', '.join(candidates) or '(none)'}")
                problem = fmi.io_problem(variable, what, version)
                if problem:
                    raise FMUError(f"{label}: {what} {var_name!r} {problem}")
                chosen.append(variable)
            return chosen

        self._input_vars = pick(inputs, "input")
        self._output_vars = pick(outputs, "output")
        self.input_names = tuple(v.name for v in self._input_vars)
        self.output_names = tuple(v.name for v in self._output_vars)
        self.parameters = dict(parameters or {})
        settable = fmi.settable_names(md.modelVariables)
        for key in self.parameters:
            if key not in settable:
                raise FMUError(f"{label} has no parameter or start value named {key!r}; "
                               f"settable: {', '.join(settable) or '(none)'}")
        self._parameter_calls = {key: self._parameter_call(key, value, label)
                                 for key, value in self.parameters.items()}
        if self.kind == "CS" and interface.canHandleVariableCommunicationStepSize is False:
            step = md.defaultExperiment.stepSize if md.defaultExperiment else None
            self.required_step = float(step) if step else None
        self.description = (f"{md.modelName} (FMI {self.fmi_version} {self.kind}"
                            + (f", {integrator}" if self.kind == "ME" else "")
                            + f") from {self.path.name}")
        n_in, n_out = len(self._input_vars), len(self._output_vars)
        self._channel: Any = None
        if isolation == "process":
            from crm_cosim.cosim.isolation import WorkerChannel

            self._channel = WorkerChannel(self.name, self.path, n_in, n_out, step_timeout)
            self.inputs, self.outputs = self._channel.inputs, self._channel.outputs
            self.description += ", in a worker process"
        else:
            self._in_vr = (ctypes.c_uint32 * n_in)(*[v.valueReference
                                                     for v in self._input_vars])
            self._out_vr = (ctypes.c_uint32 * n_out)(*[v.valueReference
                                                       for v in self._output_vars])
            self._in_c = (ctypes.c_double * max(n_in, 1))()
            self._out_c = (ctypes.c_double * max(n_out, 1))()
            self.inputs = np.ctypeslib.as_array(self._in_c)[:n_in]
            self.outputs = np.ctypeslib.as_array(self._out_c)[:n_out]
        for i, variable in enumerate(self._input_vars):
            self.inputs[i] = float(variable.start) if variable.start is not None else 0.0
        self._n_in, self._n_out = n_in, n_out
        self._fmu: Any = None
        self._unzip_dir: str | None = None
        #: where :meth:`initialize` extracts the FMU (``None``: a fresh temporary folder)
        self.extract_to: str | None = None
        self._log = _LogCollector()
        self._time = 0.0
        self._initialized = False
        self._worst_status = 0

    # -- errors ------------------------------------------------------------------------

    def _fail(self, call: str, status: int | str, t: float) -> PlantError:
        status_text = _STATUS.get(status, status) if isinstance(status, int) else status
        if isinstance(status, int):
            self._worst_status = max(self._worst_status, status)
        cause = self._log.last_error()
        error = PlantError(f"plant {self.name!r}: {call} returned {status_text} at t={t:.6g}"
                           + (f": {cause}" if cause else ""))
        error.call = call.split(" ")[0]  # read by the orchestrator for the error event
        return error

    def _guard(self, call: str, t: float, function: Any, *args: Any) -> Any:
        from fmpy.fmi1 import FMICallException

        try:
            return function(*args)
        except FMICallException as error:
            where = f"{error.function} ({call})" if call.startswith("setting") \
                else error.function
            raise self._fail(where, error.status, t) from None
        except Exception as error:
            if "Instantiate" not in call:
                raise
            # FMPy raises a plain Exception when the instantiate call returns NULL
            cause = self._log.last_error()
            raise PlantError(f"plant {self.name!r}: {call} failed ({error})"
                             + (f": {cause}" if cause else "")) from None

    # -- life cycle --------------------------------------------------------------------

    def initialize(self, t_start: float) -> None:
        """Extract, load and instantiate the FMU, apply the parameters, initialise at
        ``t_start`` and read the initial outputs."""
        from fmpy import extract

        if self._initialized:
            raise PlantError(f"plant {self.name!r} is already initialised")
        if self._channel is not None:
            self._initialize_in_worker(t_start)
            return
        self._unzip_dir = (str(self.path) if self.path.is_dir()
                           else extract(str(self.path), unzipdir=self.extract_to
                                        or tempfile.mkdtemp(prefix="crm-cosim-fmu-")))
        try:
            self._load(t_start)
        except (PlantError, FMUError):
            self.terminate()
            raise
        except OSError as error:
            self.terminate()
            raise FMUError(f"FMU {self.path.name}: cannot load its binary: {error}") from None
        self._initialized = True

    def _initialize_in_worker(self, t_start: float) -> None:
        """Start the worker and have it build and initialise the in-process plant (it
        extracts into a folder made here, so that it goes even when the worker crashes)."""
        if not self.path.is_dir():
            self._unzip_dir = tempfile.mkdtemp(prefix="crm-cosim-fmu-")
        spec = dict(path=str(self.path.resolve()), name=self.name, inputs=list(self.input_names),
                    outputs=list(self.output_names), parameters=self.parameters,
                    kind=self.kind, integrator=self.integrator, tolerance=self.tolerance,
                    integrator_step=self.integrator_step)
        self.step = self._channel.step  # shadows the generic method
        self._initialized = True
        self._channel.start(spec, self.inputs.tolist(), self._unzip_dir, t_start)

    @property
    def worker_pid(self) -> int | None:
        """The process id of an isolated plant's worker (``None`` in-process, or before
        :meth:`initialize`)."""
        return self._channel.pid if self._channel is not None else None

    def _load(self, t_start: float) -> None:
        md = self._md
        common = dict(guid=md.guid, unzipDirectory=self._unzip_dir,
                      modelIdentifier=self._model_identifier, instanceName=self.name)
        collector = self._log
        if self._fmi3:
            from fmpy.fmi3 import FMU3Model, FMU3Slave

            def log3(env: Any, status: int, category: bytes, message: bytes) -> None:
                collector.add(status, category, message)

            if self.kind == "CS":
                self._fmu = self._open(FMU3Slave, common)
                self._guard("fmi3InstantiateCoSimulation", t_start, self._fmu.instantiate,
                            False, False, False, False, log3)
            else:
                self._fmu = self._open(FMU3Model, common)
                self._guard("fmi3InstantiateModelExchange", t_start, self._fmu.instantiate,
                            False, False, log3)
        else:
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
            callbacks.logger = _fmi2_logger()
            callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmi_calloc)
            callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmi_free)
            self._log_key = _register_collector(collector)
            callbacks.componentEnvironment = self._log_key
            try:
                from fmpy.logging import addLoggerProxy

                addLoggerProxy(ctypes.byref(callbacks))  # formats printf-style messages
            except Exception:  # the proxy is a convenience; raw messages still arrive
                pass
            self._callbacks = callbacks
            self._fmu = self._open(FMU2Slave if self.kind == "CS" else FMU2Model, common)
            self._guard("fmi2Instantiate", t_start, self._fmu.instantiate, False, callbacks)
        if not self._fmu.component:
            raise self._fail("instantiate", "no instance", t_start)
        self._enable_problem_logging(t_start)
        fmu = self._fmu
        if not self._fmi3:
            self._guard("fmi2SetupExperiment", t_start, fmu.setupExperiment, None, t_start)
        self._apply_parameters(t_start)
        if self._n_in:
            self._set_inputs_checked(t_start)
        if self._fmi3:
            self._guard("fmi3EnterInitializationMode", t_start, fmu.enterInitializationMode,
                        None, t_start)
            self._guard("fmi3ExitInitializationMode", t_start, fmu.exitInitializationMode)
        else:
            self._guard("fmi2EnterInitializationMode", t_start, fmu.enterInitializationMode)
            self._guard("fmi2ExitInitializationMode", t_start, fmu.exitInitializationMode)
        self._time = t_start
        self._bind_raw_calls()
        if self.kind == "ME":
            self._me_setup(t_start)
        else:
            self.step = self._make_fast_cs_step()  # shadows the generic method
        self._read_outputs(t_start)

    def _enable_problem_logging(self, t: float) -> None:
        """Switch on the FMU's warning/discard/error/fatal log categories, if it declares
        them: some FMUs (pythonfmu's) drop every message while logging is off, so the
        reason for a failed call would be lost from the error line."""
        wanted = [c.name for c in (self._md.logCategories or [])
                  if any(word in c.name.lower() for word in
                         ("warning", "discard", "error", "fatal"))]
        if wanted:
            self._guard("fmi2SetDebugLogging" if not self._fmi3 else "fmi3SetDebugLogging",
                        t, self._fmu.setDebugLogging, True, wanted)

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

    def _parameter_call(self, key: str, value: Any, label: str) -> tuple[str, list[Any]]:
        """The FMPy setter and converted value for parameter/start value ``key``."""
        kind = self._variables[key].type
        try:
            setter, converted = start_value_setter(kind, value, self._fmi3)
        except (TypeError, ValueError):
            raise FMUError(f"{label}: {key!r} is a {kind} variable; {value!r} is not a "
                           f"valid {kind} value") from None
        return setter, [converted]

    def _apply_parameters(self, t: float) -> None:
        fmu = self._fmu
        for key, (setter, values) in self._parameter_calls.items():
            vr = [self._variables[key].valueReference]
            self._guard(f"setting {key!r}", t, getattr(fmu, setter), vr, values)

    def _bind_raw_calls(self) -> None:
        """Pre-bind the ctypes functions of the hot path (FMPy already set their argtypes)."""
        dll = self._fmu.dll
        component = self._fmu.component
        self._component = component
        # fmi3Set/GetFloat64 take the number of values twice (variables, values); FMI 2 once
        self._in_tail = (self._n_in,) if self._fmi3 else ()
        self._out_tail = (self._n_out,) if self._fmi3 else ()
        if self._fmi3:
            self._raw_set = dll.fmi3SetFloat64
            self._raw_get = dll.fmi3GetFloat64
            if self.kind == "CS":
                self._raw_do_step = dll.fmi3DoStep
                self._event_needed = ctypes.c_bool(False)
                self._terminate = ctypes.c_bool(False)
                self._early_return = ctypes.c_bool(False)
                self._last_time = ctypes.c_double(0.0)
                self._step_refs = (ctypes.byref(self._event_needed),
                                   ctypes.byref(self._terminate),
                                   ctypes.byref(self._early_return),
                                   ctypes.byref(self._last_time))
        else:
            self._raw_set = dll.fmi2SetReal
            self._raw_get = dll.fmi2GetReal
            if self.kind == "CS":
                self._raw_do_step = dll.fmi2DoStep

    def _set_inputs_checked(self, t: float) -> None:
        setter = "setFloat64" if self._fmi3 else "setReal"
        vrs = [v.valueReference for v in self._input_vars]
        self._guard(setter, t, getattr(self._fmu, setter), vrs, [float(x) for x in self.inputs])

    def _read_outputs(self, t: float) -> None:
        if not self._n_out:
            return
        status = self._raw_get(self._component, self._out_vr, self._n_out, self._out_c,
                               *self._out_tail)
        if status > 1:
            raise self._fail("fmi3GetFloat64" if self._fmi3 else "fmi2GetReal", status, t)

    def _write_inputs(self, t: float) -> None:
        status = self._raw_set(self._component, self._in_vr, self._n_in, self._in_c,
                               *self._in_tail)
        if status > 1:
            raise self._fail("fmi3SetFloat64" if self._fmi3 else "fmi2SetReal", status, t)

    def _make_fast_cs_step(self) -> Any:
        """The Co-Simulation step as a closure over pre-bound ctypes calls and buffers
        (the hot path: three foreign calls, no allocation, no attribute lookups)."""
        component, set_real, get_real = self._component, self._raw_set, self._raw_get
        do_step = self._raw_do_step
        in_vr, in_c, n_in = self._in_vr, self._in_c, self._n_in
        out_vr, out_c, n_out = self._out_vr, self._out_c, self._n_out
        fail = self._fail

        if self._fmi3:
            refs = self._step_refs
            terminate, early = self._terminate, self._early_return

            def step(t: float, h: float) -> None:
                if n_in:
                    status = set_real(component, in_vr, n_in, in_c, n_in)
                    if status > 1:
                        raise fail("fmi3SetFloat64", status, t)
                status = do_step(component, t, h, True, *refs)
                if status > 1 or terminate.value or early.value:
                    self._fmi3_step_problem(status, t)
                if n_out:
                    status = get_real(component, out_vr, n_out, out_c, n_out)
                    if status > 1:
                        raise fail("fmi3GetFloat64", status, t + h)
        else:
            def step(t: float, h: float) -> None:
                if n_in:
                    status = set_real(component, in_vr, n_in, in_c)
                    if status > 1:
                        raise fail("fmi2SetReal", status, t)
                status = do_step(component, t, h, 1)
                if status > 1:
                    raise fail("fmi2DoStep", status, t)
                if n_out:
                    status = get_real(component, out_vr, n_out, out_c)
                    if status > 1:
                        raise fail("fmi2GetReal", status, t + h)
        return step

    def _fmi3_step_problem(self, status: int, t: float) -> None:
        if status > 1:
            raise self._fail("fmi3DoStep", status, t)
        if self._terminate.value:
            raise PlantError(f"plant {self.name!r}: the FMU requested termination at "
                             f"t={self._last_time.value:.6g}")
        raise PlantError(f"plant {self.name!r}: fmi3DoStep returned early at "
                         f"t={self._last_time.value:.6g}")

    def step(self, t: float, h: float) -> None:
        """One communication step from ``t`` with the current :attr:`inputs` held.

        This method is the Model Exchange step (integrate to ``t + h``); a Co-Simulation
        plant replaces it at initialisation by the closure of :meth:`_make_fast_cs_step`.
        """
        if self._fmu is None:
            raise PlantError(f"plant {self.name!r} is not initialised (or already terminated)")
        if self._n_in:
            self._write_inputs(t)
        if self._solver is not None and self._n_in and \
                not np.array_equal(self.inputs, self._held):
            # CVODE integrates past the output time internally: restart it so that the new
            # input values act exactly from t on
            self._held[:] = self.inputs
            self._solver.reset(t)
        self._me_integrate(t, t + h)
        self._time = t + h
        if self._n_out:
            self._read_outputs(t + h)

    def terminate(self) -> None:
        """Terminate and free the FMU instance and delete its extracted files (an isolated
        plant: stop its worker, killing it if it does not stop)."""
        if self._channel is not None:
            self.__dict__.pop("step", None)
            self._channel.close()
            if self._unzip_dir:
                shutil.rmtree(self._unzip_dir, ignore_errors=True)
            self._unzip_dir = None
            self._initialized = False
            return
        fmu, self._fmu = self._fmu, None
        self.__dict__.pop("step", None)  # the fast step must never outlive the instance
        if fmu is not None and self._worst_status >= _FATAL:
            _ABANDONED.append(fmu)
            if self._from_pythonfmu:
                # no FMI call is allowed, but PythonFMU's runtime must still be released
                # before its library's exit handlers run, or they write into freed memory
                # ("free(): corrupted unsorted chunks", exit 134, seen in a clean CI run)
                atexit.register(release_pythonfmu_runtime, fmu.dll)
        elif fmu is not None:
            try:
                if getattr(fmu, "component", None):
                    if self._worst_status < _ERROR:  # after error only freeInstance is allowed
                        try:
                            fmu.terminate()
                        except Exception:  # freeing is what matters
                            pass
                    free = fmu.fmi3FreeInstance if self._fmi3 else fmu.fmi2FreeInstance
                    free(fmu.component)  # FMPy's freeInstance, without its dlclose
                if self._from_pythonfmu:
                    release_pythonfmu_runtime(fmu.dll)  # before dlclose: see above
                fmu.freeLibrary()
            except Exception:
                pass
        if fmu is not None and self._worst_status < _FATAL:
            _COLLECTORS.pop(getattr(self, "_log_key", None), None)
        if self._unzip_dir and not self.path.is_dir():
            if self._from_pythonfmu:
                forget_python_imports(self._unzip_dir)  # its files go now: see the function
            shutil.rmtree(self._unzip_dir, ignore_errors=True)
        self._unzip_dir = None
        self._initialized = False

    # -- FMU state (for look-ahead by controllers) --------------------------------------

    def get_state(self) -> Any:
        """Snapshot of the FMU state (needs ``canGetAndSetFMUstate``); free with
        :meth:`free_state`.  Opaque (an isolated plant's is a number its worker knows)."""
        if self._channel is not None:
            return self._channel.call("get_state", t=self._channel.time)
        getter = self._fmu.getFMUState if self._fmi3 else self._fmu.getFMUstate
        return self._guard("getFMUstate", self._time, getter)

    def set_state(self, state: Any, t: float) -> None:
        """Restore a snapshot taken at time ``t`` (ME integrators are restarted)."""
        if self._channel is not None:
            self._channel.call("set_state", state, t, t=t)
            self._channel.time = t
            return
        setter = self._fmu.setFMUState if self._fmi3 else self._fmu.setFMUstate
        self._guard("setFMUstate", t, setter, state)
        self._time = t
        if self.kind == "ME":
            self._fmu.getContinuousStates(self._x_c, self._nx)
            if self._solver is not None:
                self._solver.reset(t)
        self._read_outputs(t)

    def free_state(self, state: Any) -> None:
        """Release a snapshot from :meth:`get_state`."""
        if self._channel is not None:
            self._channel.call("free_state", state, t=self._channel.time)
            return
        freer = self._fmu.freeFMUState if self._fmi3 else self._fmu.freeFMUstate
        self._guard("freeFMUstate", self._time, freer, state)

    def serialize_state(self, state: Any) -> bytes:
        """A snapshot from :meth:`get_state` as bytes (needs ``canSerializeFMUstate``):
        it can be kept, sent elsewhere and restored with :meth:`deserialize_state`."""
        if self._channel is not None:
            return self._channel.call("serialize_state", state, t=self._channel.time)
        serialize = (self._fmu.serializeFMUState if self._fmi3
                     else self._fmu.serializeFMUstate)
        return bytes(self._guard("serializeFMUstate", self._time, serialize, state))

    def deserialize_state(self, data: bytes) -> Any:
        """A snapshot (as from :meth:`get_state`) from the bytes of
        :meth:`serialize_state`; restore it with :meth:`set_state`, free it with
        :meth:`free_state`."""
        if self._channel is not None:
            return self._channel.call("deserialize_state", bytes(data), t=self._channel.time)
        deserialize = (self._fmu.deserializeFMUState if self._fmi3
                       else self._fmu.deSerializeFMUstate)
        return self._guard("deSerializeFMUstate", self._time, deserialize, bytes(data))

    # -- Model Exchange ----------------------------------------------------------------

    def _me_setup(self, t: float) -> None:
        fmu = self._fmu
        md = self._md
        self._nx = md.numberOfContinuousStates
        self._nz = md.numberOfEventIndicators
        self._x_c = (ctypes.c_double * max(self._nx, 1))()
        self._dx_c = (ctypes.c_double * max(self._nx, 1))()
        self._z_c = (ctypes.c_double * max(self._nz, 1))()
        self._x = np.ctypeslib.as_array(self._x_c)[: self._nx]
        self._dx = np.ctypeslib.as_array(self._dx_c)[: self._nx]
        self._z = np.ctypeslib.as_array(self._z_c)[: self._nz]
        self._next_event = math.inf
        self._me_event_iteration(t, initial=True)
        if self._nx:
            self._guard("getContinuousStates", t, fmu.getContinuousStates, self._x_c, self._nx)
        if self._nz:
            self._guard("getEventIndicators", t, fmu.getEventIndicators, self._z_c, self._nz)
        self._solver = None
        self._held = self.inputs.copy()
        if self.integrator == "cvode":
            from fmpy.sundials import CVodeSolver

            class _HeldInput:
                def apply(self, time: float) -> None:  # inputs are held over the interval
                    pass

            derivatives = (fmu.getContinuousStateDerivatives if self._fmi3
                           else fmu.getDerivatives)
            self._solver = CVodeSolver(
                nx=self._nx, nz=self._nz, get_x=fmu.getContinuousStates,
                set_x=fmu.setContinuousStates, get_dx=derivatives,
                get_z=fmu.getEventIndicators, get_nominals=fmu.getNominalsOfContinuousStates,
                set_time=fmu.setTime, input=_HeldInput(), startTime=t,
                relativeTolerance=self.tolerance, maxNumSteps=100000)

    def _me_event_iteration(self, t: float, initial: bool = False) -> None:
        """Event mode: iterate discrete states, then back to continuous-time mode."""
        fmu = self._fmu
        if not initial:
            self._guard("enterEventMode", t, fmu.enterEventMode)
        while True:
            update = fmu.updateDiscreteStates if self._fmi3 else fmu.newDiscreteStates
            (needs_update, terminate, _, values_changed, next_defined,
             next_time) = self._guard("updateDiscreteStates", t, update)
            if terminate:
                raise PlantError(f"plant {self.name!r}: the FMU requested termination at "
                                 f"t={t:.6g}")
            if not needs_update:
                break
        self._next_event = float(next_time) if next_defined else math.inf
        self._guard("enterContinuousTimeMode", t, fmu.enterContinuousTimeMode)
        if not initial and values_changed and self._nx:
            self._guard("getContinuousStates", t, fmu.getContinuousStates, self._x_c, self._nx)
        if not initial and self._nz:  # the sign reference for the next step
            self._guard("getEventIndicators", t, fmu.getEventIndicators, self._z_c, self._nz)

    def _me_integrate(self, t: float, t_end: float) -> None:
        fmu = self._fmu
        eps = 1e-12 * max(1.0, abs(t_end))
        while t < t_end - eps:
            t_next = min(t_end, self._next_event)
            time_event = self._next_event <= t_end + eps
            if self._solver is not None:
                try:
                    state_event, _, t_reached = self._solver.step(t, t_next)
                except RuntimeError as error:
                    cause = self._log.last_error()  # the FMU's reason, when it gave one
                    raise PlantError(f"plant {self.name!r}: CVODE failed between t={t:.6g} "
                                     f"and t={t_next:.6g}: {' '.join(str(error).split())}"
                                     + (f"; the FMU: {cause}" if cause else "")) from None
                t_reached = t_next if not state_event else t_reached
                self._guard("setTime", t_reached, fmu.setTime, t_reached)
            else:
                state_event, t_reached = self._rk4_interval(t, t_next)
            step_event, terminate = self._guard("completedIntegratorStep", t_reached,
                                                fmu.completedIntegratorStep)
            if terminate:
                raise PlantError(f"plant {self.name!r}: the FMU requested termination at "
                                 f"t={t_reached:.6g}")
            at_time_event = time_event and t_reached >= self._next_event - eps
            if state_event or step_event or at_time_event:
                self._me_event_iteration(t_reached)
                if self._solver is not None:
                    self._solver.reset(t_reached)
            t = t_reached

    def _rk4_interval(self, t: float, t_end: float) -> tuple[bool, float]:
        """Fixed-step RK4 from ``t`` to ``t_end``; stops early after a step in which an
        event indicator changed sign.  Returns (state event, time reached)."""
        fmu = self._fmu
        nx = self._nx
        h_max = self.integrator_step or (t_end - t)
        n = max(1, math.ceil((t_end - t) / h_max - 1e-9))
        h = (t_end - t) / n
        derivatives = (fmu.getContinuousStateDerivatives if self._fmi3
                       else fmu.getDerivatives)
        x_c, dx_c = self._x_c, self._dx_c
        x, dx = self._x, self._dx

        def rhs(time: float, state: np.ndarray) -> np.ndarray:
            x[:] = state
            self._guard("setTime", time, fmu.setTime, time)
            self._guard("setContinuousStates", time, fmu.setContinuousStates, x_c, nx)
            self._guard("getDerivatives", time, derivatives, dx_c, nx)
            return dx.copy()

        z_before = self._z.copy()
        for k in range(n):
            t0 = t + k * h
            t1 = t_end if k == n - 1 else t + (k + 1) * h
            if nx:
                x0 = x.copy()
                k1 = rhs(t0, x0)
                k2 = rhs(t0 + 0.5 * h, x0 + 0.5 * h * k1)
                k3 = rhs(t0 + 0.5 * h, x0 + 0.5 * h * k2)
                k4 = rhs(t1, x0 + h * k3)
                x[:] = x0 + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                self._guard("setTime", t1, fmu.setTime, t1)
                self._guard("setContinuousStates", t1, fmu.setContinuousStates, x_c, nx)
            else:
                self._guard("setTime", t1, fmu.setTime, t1)
            if self._nz:
                self._guard("getEventIndicators", t1, fmu.getEventIndicators, self._z_c,
                            self._nz)
                if np.any(np.signbit(self._z) != np.signbit(z_before)):
                    return True, t1
        return False, t_end

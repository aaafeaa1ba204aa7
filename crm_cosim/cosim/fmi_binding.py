"""One FMU instance through FMPy: `FMIBinding`, the part common to the versions'
bindings (`crm_cosim.cosim.fmi_versions`: ``FMI2Binding``, ``FMI3Binding``).

A binding loads an FMU's library, instantiates it (collecting its log messages for error
lines), sets start values, initialises it, binds the raw ctypes calls of the per-step path to
a plant's buffers, and frees it.  Every FMI call that can fail goes through
`FMIBinding.guard`, or on the per-step path through a status check, so that a failure is
one [`PlantError`][crm_cosim.errors.PlantError] line naming the call, its status, the time and the
FMU's last message.  The two versions differ in their calls only; the plants
(`crm_cosim.cosim.fmu_plant`) do not know which one they hold.

Values travel in `ValueBlock` objects, one per FMI type;
each binding has a table of the types it exchanges (`FMIBinding.TYPES`: the type's
ctypes type and its FMI set/get functions): every numeric type of its version.  String and
Binary values travel in a `TextLayout`.
"""

from __future__ import annotations

import atexit
import contextlib
import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, ClassVar

from crm_cosim.cosim.fmi_values import (
    LayoutEntry,
    SignalLayout,
    TextLayout,
    ValueBlock,
    ValueType,
)
from crm_cosim.cosim.fmu_log import STATUS, LogCollector
from crm_cosim.cosim.integrators import RawCalls
from crm_cosim.cosim.plant import FMU_TERMINATION, PlantTerminated
from crm_cosim.cosim.pythonfmu import release_pythonfmu_runtime
from crm_cosim.errors import FMUError, PlantError

DISCARD, ERROR, FATAL = 2, 3, 4  # FMI status codes (the same in FMI 2 and 3)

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

    @classmethod
    def layout(cls, variables: Sequence[tuple[Any, tuple[int, ...]]],
               split_discrete: bool = False) -> SignalLayout:
        """The `SignalLayout` of FMPy ``variables``, each with its shape (``()``
        for a scalar); every type must be one of `TYPES`.  ``split_discrete``:
        discrete-time variables get blocks of their own (Model Exchange inputs, which FMI
        lets a plant set in event mode only)."""
        return SignalLayout([LayoutEntry(v.name, v.valueReference, cls.TYPES[v.type],
                                         tuple(shape),
                                         split_discrete and v.variability == "discrete")
                             for v, shape in variables], cls.TYPES[cls.REAL])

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

    def _terminated(self, outputs: SignalLayout, t: float) -> PlantTerminated:
        """The signal of an FMU that asked to terminate at ``t``, ``outputs`` read there."""
        with contextlib.suppress(PlantError):  # else they keep their last values
            self.read_all(outputs, t)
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
        values = list(value) if isinstance(value, list) else [value]
        self.guard(f"setting {key!r}", t, getattr(self.fmu, setter), [reference], values)

    def initialize(self, t_start: float) -> None:
        """Enter and exit initialisation mode at ``t_start``."""
        raise NotImplementedError

    def bind(self, *layouts: SignalLayout) -> None:
        """Pre-bind the raw ctypes calls of the per-step path (FMPy set their argtypes)
        to the instance and to each block of ``layouts`` (after `load`)."""
        self._dll = self.fmu.dll
        self._component = self.fmu.component
        for block in (b for layout in layouts for b in layout.blocks):
            block.raw_set = getattr(self._dll, block.type.setter)
            block.raw_get = getattr(self._dll, block.type.getter)

    def write(self, block: ValueBlock, t: float) -> None:
        """Set the FMU's variables of ``block`` to its values."""
        if not block.n_references:
            return
        status = block.raw_set(self._component, block.references, block.n_references,
                               block.buffer, *block.tail)
        if status > 1:
            raise self.fail(block.type.setter, status, t)

    def read(self, block: ValueBlock, t: float) -> None:
        """Fill ``block``'s values from the FMU."""
        if not block.n_references:
            return
        status = block.raw_get(self._component, block.references, block.n_references,
                               block.buffer, *block.tail)
        if status > 1:
            raise self.fail(block.type.getter, status, t)

    def read_texts(self, layout: TextLayout, t: float) -> None:
        """Fill ``layout``'s values (String: ``str``, Binary: ``bytes``) from the FMU."""
        for kind, (references, positions) in layout.groups.items():
            values = self.guard(f"fmi{self.description.fmiVersion[0]}Get{kind}", t,
                                getattr(self.fmu, f"get{kind}"), references)
            for position, value in zip(positions, values, strict=True):
                if isinstance(value, bytes) and kind == "String":
                    value = value.decode("utf-8", "replace")
                layout.values[position] = value if value is not None else \
                    ("" if kind == "String" else b"")

    def write_texts(self, layout: TextLayout, t: float) -> None:
        """Set the FMU's String and Binary variables of ``layout`` to its values."""
        for kind, (references, positions) in layout.groups.items():
            values = [layout.values[p] for p in positions]
            values = [str(v) for v in values] if kind == "String" else \
                [bytes(v) for v in values]
            self.guard(f"fmi{self.description.fmiVersion[0]}Set{kind}", t,
                       getattr(self.fmu, f"set{kind}"), references, values)

    def write_all(self, layout: SignalLayout, t: float,
                  blocks: Sequence[ValueBlock] | None = None) -> None:
        """Convert ``layout``'s values and set them (only ``blocks``, if given)."""
        layout.pack(self.name)
        for block in layout.blocks if blocks is None else blocks:
            self.write(block, t)

    def read_all(self, layout: SignalLayout, t: float) -> None:
        """Get every block of ``layout`` and convert them into its values."""
        for block in layout.blocks:
            self.read(block, t)
        layout.unpack()

    def co_simulation_step(self, inputs: SignalLayout, outputs: SignalLayout
                           ) -> Callable[[float, float], None]:
        """The Co-Simulation step (set inputs, do step, get outputs) as a closure over the
        pre-bound calls and buffers: the hot path, no allocation, no attribute lookups.
        Layouts of one 64-bit floating-point block each get the version's own closure
        (`_real_step`); any other the general one (`_typed_step`)."""
        if inputs.direct and outputs.direct:
            empty = self.block([])
            return self._real_step(inputs.blocks[0] if inputs.blocks else empty,
                                   outputs.blocks[0] if outputs.blocks else empty, outputs)
        return self._typed_step(inputs, outputs)

    def _real_step(self, inputs: ValueBlock, outputs: ValueBlock, layout: SignalLayout
                   ) -> Callable[[float, float], None]:
        raise NotImplementedError

    def _do_step(self, outputs: SignalLayout) -> Callable[[float, float], None]:
        """The version's do-step call alone, raising as the version's closure does."""
        raise NotImplementedError

    def _typed_step(self, inputs: SignalLayout, outputs: SignalLayout
                    ) -> Callable[[float, float], None]:
        """The step of plants with variables of several types: convert, set each input
        block, do the step, get each output block, convert."""
        do_step, write, read = self._do_step(outputs), self.write, self.read
        in_blocks, out_blocks, name = tuple(inputs.blocks), tuple(outputs.blocks), self.name
        pack, unpack = inputs.pack, outputs.unpack

        def step(t: float, h: float) -> None:
            pack(name)
            for block in in_blocks:
                write(block, t)
            do_step(t, h)  # a termination raises with the outputs read and converted
            for block in out_blocks:
                read(block, t + h)
            unpack()
        return step

    def release(self) -> None:
        """Terminate and free the instance and unload its library (after a fatal status:
        leave it loaded, as FMI requires).  Idempotent."""
        fmu, self.fmu = self.fmu, None
        self._component = None
        if fmu is None:
            return
        if self.worst_status >= FATAL:
            _ABANDONED.append(fmu)
            if self.from_pythonfmu:
                # no FMI call is allowed, but PythonFMU's runtime must still be released
                # before its library's exit handlers run, or they write into freed memory
                # ("free(): corrupted unsorted chunks", exit 134, seen in a clean CI run)
                atexit.register(release_pythonfmu_runtime, fmu.dll)
            return
        try:
            if getattr(fmu, "component", None):
                if self.worst_status < ERROR:  # after error only freeInstance is allowed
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

    def enter_configuration_mode(self, t: float) -> None:
        """Enter configuration mode (FMI 3: where structural parameters are set)."""
        raise FMUError(f"plant {self.name!r}: FMI {self.description.fmiVersion} has no "
                       "structural parameters")

    def exit_configuration_mode(self, t: float) -> None:
        """Leave configuration mode."""

    def state_counts(self, t: float) -> tuple[int, int]:
        """The numbers of continuous states and event indicators (Model Exchange)."""
        md = self.description
        return int(md.numberOfContinuousStates), int(md.numberOfEventIndicators)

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

"""Integrators of Model Exchange FMUs: the [`Integrator`][crm_cosim.cosim.integrators.Integrator]
base, [`CVode`][crm_cosim.cosim.integrators.CVode], [`RK4`][crm_cosim.cosim.integrators.RK4].

A Model Exchange plant (`ModelExchangePlant`) integrates
its FMU between communication points with the inputs held constant.  It owns the event
handling (time events end an interval exactly, state and step events are iterated in event
mode, ``terminateSimulation`` is honoured) and hands the integration itself to an
[`Integrator`][crm_cosim.cosim.integrators.Integrator]:

* [`CVode`][crm_cosim.cosim.integrators.CVode] (``integrator = "cvode"``): SUNDIALS CVODE (BDF, as
  shipped with FMPy), relative tolerance ``tolerance``, state events located by CVODE's root
  finding;
* [`RK4`][crm_cosim.cosim.integrators.RK4] (``integrator = "rk4"``): classical fixed-step RK4 with
  step ``step`` (default: the interval); event indicators are checked after each RK4 step and an
  event is handled at the end of the step in which an indicator changed sign (no root location).

An integrator of your own subclasses [`Integrator`][crm_cosim.cosim.integrators.Integrator] and
implements [`advance`][crm_cosim.cosim.integrators.Integrator.advance] on the `ContinuousStates` it
is given at [`start`][crm_cosim.cosim.integrators.Integrator.start]; pass it as ``integrator=`` to
[`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] (each plant works on its own deep
copy). An isolated plant pickles it to its worker, so its class must be importable there (defined
in a module, not in ``__main__`` of an interactive session).
"""

from __future__ import annotations

import ctypes
import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any, ClassVar, NamedTuple

import numpy as np

from crm_cosim.errors import FMUError, PlantError


class RawCalls(NamedTuple):
    """FMPy's calls on a Model Exchange instance (each takes a ctypes buffer or pointer
    and its length, except ``set_time``; each raises on an error status)."""

    get_states: Callable[..., Any]
    set_states: Callable[..., Any]
    get_derivatives: Callable[..., Any]
    get_event_indicators: Callable[..., Any]
    get_nominals: Callable[..., Any]
    set_time: Callable[[float], Any]


class ContinuousStates:
    """The continuous-time side of a Model Exchange FMU, as an integrator sees it.

    `x`, `dx` and `z` are NumPy views on the buffers of the continuous
    states, their derivatives and the event indicators (``nx``, ``nx`` and ``nz`` values);
    the methods move values between them and the FMU, each failure a one-line
    [`PlantError`][crm_cosim.errors.PlantError] at `time` (the time last set).  `raw`
    holds FMPy's calls themselves, for integrators that call back from C (CVODE).
    """

    def __init__(self, name: str, nx: int, nz: int, raw: RawCalls,
                 guard: Callable[..., Any], last_message: Callable[[], str]) -> None:
        self.name = name
        self.nx, self.nz = nx, nz
        self.raw = raw
        self._guard = guard
        self._last_message = last_message
        self.x_buffer = (ctypes.c_double * max(nx, 1))()
        self.dx_buffer = (ctypes.c_double * max(nx, 1))()
        self.z_buffer = (ctypes.c_double * max(nz, 1))()
        self.x: np.ndarray = np.ctypeslib.as_array(self.x_buffer)[:nx]
        self.dx: np.ndarray = np.ctypeslib.as_array(self.dx_buffer)[:nx]
        self.z: np.ndarray = np.ctypeslib.as_array(self.z_buffer)[:nz]
        #: the FMU's time, as last set (the time of error lines)
        self.time = 0.0

    def set_time(self, t: float) -> None:
        """Set the FMU's time."""
        self._guard("setTime", t, self.raw.set_time, t)
        self.time = t

    def set_states(self) -> None:
        """Write `x` into the FMU's continuous states."""
        self._guard("setContinuousStates", self.time, self.raw.set_states, self.x_buffer,
                    self.nx)

    def get_states(self) -> None:
        """Read the FMU's continuous states into `x`."""
        self._guard("getContinuousStates", self.time, self.raw.get_states, self.x_buffer,
                    self.nx)

    def derivatives(self) -> None:
        """Read the derivatives at the FMU's time and states into `dx`."""
        self._guard("getDerivatives", self.time, self.raw.get_derivatives, self.dx_buffer,
                    self.nx)

    def event_indicators(self) -> None:
        """Read the event indicators into `z`."""
        self._guard("getEventIndicators", self.time, self.raw.get_event_indicators,
                    self.z_buffer, self.nz)

    def fmu_message(self) -> str:
        """The FMU's last error message (``""`` if none), for an error line."""
        return self._last_message()


class Integrator(ABC):
    """How a Model Exchange FMU is integrated over one interval with its inputs held.

    The plant calls [`start`][crm_cosim.cosim.integrators.Integrator.start] once, after
    initialisation, then [`advance`][crm_cosim.cosim.integrators.Integrator.advance] for each
    interval between communication points and events, and
    [`restart`][crm_cosim.cosim.integrators.Integrator.restart] whenever the states or the inputs
    changed discontinuously (an event, a restored FMU state, a new input value).  ``label`` names it
    in the plant's description.
    """

    label: ClassVar[str] = "custom"

    def start(self, system: ContinuousStates, t: float) -> None:
        """Begin at ``t`` on ``system``, whose `x` holds the
        initial states (the default keeps ``system`` as ``self.system``)."""
        self.system = system

    @abstractmethod
    def advance(self, t: float, t_end: float) -> tuple[bool, float]:
        """Integrate from ``t`` towards ``t_end``, stopping early at a state event; leave
        the FMU at the time reached with its states set.  Returns (state event, time
        reached)."""

    def restart(self, t: float) -> None:  # noqa: B027 - optional, empty by default
        """The states or the inputs changed discontinuously at ``t`` (default: nothing
        to forget)."""


class CVode(Integrator):
    """SUNDIALS CVODE (BDF) as shipped with FMPy: relative tolerance ``tolerance``
    (absolute: ``tolerance`` × the states' nominal values), state events located by its
    root finding, re-initialised at every [`restart`][crm_cosim.cosim.integrators.CVode.restart]
    (CVODE integrates past the output time internally, so a changed input would otherwise act too
    early).

    Args:
        tolerance: relative tolerance (> 0); the absolute tolerance is ``tolerance`` times the
            states' nominal values.
        max_steps: most internal steps CVODE may take to reach one output time.
    """

    label = "cvode"

    def __init__(self, tolerance: float = 1e-10, max_steps: int = 100000) -> None:
        if not tolerance > 0:
            raise FMUError(f"tolerance must be > 0, got {tolerance}")
        self.tolerance = float(tolerance)
        self.max_steps = int(max_steps)
        self._solver: Any = None

    def __repr__(self) -> str:
        return f"CVode(tolerance={self.tolerance:g})"

    def start(self, system: ContinuousStates, t: float) -> None:
        """Create the CVODE solver on FMPy's calls of ``system`` at ``t``."""
        from fmpy.sundials import CVodeSolver

        class _HeldInput:
            def apply(self, time: float) -> None:  # inputs are held over the interval
                pass

        self.system = system
        raw = system.raw
        self._solver = CVodeSolver(
            nx=system.nx, nz=system.nz, get_x=raw.get_states, set_x=raw.set_states,
            get_dx=raw.get_derivatives, get_z=raw.get_event_indicators,
            get_nominals=raw.get_nominals, set_time=raw.set_time, input=_HeldInput(),
            startTime=t, relativeTolerance=self.tolerance, maxNumSteps=self.max_steps)

    def advance(self, t: float, t_end: float) -> tuple[bool, float]:
        """CVODE from ``t`` to ``t_end`` or the first root of an event indicator."""
        system = self.system
        try:
            state_event, _, t_reached = self._solver.step(t, t_end)
        except RuntimeError as error:
            cause = system.fmu_message()  # the FMU's reason, when it gave one
            raise PlantError(f"plant {system.name!r}: CVODE failed between t={t:.6g} "
                             f"and t={t_end:.6g}: {' '.join(str(error).split())}"
                             + (f"; the FMU: {cause}" if cause else "")) from None
        t_reached = t_end if not state_event else t_reached
        system.set_time(t_reached)
        return state_event, t_reached

    def restart(self, t: float) -> None:
        """Re-initialise CVODE at ``t`` from the FMU's states."""
        self._solver.reset(t)


class RK4(Integrator):
    """Classical fixed-step RK4: ``step`` (default ``None``: one step per interval), the
    interval divided into equal steps no longer than ``step``; after each step the event
    indicators are read and the interval ends when one changed sign.

    Args:
        step: the longest step (> 0); ``None``: one step per communication interval.
    """

    label = "rk4"

    def __init__(self, step: float | None = None) -> None:
        if step is not None and not step > 0:
            raise FMUError(f"integrator_step must be > 0, got {step}")
        self.step = step

    def __repr__(self) -> str:
        return f"RK4(step={self.step!r})"

    def steps(self, t: float, t_end: float) -> int:
        """How many equal steps the interval [t, t_end] takes (override for another
        rule)."""
        h_max = self.step or (t_end - t)
        return max(1, math.ceil((t_end - t) / h_max - 1e-9))

    def advance(self, t: float, t_end: float) -> tuple[bool, float]:
        """RK4 steps from ``t`` to ``t_end``, or to the end of the first step in which an
        event indicator changed sign."""
        system = self.system
        n = self.steps(t, t_end)
        h = (t_end - t) / n
        x = system.x
        dx = system.dx

        def rhs(time: float, state: np.ndarray) -> np.ndarray:
            x[:] = state
            system.set_time(time)
            system.set_states()
            system.derivatives()
            return dx.copy()

        z_before = system.z.copy()
        for k in range(n):
            t0 = t + k * h
            t1 = t_end if k == n - 1 else t + (k + 1) * h
            if system.nx:
                x0 = x.copy()
                k1 = rhs(t0, x0)
                k2 = rhs(t0 + 0.5 * h, x0 + 0.5 * h * k1)
                k3 = rhs(t0 + 0.5 * h, x0 + 0.5 * h * k2)
                k4 = rhs(t1, x0 + h * k3)
                x[:] = x0 + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
                system.set_time(t1)
                system.set_states()
            else:
                system.set_time(t1)
            if system.nz:
                system.event_indicators()
                if np.any(np.signbit(system.z) != np.signbit(z_before)):
                    return True, t1
        return False, t_end

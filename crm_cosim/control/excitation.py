"""Excitation signals: pure functions of time, and their adapter to the controller protocol.

Each signal is callable on a scalar or an array of times and returns the input value(s).
Signals add: ``SchroederSweep(...) + Constant(2.0)`` is a signal.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


class Signal:
    """A scalar input signal ``u(t)``; subclasses implement `evaluate`."""

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        """Signal values at the times ``t`` (same shape)."""
        raise NotImplementedError

    def __call__(self, t: float | np.ndarray) -> float | np.ndarray:
        values = self.evaluate(np.asarray(t, dtype=float))
        return float(values) if np.ndim(values) == 0 else values

    def __add__(self, other: Signal) -> Signal:
        return SumSignal((self, other))


@dataclass(frozen=True)
class Constant(Signal):
    """``u(t) = value``."""

    value: float = 0.0

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        return np.full_like(t, self.value, dtype=float)


@dataclass(frozen=True)
class SchroederSweep(Signal):
    """Schroeder-phased harmonic sequence (Schroeder 1970, as in Kaiser et al. 2018).

    ``u(t) = A Σ_{i=1..M} sqrt(2/M) cos(2π i t / P_f + θ_i)``,
    ``θ_i = (2π/M) Σ_{j<=i} j``: M harmonics of the base period ``P_f`` with phases that
    keep the crest factor low.
    """

    period: float = 0.5
    n_harmonics: int = 8
    amplitude: float = 10.0

    def __post_init__(self) -> None:
        if self.period <= 0 or self.n_harmonics < 1:
            raise ValueError("SchroederSweep needs period > 0 and n_harmonics >= 1")

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        m = self.n_harmonics
        i = np.arange(1, m + 1)
        phases = 2.0 * np.pi / m * np.cumsum(i)
        arg = 2.0 * np.pi * np.multiply.outer(t, i) / self.period + phases
        return self.amplitude * np.sqrt(2.0 / m) * np.cos(arg).sum(axis=-1)


@dataclass(frozen=True)
class CubicSine(Signal):
    """``u(t) = (a sin(ω t))**3`` (the Lorenz test signal with a=5, ω=30)."""

    amplitude: float = 5.0
    omega: float = 30.0

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        return (self.amplitude * np.sin(self.omega * t)) ** 3


@dataclass(frozen=True)
class Sine(Signal):
    """``u(t) = a sin(ω t + φ)``."""

    amplitude: float = 1.0
    omega: float = 1.0
    phase: float = 0.0

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        return self.amplitude * np.sin(self.omega * t + self.phase)


@dataclass(frozen=True)
class Chirp(Signal):
    """Linear chirp from ``f0`` to ``f1`` Hz over ``duration`` starting at ``t0``."""

    f0: float = 0.1
    f1: float = 10.0
    duration: float = 10.0
    amplitude: float = 1.0
    t0: float = 0.0

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        tau = np.clip(t - self.t0, 0.0, self.duration)
        k = (self.f1 - self.f0) / self.duration
        return self.amplitude * np.sin(2.0 * np.pi * (self.f0 * tau + 0.5 * k * tau**2))


@dataclass(frozen=True)
class PRBS(Signal):
    """Seeded pseudo-random binary sequence: ±amplitude, switching on a grid of ``hold``."""

    amplitude: float = 1.0
    hold: float = 0.05
    seed: int = 0
    t0: float = 0.0
    _levels: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.hold <= 0:
            raise ValueError("PRBS needs hold > 0")
        object.__setattr__(self, "_levels", np.empty(0))

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        index = np.floor((t - self.t0) / self.hold + 1e-9).astype(int)
        index = np.maximum(index, 0)
        needed = int(index.max(initial=0)) + 1
        if needed > self._levels.size:
            rng = np.random.default_rng(self.seed)
            size = max(needed, 2 * self._levels.size, 1024)
            object.__setattr__(self, "_levels", rng.choice([-1.0, 1.0], size=size))
        return self.amplitude * self._levels[index]


@dataclass(frozen=True)
class SumSignal(Signal):
    """The sum of several signals."""

    terms: Sequence[Signal] = ()

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        total = np.zeros_like(t, dtype=float)
        for term in self.terms:
            total = total + term.evaluate(t)
        return total


#: each signal class by the name a scenario's ``excitation.type`` gives it (the scenario's
#: signal tables have the classes' parameters, by the same names and with the same defaults)
SIGNAL_KINDS: dict[str, type[Signal]] = {
    "schroeder": SchroederSweep, "cubic_sine": CubicSine, "sine": Sine, "chirp": Chirp,
    "prbs": PRBS, "constant": Constant, "sum": SumSignal,
}


class SignalController:
    """Drives plant inputs with excitation signals: the controller-protocol adapter.

    ``inputs`` names the driven inputs (``"plant.var"`` or ``"var"``), ``signals`` gives
    one `Signal` per input (a single signal drives one input).  It reads no
    outputs.  ``period`` is the sampling period (``None``: every communication step).
    The signals are evaluated in vectorised blocks on the sampling grid of the phase, so
    a call costs an index lookup; off-grid times are evaluated directly.
    """

    outputs: tuple[str, ...] = ()

    def __init__(self, inputs: str | Sequence[str], signals: Signal | Sequence[Signal],
                 period: float | None = None, block: int = 4096) -> None:
        self.inputs = (inputs,) if isinstance(inputs, str) else tuple(inputs)
        self.signals = (signals,) if isinstance(signals, Signal) else tuple(signals)
        if len(self.inputs) != len(self.signals):
            raise ValueError(f"SignalController: {len(self.inputs)} inputs but "
                             f"{len(self.signals)} signals")
        if period is not None and not period > 0:
            raise ValueError(f"SignalController: period must be > 0, got {period}")
        self.period = period
        self._block = int(block)
        self._out = np.zeros(len(self.signals))
        self._t0 = 0.0
        self._dt = 0.0
        self._first = 0
        self._values: list[list[float]] = []
        self._started = False

    def start(self, t: float, context: object) -> None:
        """Phase start: the sampling grid begins at ``t`` (spacing ``period``, or the
        spacing of the first two calls when ``period`` is ``None``)."""
        self._t0 = t
        self._dt = float(self.period) if self.period else 0.0
        self._first = 0
        self._values = []
        self._started = True

    def _fill(self, index: int) -> None:
        times = self._t0 + self._dt * np.arange(index, index + self._block)
        self._values = np.column_stack([s.evaluate(times) for s in self.signals]).tolist()
        self._first = index

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """Signal values at ``t`` (a reused array: copy it to keep it)."""
        if not self._started or self._dt == 0.0:
            if not self._started or t == self._t0:  # no grid known yet: evaluate directly
                for j, signal in enumerate(self.signals):
                    self._out[j] = signal.evaluate(np.asarray(t, dtype=float))
                return self._out
            self._dt = t - self._t0  # the second sample fixes the grid spacing
            self._fill(0)
        position = (t - self._t0) / self._dt
        index = int(round(position))
        if abs(position - index) > 1e-6:
            for j, signal in enumerate(self.signals):
                self._out[j] = signal.evaluate(np.asarray(t, dtype=float))
            return self._out
        offset = index - self._first
        if not 0 <= offset < len(self._values):
            self._fill(index)
            offset = 0
        out = self._out
        for j, value in enumerate(self._values[offset]):
            out[j] = value
        return out

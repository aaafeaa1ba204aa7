"""The plant's signals over a controller's windows: what a flow user asks first.

For every recorded output and input of a plant: the mean, the standard deviation, the
dominant frequency (`crm_cosim.control.metrics.dominant_frequency`, the spectral peak, for
a signal that oscillates), the minimum, maximum and final value over time windows (every
step in them: its input and the output at its end), and the change of each output against
a baseline over another set of steps (the unforced run over the same windows, or a phase
such as the plate's unactuated ``baseline``): difference and relative change of the mean,
ratio of the standard deviations and of the frequencies.  A plant with a ``C_mu`` output
(the plate's momentum coefficient) gets its mean like every other output.

One mechanism for the summary of ``crm-cosim run`` and ``replay`` (and so the log's
``/metrics``) and for `crm_cosim.plate.compare`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from crm_cosim.control.metrics import dominant_frequency
from crm_cosim.runner.data import TIME_EPS, PlantArrays, PlantNames

#: the steps of one window: times (T,), outputs (T, n), inputs (T, m)
Samples = tuple[np.ndarray, np.ndarray, np.ndarray]


def window_samples(arrays: PlantArrays, windows: Sequence[tuple[float, float]]
                   ) -> list[Samples]:
    """A plant's steps in each window ``(start, end]``: the output at the end of every
    step of the window, and the input applied over that step (as logged together).  So a
    window counts only what happened in it: an output that is a function of the input
    (the plate's C_mu) is zero over an unactuated phase from its first step on (the
    models' sample rule, the state at ``start`` with the input from ``start`` on, would
    count the previous phase's last output)."""
    t, U, Y = arrays
    parts = []
    for start, end in windows:
        mask = (t > start + TIME_EPS) & (t <= end + TIME_EPS)
        parts.append((t[mask], Y[mask], U[mask]))
    return parts


#: a signal whose standard deviation is at most this fraction of its mean's magnitude is
#: held constant, not oscillating (it has no dominant frequency)
NEAR_CONSTANT = 1e-6

#: periods a window must hold at the spectral peak for the peak to be an oscillation (below,
#: it is a trend or a single swing: the window's lowest frequencies)
MIN_PERIODS = 2.0


def _frequency(parts: Sequence[tuple[np.ndarray, np.ndarray]]) -> float:
    """Dominant frequency over the longest window (windows are not joined: a jump between
    them is not a frequency of the signal); NaN with fewer than two samples, and for a
    signal that does not oscillate in it: constant or nearly (`NEAR_CONSTANT`), or whose
    spectral peak holds fewer than `MIN_PERIODS` periods in the window."""
    t, x = max(parts, key=lambda part: len(part[0]))
    if len(t) < 2:
        return math.nan
    if not x.std() > NEAR_CONSTANT * abs(x.mean()) or not x.std() > 0:
        return math.nan
    dt = float(np.median(np.diff(t)))
    frequency = dominant_frequency(x, dt)
    if frequency * len(t) * dt < MIN_PERIODS:
        return math.nan
    return frequency


def _statistics(parts: Sequence[tuple[np.ndarray, np.ndarray]]) -> dict[str, float]:
    values = np.concatenate([x for _, x in parts])
    if not values.size:
        return {"mean": math.nan, "std": math.nan, "frequency": math.nan, "min": math.nan,
                "max": math.nan, "final": math.nan}
    return {"mean": float(values.mean()), "std": float(values.std()),
            "frequency": _frequency(parts), "min": float(values.min()),
            "max": float(values.max()), "final": float(values[-1])}


def percent_change_is_meaningful(baseline: dict[str, float]) -> bool:
    """Whether a change of the mean reads sensibly in per cent of the baseline's mean: only
    when that mean is far from zero against the baseline's spread (|mean| > std); near zero
    a per cent of it says nothing (+4886 % of a mean of 0.15 on a spread of 8)."""
    figures = _numbers(baseline)
    mean, std = figures.get("mean", math.nan), figures.get("std", math.nan)
    return bool(math.isfinite(mean) and math.isfinite(std) and abs(mean) > std)


def _numbers(figures: dict[str, Any]) -> dict[str, float]:
    """Figures with ``None`` (a NaN as a logged JSON ``null``) read as NaN."""
    return {key: math.nan if value is None else value for key, value in figures.items()}


def signal_statistics(parts: Sequence[Samples], names: PlantNames, plant: str = ""
                      ) -> dict[str, Any]:
    """Mean, standard deviation (population), dominant frequency (per unit of the time
    axis; NaN for a signal that does not oscillate), minimum, maximum and final value of
    every output and input over the windows' steps ``parts`` (`window_samples`).

    Returns ``{"plant", "samples", "duration", "outputs": {name: {"mean", "std",
    "frequency", "min", "max", "final"}}, "inputs": {...}}``; ``duration`` is the time the
    steps span.
    """
    inputs, outputs = names
    duration = 0.0
    for t, _, _ in parts:
        if len(t) > 1:
            duration += float(t[-1] - t[0] + np.median(np.diff(t)))
    return {
        "plant": plant,
        "samples": int(sum(len(t) for t, _, _ in parts)),
        "duration": duration,
        "outputs": {name: _statistics([(t, Y[:, j]) for t, Y, _ in parts])
                    for j, name in enumerate(outputs)},
        "inputs": {name: _statistics([(t, U[:, j]) for t, _, U in parts])
                   for j, name in enumerate(inputs)},
    }


def signal_change(signals: dict[str, Any], baseline: dict[str, Any]) -> dict[str, Any]:
    """Each output's change against ``baseline`` (both from `signal_statistics`):
    ``mean`` (difference), ``mean_percent`` (the difference in per cent of the baseline
    mean's magnitude, 100 (mean/mean_b − 1) for a positive one such as C_L, C_D; NaN for a
    zero baseline mean; the summary prints it only where `percent_change_is_meaningful`),
    ``std_ratio`` (NaN for a zero baseline spread) and ``frequency_ratio`` (NaN unless
    both oscillate)."""
    change = {}
    for name, now in signals.get("outputs", {}).items():
        before = baseline.get("outputs", {}).get(name)
        if before is None:
            continue
        now, before = _numbers(now), _numbers(before)
        change[name] = {
            "mean": now["mean"] - before["mean"],
            "mean_percent": 100.0 * (now["mean"] - before["mean"]) / abs(before["mean"])
            if before["mean"] else math.nan,
            "std_ratio": now["std"] / before["std"] if before["std"] > 0 else math.nan,
            "frequency_ratio": now["frequency"] / before["frequency"]
            if before["frequency"] > 0 else math.nan,
        }
    return change


def compare_with_baseline(figures: dict[str, Any]) -> None:
    """Set ``figures["signals"]["baseline"]`` (what it is compared with) and ``["change"]``
    in a controller's summary figures: against its ``baseline_phase`` entry when the
    scenario names one, else against the unforced run's signals, else nothing.  Called
    by the summary, and by replay after it restores the logged unforced figures."""
    signals = figures.get("signals")
    if not signals:
        return
    phase = figures.get("baseline_phase")
    unforced = (figures.get("unforced") or {}).get("signals")
    if phase and phase.get("signals"):
        signals["baseline"] = f"phase {phase['phase']}"
        signals["change"] = signal_change(signals, phase["signals"])
    elif unforced:
        signals["baseline"] = "unforced"
        signals["change"] = signal_change(signals, unforced)


def baseline_signals(figures: dict[str, Any]) -> dict[str, Any] | None:
    """The signals ``figures["signals"]`` were compared with (see
    `compare_with_baseline`), or ``None``."""
    baseline = (figures.get("signals") or {}).get("baseline")
    if baseline is None:
        return None
    if baseline == "unforced":
        return (figures.get("unforced") or {}).get("signals")
    return (figures.get("baseline_phase") or {}).get("signals")

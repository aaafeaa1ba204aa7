"""The plant's signals over a controller's windows: what a flow user asks first.

For every recorded output and input of a plant: the mean, the standard deviation and the
dominant frequency (`crm_cosim.control.metrics.dominant_frequency`, the spectral
peak) over time windows (every step in them: its input and the output at its end), and
the change of each output against a baseline over another set of steps (the unforced run
over the same windows, or a phase such as the plate's unactuated ``baseline``):
difference and relative change of the mean, ratio of the standard deviations and of the
frequencies.  A plant with a ``C_mu`` output (the plate's momentum coefficient) gets its
mean like every other output.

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


def _frequency(parts: Sequence[tuple[np.ndarray, np.ndarray]]) -> float:
    """Dominant frequency over the longest window (windows are not joined: a jump between
    them is not a frequency of the signal); NaN with fewer than two samples."""
    t, x = max(parts, key=lambda part: len(part[0]))
    if len(t) < 2:
        return math.nan
    return dominant_frequency(x, float(np.median(np.diff(t))))


def _statistics(parts: Sequence[tuple[np.ndarray, np.ndarray]]) -> dict[str, float]:
    values = np.concatenate([x for _, x in parts])
    if not values.size:
        return {"mean": math.nan, "std": math.nan, "frequency": math.nan}
    return {"mean": float(values.mean()), "std": float(values.std()),
            "frequency": _frequency(parts)}


def signal_statistics(parts: Sequence[Samples], names: PlantNames, plant: str = ""
                      ) -> dict[str, Any]:
    """Mean, standard deviation (population) and dominant frequency (per unit of the time
    axis) of every output and input over the windows' steps ``parts``
    (`window_samples`).

    Returns ``{"plant", "samples", "duration", "outputs": {name: {"mean", "std",
    "frequency"}}, "inputs": {...}}``; ``duration`` is the time the steps span.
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
    zero baseline mean), ``std_ratio`` (NaN for a zero baseline spread) and
    ``frequency_ratio`` (NaN for a zero baseline frequency)."""
    change = {}
    for name, now in signals.get("outputs", {}).items():
        before = baseline.get("outputs", {}).get(name)
        if before is None:
            continue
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

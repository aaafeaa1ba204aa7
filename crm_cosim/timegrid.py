"""The one rule for "is a multiple of the step": used by the scenario checks, the
orchestrator (phase durations, controller periods, fixed-step FMUs) and the MPC (a sample
time over a discrete model's step), so that validate and run agree."""

from __future__ import annotations

#: relative tolerance of a ratio that counts as an integer (floating-point durations such
#: as 0.3 / 0.1 are not exact)
GRID_TOLERANCE = 1e-9


def steps_in(value: float, step: float) -> int | None:
    """``value / step`` as a positive integer, or ``None`` when it is not one."""
    if not step > 0:
        return None
    ratio = value / step
    n = round(ratio)
    if n < 1 or abs(ratio - n) > GRID_TOLERANCE * max(1.0, ratio):
        return None
    return int(n)

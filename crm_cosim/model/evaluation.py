"""How well a model predicts: open-loop prediction error and valid prediction time."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

#: At most this many starts for the horizon-ahead error (evenly spaced over the window).
MAX_HORIZON_STARTS = 100


def prediction_metrics(model: Any, t: np.ndarray, X: np.ndarray, U: np.ndarray,
                       tolerance: float = 0.2, horizon: float | None = None
                       ) -> dict[str, Any]:
    """Open-loop prediction of ``model`` from ``X[0]`` under ``U`` against ``X``.

    ``nrmse``: RMS error over the RMS deviation of the data from its mean (1 = no better
    than the mean).  ``mse``: the mean squared error over samples and features, in the
    features' units (the paper's test-phase MSE, Appendix D7).  ``valid_time``: time until
    the error first exceeds ``tolerance`` times that scale (the whole window if it never
    does).

    With a ``horizon`` (a controller's prediction horizon, in the time unit of ``t``)
    shorter than the window, also ``horizon_nrmse``: each feature's error ``horizon``
    ahead of every start in the window (at most `MAX_HORIZON_STARTS`, evenly spaced;
    the measured state and the applied inputs from there), over that feature's standard
    deviation in the window — what an MPC relies on, and less at the mercy of the one
    start ``valid_time`` measures from (1 = no better than the window's mean).
    """
    if len(t) < 2:
        return {"nrmse": math.nan, "mse": math.nan, "valid_time": 0.0, "duration": 0.0}
    predicted = np.asarray(model.predict(X[0], U, t), dtype=float)
    scale = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    error = _capped(np.sqrt(np.sum((predicted - X) ** 2, axis=1)))
    nrmse = float(np.sqrt(np.mean(error ** 2)) / scale) if scale > 0 else math.nan
    mse = float(np.mean(error ** 2) / X.shape[1])
    bad = np.flatnonzero(error > tolerance * scale)
    valid = float((t[bad[0]] if bad.size else t[-1]) - t[0])
    metrics: dict[str, Any] = {"nrmse": nrmse, "mse": mse, "valid_time": valid,
                               "duration": float(t[-1] - t[0])}
    if horizon is not None:
        ahead = horizon_nrmse(model, t, X, U, horizon)
        if ahead is not None:
            metrics.update(horizon=float(horizon), horizon_nrmse=ahead.tolist())
    return metrics


def horizon_nrmse(model: Any, t: np.ndarray, X: np.ndarray, U: np.ndarray,
                  horizon: float) -> np.ndarray | None:
    """Each feature's NRMSE ``horizon`` ahead over the starts of the window (see
    `prediction_metrics`), or ``None`` if the window is not longer than it."""
    steps = int(round(horizon / float(t[1] - t[0])))
    if steps < 1 or steps >= len(t):
        return None
    count = len(t) - steps
    starts = np.unique(np.linspace(0, count - 1, min(count, MAX_HORIZON_STARTS)).astype(int))
    predicted = np.array([np.asarray(model.predict(X[s], U[s:s + steps + 1],
                                                   t[s:s + steps + 1]), dtype=float)[-1]
                          for s in starts])
    error = _capped(np.abs(predicted - X[starts + steps]))
    spread = X.std(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(spread > 0, np.sqrt(np.mean(error ** 2, axis=0)) / spread, np.nan)


def _capped(error: np.ndarray) -> np.ndarray:
    """Errors with a diverged prediction (overflow, NaN) counted as 1e12, so a model that
    blows up scores badly instead of poisoning the mean."""
    return np.where(np.isfinite(error), np.minimum(error, 1e12), 1e12)

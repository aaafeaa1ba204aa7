"""How well a model predicts: open-loop prediction error and valid prediction time."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def prediction_metrics(model: Any, t: np.ndarray, X: np.ndarray, U: np.ndarray,
                       tolerance: float = 0.2) -> dict[str, float]:
    """Open-loop prediction of ``model`` from ``X[0]`` under ``U`` against ``X``.

    ``nrmse``: RMS error over the RMS deviation of the data from its mean (1 = no better
    than the mean).  ``mse``: the mean squared error over samples and features, in the
    features' units (the paper's test-phase MSE, Appendix D7).  ``valid_time``: time until
    the error first exceeds ``tolerance`` times that scale (the whole window if it never
    does).
    """
    if len(t) < 2:
        return {"nrmse": math.nan, "mse": math.nan, "valid_time": 0.0, "duration": 0.0}
    predicted = np.asarray(model.predict(X[0], U, t), dtype=float)
    scale = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    error = np.sqrt(np.sum((predicted - X) ** 2, axis=1))
    error = np.where(np.isfinite(error), error, np.inf)
    nrmse = float(np.sqrt(np.mean(np.minimum(error, 1e12) ** 2)) / scale) if scale > 0 \
        else math.nan
    mse = float(np.mean(np.minimum(error, 1e12) ** 2) / X.shape[1])
    bad = np.flatnonzero(error > tolerance * scale)
    valid = float((t[bad[0]] if bad.size else t[-1]) - t[0])
    return {"nrmse": nrmse, "mse": mse, "valid_time": valid, "duration": float(t[-1] - t[0])}

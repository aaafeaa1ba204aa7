"""How well a plate run's CRM predicts the flow *under its own MPC*, from the run's log.

Usage: ``PYTHONPATH=. python docs/manual/plate/closed_loop_prediction.py \
    logs/plate_high_lift-*.mcap``

For every other sample of the control phase the fitted model is integrated for 0.5 and
1 c/U (the MPC horizon) from the measured state under the jet that was actually applied;
the RMS error per feature is divided by the feature's standard deviation in the baseline
(unactuated) phase.
"""

from __future__ import annotations

import sys

import numpy as np

from crm_cosim.runner.replay import load_replay


def closed_loop_nrmse(path: str, horizons: tuple[int, ...] = (10, 20)) -> dict[int, np.ndarray]:
    """NRMSE (n_features,) of the H-sample-ahead prediction in the control phase, per H."""
    replay = load_replay(path)
    model = replay.models["model"]
    plant = next(iter(replay.data.arrays))
    t, U, Y = replay.data.arrays[plant]
    X, u, ts = Y[:-1, :3], U[1:, 0], t[:-1]  # x(t_k) with the input applied from t_k on
    window = {name: (start, end) for name, start, end in replay.data.phases}
    b0, b1 = (np.searchsorted(ts, v - 1e-9) for v in window["baseline"])
    c0 = np.searchsorted(ts, window["control"][0] - 1e-9)
    scale = X[b0:b1].std(axis=0)
    result = {}
    for H in horizons:
        errors = [model.predict(X[s], u[s:s + H + 1], ts[s:s + H + 1])[H] - X[s + H]
                  for s in range(c0, len(ts) - H, 2)]
        result[H] = np.sqrt(np.nanmean(np.array(errors) ** 2, axis=0)) / scale
    return result


if __name__ == "__main__":
    for log in sys.argv[1:]:
        figures = closed_loop_nrmse(log)
        print(log, "  ".join(f"{H * 0.05:g} c/U: {np.round(v, 2)}" for H, v in figures.items()))

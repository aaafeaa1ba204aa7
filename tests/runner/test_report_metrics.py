"""control_summary on hand-computable arrays: reach, reach-and-stay, the last-2-s mean
distance and Kaiser's J over the active samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crm_cosim.runner.summary import control_summary


def test_control_summary_by_hand():
    t = np.arange(6) * 1.0                       # 0 … 5 s
    X = np.array([[5.0], [0.5], [2.0], [0.2], [0.1], [0.0]])
    U = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    mpc = {"t": t, "target": [{"kind": "PointTarget", "point": [0.0]}] * 6,
           "active": [True] * 6}
    s = control_summary(t, X, U, mpc, Q=1.0, R_u=0.5, R_du=0.25)
    assert s["time_to_target"] == 1.0            # first within 1.0
    assert s["time_to_stay"] == 3.0              # never outside after t = 3
    assert s["final_distance"] == 0.0
    assert s["mean_distance_last_2s"] == pytest.approx((0.2 + 0.1 + 0.0) / 3)
    # errors 25 + 0.25 + 4 + 0.04 + 0.01; R_u 0.5·1; R_du 0.25·(1 + 1)
    assert s["J"] == pytest.approx(29.3 + 0.5 + 0.5)
    assert s["effort"] == 1.0


def test_control_summary_never_stays_when_it_ends_outside():
    t = np.arange(4) * 1.0
    X = np.array([[0.0], [0.0], [0.0], [3.0]])
    mpc = {"t": t, "target": [{"kind": "PointTarget", "point": [0.0]}] * 4}
    s = control_summary(t, X, np.zeros(4), mpc)
    assert s["time_to_target"] == 0.0 and math.isinf(s["time_to_stay"])

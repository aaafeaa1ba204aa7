"""prediction_metrics' horizon-ahead error on hand-computable predictors: a model that knows
the data, one that stays where it starts (persistence), and one that predicts the mean."""

from __future__ import annotations

import numpy as np
import pytest

from crm_cosim.model.evaluation import horizon_nrmse, prediction_metrics

T = np.arange(401) * 0.05  # 20 time units
X = np.column_stack([np.sin(1.5 * T), 2.0 + 0.5 * np.cos(1.5 * T)])
U = np.zeros(len(T))


class Oracle:
    """Predicts the data itself from wherever it starts."""

    def predict(self, x0, U, t):
        start = int(round(t[0] / 0.05))
        return X[start:start + len(t)]


class Persistence:
    def predict(self, x0, U, t):
        return np.tile(x0, (len(t), 1))


class Mean:
    def predict(self, x0, U, t):
        return np.tile(X.mean(axis=0), (len(t), 1))


def test_a_perfect_model_has_no_error_ahead():
    metrics = prediction_metrics(Oracle(), T, X, U, horizon=1.0)
    assert metrics["horizon"] == 1.0
    np.testing.assert_allclose(metrics["horizon_nrmse"], 0.0, atol=1e-12)
    assert metrics["valid_time"] == pytest.approx(20.0)


def test_the_windows_mean_scores_one_and_persistence_its_own_error():
    np.testing.assert_allclose(horizon_nrmse(Mean(), T, X, U, 1.0), 1.0, rtol=0.02)
    # persistence 1 time unit ahead of a sine of frequency 1.5: |x(t + 1) - x(t)| has
    # rms sqrt(2) |sin(0.75)| times the amplitude, over an amplitude / sqrt(2) spread
    expected = 2.0 * abs(np.sin(0.75))
    np.testing.assert_allclose(horizon_nrmse(Persistence(), T, X, U, 1.0), expected,
                               rtol=0.02)


def test_a_horizon_as_long_as_the_window_gives_no_figure():
    assert horizon_nrmse(Oracle(), T[:10], X[:10], U[:10], 1.0) is None
    assert "horizon_nrmse" not in prediction_metrics(Oracle(), T[:10], X[:10], U[:10],
                                                     horizon=1.0)
    assert "horizon_nrmse" not in prediction_metrics(Oracle(), T, X, U)  # no controller


def test_a_diverging_prediction_counts_as_a_huge_error():
    class Diverging:
        def predict(self, x0, U, t):
            out = np.tile(x0, (len(t), 1)).astype(float)
            out[1:] = np.nan
            return out
    assert np.all(horizon_nrmse(Diverging(), T, X, U, 1.0) > 1e6)

"""Fitting a scenario's models on recorded samples: K selection, the fit, cluster analysis,
the test-phase evaluation and the model part of the summary."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from crm_cosim.errors import (
    ModelError,
)
from crm_cosim.model.base import is_cluster_model
from crm_cosim.model.evaluation import prediction_metrics
from crm_cosim.runner.build import build_model
from crm_cosim.runner.data import ModelColumns, RunData
from crm_cosim.scenario import (
    ModelSpec,
)


def fit_model(spec: ModelSpec, seed: int, t: np.ndarray, X: np.ndarray, U: np.ndarray,
              feature_names: Sequence[str], input_names: Sequence[str]) -> Any:
    """Fit a model on samples; ``n_clusters = "auto"`` picks K by the J_i/J_T elbow."""
    if spec.type == "crm" and spec.n_clusters == "auto":
        K = choose_k(X, spec, seed)
        spec = spec.model_copy(update={"n_clusters": K})
    model = build_model(spec, seed)
    kwargs: dict[str, Any] = {"feature_names": list(feature_names),
                              "input_names": list(input_names)}
    try:
        # One BLAS/OpenMP thread: these fits are small (k-means on 10^4 x 3, QR of
        # 10^4 x 528), threads only add contention on a busy machine (measured 30x slower
        # k-means at load 6 on 2 cores), and a fixed thread count keeps refits bit-identical.
        with threadpool_limits(limits=1):
            return model.fit(X, U, t, **kwargs)
    except ModelError:
        raise
    except (ValueError, np.linalg.LinAlgError) as error:
        raise ModelError(f"fitting the {spec.type} model failed: {error}") from None


_last_selection: list[Any] = []  # [X, (k_range, seed, n_init), selection]: one entry


def _cluster_selection(X: np.ndarray, spec: ModelSpec, seed: int, n_init: int) -> Any:
    """J_i/J_T and BIC over the scenario's K range (the model's selection module); the last
    result is kept, so that ``n_clusters = "auto"`` and its logged curve share one run."""
    from crm_cosim.model.selection import cluster_selection

    key = (tuple(spec.k_range), seed, n_init)
    if _last_selection and _last_selection[0] is X and _last_selection[1] == key:
        return _last_selection[2]
    with threadpool_limits(limits=1):
        selection = cluster_selection(X, range(spec.k_range[0], spec.k_range[1] + 1),
                                      random_state=seed, n_init=n_init)
    _last_selection[:] = [X, key, selection]
    return selection


def choose_k(X: np.ndarray, spec: ModelSpec, seed: int) -> int:
    """K by the elbow of the F-test ratio J_i/J_T (k-means with ``n_init`` restarts)."""
    from crm_cosim.model.selection import pick_n_clusters

    return pick_n_clusters(_cluster_selection(X, spec, seed, spec.n_init), rule="elbow")


def k_selection_curve(X: np.ndarray, spec: ModelSpec, seed: int) -> dict[str, list[float]]:
    """The F-test ratio J_i/J_T (and BIC) over the scenario's K range: for
    ``n_clusters = "auto"`` the very curve K was chosen on, else k-means with at most 3
    restarts per K (the curve is for reading)."""
    n_init = spec.n_init if spec.n_clusters == "auto" else min(spec.n_init, 3)
    selection = _cluster_selection(X, spec, seed, n_init)
    return {"K": list(selection.n_clusters), "ratio": list(selection.f_ratio),
            "bic": list(selection.bic)}


def cluster_analysis(model: Any, labels: np.ndarray, dt: float, seed: int = 0
                     ) -> dict[str, Any]:
    """Transition matrix, residence times, betweenness, communities and flippers of a
    cluster model's label sequence (the model's analysis module)."""
    from crm_cosim.model.analysis import analyze_clusters

    K = int(model.centroids_.shape[0])
    return analyze_clusters(np.asarray(labels, dtype=int), K, seed=seed, dt=dt).to_dict()


def model_summary(spec: ModelSpec, model: Any, test: dict[str, Any]) -> dict[str, Any]:
    """Model part of the summary."""
    terms = getattr(model, "library_terms_", None)
    total = getattr(model, "n_library_terms_", None)
    kept = None if terms is None else len(terms)
    if total is None and terms is not None:  # no QR pruning: report the active terms
        total = len(terms)
        coefficients = np.asarray(getattr(model, "coefficients_", np.ones((kept, 1))))
        kept = int(np.count_nonzero(np.any(coefficients != 0, axis=1)))
    return {"type": spec.type,
            "K": model.n_clusters_ if is_cluster_model(model) else None,
            "library_terms": total, "library_terms_kept": kept, "test": test}


def crm_states(model: Any, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Labels, coefficients (T, n, K) and normalised distance to the nearest centroid."""
    return model.state(X)


def evaluate_model(spec: ModelSpec, model: Any, data: RunData, columns: ModelColumns,
                   horizon: float | None = None) -> dict[str, Any]:
    """Prediction error and valid prediction time on each test phase that has run, and
    with a ``horizon`` (the longest of the controllers' using the model) each feature's
    error that far ahead (`prediction_metrics`); ``phase_length`` is the phase's
    duration (the prediction spans one step less: from the first sample to the last)."""
    result = {}
    for phase, start, end in data.phases:
        if phase not in spec.test or end is None:
            continue
        t, X, U = data.model_samples(columns, [(start, end)])
        if len(t) < 2:
            continue
        try:
            result[phase] = prediction_metrics(model, t, X, U, spec.valid_time_tolerance,
                                               horizon)
            result[phase]["phase_length"] = float(end - start)
            if "horizon_nrmse" in result[phase]:
                result[phase]["features"] = list(spec.features)
        except (ModelError, ValueError, FloatingPointError) as error:
            result[phase] = {"nrmse": math.nan, "mse": math.nan, "valid_time": 0.0,
                             "duration": float(t[-1] - t[0]), "error": str(error),
                             "phase_length": float(end - start)}
    return result

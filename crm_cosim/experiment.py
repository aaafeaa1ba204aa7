"""The composition root: scenario → plants + controllers + observers → phases → summary.

:func:`run_scenario` builds the FMU plants, the orchestrator and its observers (MCAP
recorder, sample store, cluster-state writer, progress bars), runs the phases in order,
fits each model right after its last training phase from the recorded samples, runs the
controllers, and returns the summary (also written to the log's ``/metrics``).
``run_command`` / ``validate_command`` are the CLI's entry points.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import importlib
import math
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from crm_cosim import __version__
from crm_cosim.control import excitation
from crm_cosim.cosim.protocols import Observer, RunContext, RunInfo
from crm_cosim.errors import (
    ControllerError,
    CrmCosimError,
    ModelError,
    RunInterrupted,
    ScenarioError,
    error_line,
)
from crm_cosim.recording import MCAPRecorder
from crm_cosim.recording.images import ImageDirectoryRecorder
from crm_cosim.report import control_summary, format_summary, prediction_metrics, solver_summary
from crm_cosim.scenario import (
    ControllerSpec,
    ModelSpec,
    PhaseSpec,
    Scenario,
    check_plant_variables,
    load_scenario,
    resolve_variable,
)

_EPS = 1e-9


# ------------------------------------------------------------------------- signals
def build_signal(spec: Any, seed: int = 0) -> excitation.Signal:
    """An excitation signal from its scenario table."""
    kind = spec.type
    if kind == "schroeder":
        return excitation.SchroederSweep(spec.period, spec.n_harmonics, spec.amplitude)
    if kind == "cubic_sine":
        return excitation.CubicSine(spec.amplitude, spec.omega)
    if kind == "sine":
        return excitation.Sine(spec.amplitude, spec.omega, spec.phase)
    if kind == "chirp":
        return excitation.Chirp(spec.f0, spec.f1, spec.duration, spec.amplitude, spec.t0)
    if kind == "prbs":
        return excitation.PRBS(spec.amplitude, spec.hold,
                               seed if spec.seed is None else spec.seed, spec.t0)
    if kind == "constant":
        return excitation.Constant(spec.value)
    if kind == "sum":
        return excitation.SumSignal(tuple(build_signal(term, seed) for term in spec.terms))
    raise ScenarioError(f"unknown signal type {kind!r}")


class ControllerGroup:
    """Several controllers stepped together (one per plant, e.g. comparing models)."""

    def __init__(self, controllers: Sequence[Any]) -> None:
        self.controllers = list(controllers)
        self.inputs = tuple(n for c in self.controllers for n in c.inputs)
        self.outputs = tuple(n for c in self.controllers for n in c.outputs)
        periods = {c.period for c in self.controllers}
        if len(periods) != 1:
            raise ScenarioError("controllers running in one phase need the same period")
        self.period = periods.pop()
        self._splits = np.cumsum([len(c.outputs) for c in self.controllers])[:-1]

    def start(self, t: float, context: RunContext) -> None:
        """Start every controller."""
        for controller in self.controllers:
            controller.start(t, context)

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        parts = np.split(np.asarray(y, dtype=float), self._splits)
        return np.concatenate([np.asarray(c(t, part), dtype=float).ravel()
                               for c, part in zip(self.controllers, parts, strict=True)])


# ------------------------------------------------------------------------- observers
class SampleStore(Observer):
    """Keeps every step of every plant in growing numpy buffers (the fit reads these)."""

    def __init__(self) -> None:
        self.names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {}
        self._t: dict[str, np.ndarray] = {}
        self._u: dict[str, np.ndarray] = {}
        self._y: dict[str, np.ndarray] = {}
        self.count: dict[str, int] = {}
        self.phases: list[tuple[str, float, float | None]] = []

    def on_start(self, info: RunInfo) -> None:
        for plant in info.plants:
            self.names[plant.name] = (plant.inputs, plant.outputs)
            self._t[plant.name] = np.empty(4096)
            self._u[plant.name] = np.empty((4096, len(plant.inputs)))
            self._y[plant.name] = np.empty((4096, len(plant.outputs)))
            self.count[plant.name] = 0

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self.phases.append((name, t, None))

    def on_phase_end(self, name: str, t: float) -> None:
        if self.phases and self.phases[-1][0] == name:
            self.phases[-1] = (name, self.phases[-1][1], t)

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        k = self.count[plant]
        buffer = self._t[plant]
        if k == buffer.size:
            self._t[plant] = np.resize(buffer, 2 * k)
            self._u[plant] = np.resize(self._u[plant], (2 * k, self._u[plant].shape[1]))
            self._y[plant] = np.resize(self._y[plant], (2 * k, self._y[plant].shape[1]))
        self._t[plant][k] = t
        self._u[plant][k] = inputs
        self._y[plant][k] = outputs
        self.count[plant] = k + 1

    def arrays(self, plant: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``t`` (T,), inputs applied over the step ending at t (T, m), outputs (T, n)."""
        k = self.count[plant]
        return self._t[plant][:k], self._u[plant][:k], self._y[plant][:k]


def samples(t: np.ndarray, U_applied: np.ndarray, Y: np.ndarray, start: float, end: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples of a window ``[start, end)``: times, outputs, and the input applied *from*
    each sample on (zero-order hold), as a model is fitted on ``(x(t_k), u(t_k))``.

    The input from ``t_k`` on is the one recorded with the next step, so the window's last
    sample (at ``end``) is not included.
    """
    mask = (t >= start - _EPS) & (t < end - _EPS)
    index = np.flatnonzero(mask)
    index = index[index + 1 < len(t)]
    return t[index], Y[index], U_applied[index + 1]


def resolve(name: str, store_names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]],
            which: int) -> tuple[str, int]:
    """``plant.var`` or ``var`` → (plant, column index) among inputs (0) or outputs (1)."""
    try:
        return resolve_variable(name, store_names, which)
    except ValueError as error:
        raise ScenarioError(str(error)) from None


@dataclass
class ModelColumns:
    """Where a model's features and inputs live in the plants' arrays."""

    plant: str
    features: list[int]
    inputs: list[int]
    feature_names: list[str]
    input_names: list[str]


def model_columns(spec: ModelSpec, names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]]
                  ) -> ModelColumns:
    """Map a model's variables to one plant's columns (a model reads one plant)."""
    features = [resolve(f, names, 1) for f in spec.features]
    inputs = [resolve(u, names, 0) for u in spec.inputs]
    plants = {p for p, _ in features + inputs}
    if len(plants) != 1:
        raise ScenarioError(f"a model must read one plant, got variables of "
                            f"{', '.join(sorted(plants))}")
    return ModelColumns(plants.pop(), [i for _, i in features], [i for _, i in inputs],
                        [f.split(".", 1)[-1] for f in spec.features],
                        [u.split(".", 1)[-1] for u in spec.inputs])


def model_data(store_arrays: tuple[np.ndarray, np.ndarray, np.ndarray], columns: ModelColumns,
               windows: Sequence[tuple[float, float]]
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``t, X, U`` of the model over consecutive phase windows."""
    t_all, U_all, Y_all = store_arrays
    parts = [samples(t_all, U_all, Y_all, start, end) for start, end in windows]
    t = np.concatenate([p[0] for p in parts])
    X = np.concatenate([p[1][:, columns.features] for p in parts])
    U = np.concatenate([p[2][:, columns.inputs] for p in parts])
    return t, X, U


# ------------------------------------------------------------------------- models
_DECOMPOSITION = {"pinv": "pinv", "inverse_distance": "idw", "knn": "knn", "sparse": "lasso"}


def build_model(spec: ModelSpec, seed: int) -> Any:
    """An unfitted model from its scenario table."""
    if spec.type == "crm":
        from crm_cosim.model import ClusterRegressionModel

        return ClusterRegressionModel(
            n_clusters=10 if spec.n_clusters == "auto" else spec.n_clusters,
            poly_order=spec.order, sparsity=spec.threshold,
            decomposition=_DECOMPOSITION[spec.coefficients], random_state=seed,
            n_init=spec.n_init, optimizer=spec.regression, qr_tol=spec.qr_tolerance)
    try:
        baselines = importlib.import_module("crm_cosim.model.baselines")
    except ImportError:
        raise ModelError(f"model type {spec.type!r} is not available in this installation "
                         "(crm_cosim.model.baselines missing)") from None
    if spec.type == "sindyc":
        cls = baselines.SINDYc
        options = {"poly_order": spec.order, "threshold": spec.threshold,
                   "optimizer": "stlsq" if spec.threshold > 0 else spec.regression}
    else:
        cls = baselines.DMDc
        options = {"rank": spec.rank}
    import inspect

    accepted = inspect.signature(cls).parameters
    return cls(**{k: v for k, v in options.items() if k in accepted})


def fit_model(spec: ModelSpec, seed: int, t: np.ndarray, X: np.ndarray, U: np.ndarray,
              feature_names: Sequence[str], input_names: Sequence[str]) -> Any:
    """Fit a model on samples; ``n_clusters = "auto"`` picks K by the J_i/J_T elbow."""
    if spec.type == "crm" and spec.n_clusters == "auto":
        K = choose_k(X, spec, seed)
        spec = spec.model_copy(update={"n_clusters": K})
    model = build_model(spec, seed)
    kwargs: dict[str, Any] = {"feature_names": list(feature_names),
                              "input_names": list(input_names)}
    if spec.derivative == "central2" and spec.type != "dmdc":
        # 2nd-order central differences (one-sided 2nd order at the ends); "central4" is
        # the models' own default, so nothing is passed for it.
        kwargs["X_dot"] = np.gradient(np.asarray(X, dtype=float), np.asarray(t, dtype=float),
                                      axis=0, edge_order=2)
    try:
        # One BLAS/OpenMP thread: these fits are small (k-means on 10^4 x 3, QR of
        # 10^4 x 528), threads only add contention on a busy machine (measured 30x slower
        # k-means at load 6 on 2 cores), and a fixed thread count keeps refits bit-identical.
        with threadpool_limits(limits=1):
            try:
                return model.fit(X, U, t, **kwargs)
            except TypeError:
                return model.fit(X, U, t, **({"X_dot": kwargs["X_dot"]}
                                              if "X_dot" in kwargs else {}))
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


def model_record(name: str, spec: ModelSpec, model: Any, analysis: dict[str, Any] | None,
                 k_curve: dict[str, list[float]] | None, test: dict[str, Any]) -> dict[str, Any]:
    """The ``/model`` message: everything needed to rebuild and analyse the model."""
    record: dict[str, Any] = {"name": name, "type": spec.type,
                              "spec": spec.model_dump(mode="json"), "test": test}
    for attribute in ("n_clusters", "n_library_terms_", "library_terms_", "latent_names_",
                      "feature_names_", "input_names_", "dt_", "inertia_", "x_min_",
                      "x_range_", "u_min_", "u_range_", "centroids_", "centroids_normalized_",
                      "kept_columns_", "exponents_", "coefficients_"):
        if hasattr(model, attribute):
            record[attribute.rstrip("_")] = getattr(model, attribute)
    if hasattr(model, "get_params"):
        record["params"] = model.get_params()
    if hasattr(model, "dynamics"):
        dynamics = model.dynamics()
        record["dynamics"] = {
            "exponents": dynamics.exponents, "coefficients": dynamics.coefficients,
            "input_scale": dynamics.input_scale, "input_offset": dynamics.input_offset,
            "output_matrix": dynamics.output_matrix, "output_offset": dynamics.output_offset,
            "dt": dynamics.dt, "term_names": list(dynamics.term_names)}
    saved = saved_model(model)
    if saved is not None:
        record["saved"] = saved
    if analysis:
        record["analysis"] = analysis
    if k_curve:
        record["k_selection"] = k_curve
    return record


def saved_model(model: Any) -> dict[str, Any] | None:
    """The model's own save format (JSON meta + arrays) inlined, so a log alone rebuilds
    it; ``None`` for a model without ``save``."""
    if not hasattr(model, "save"):
        return None
    import json
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        try:
            json_path = Path(model.save(Path(folder) / "model"))
        except (CrmCosimError, OSError, TypeError, ValueError):
            return None
        saved: dict[str, Any] = {"files": {}}
        for file in sorted(Path(folder).iterdir()):
            if file.suffix == ".json":
                saved["files"][file.name] = {"json": json.loads(file.read_text())}
            elif file.suffix == ".npz":
                with np.load(file, allow_pickle=False) as arrays:
                    saved["files"][file.name] = {
                        "npz": {k: arrays[k] for k in arrays.files},
                        "dtypes": {k: str(arrays[k].dtype) for k in arrays.files}}
        saved["main"] = json_path.name
        return saved


def load_saved_model(model_type: str, saved: dict[str, Any]) -> Any:
    """Rebuild a model from :func:`saved_model` data (checksums recomputed from the
    arrays as logged)."""
    import hashlib
    import json
    import tempfile

    cls = model_class(model_type)
    with tempfile.TemporaryDirectory() as folder:
        digests = {}
        for name, content in saved["files"].items():
            if "npz" in content:
                path = Path(folder) / name
                dtypes = {k: np.dtype(content["dtypes"][k]) for k in content["npz"]}
                if any(d.kind not in "biuf" for d in dtypes.values()):  # numbers only
                    raise ModelError("the logged model has non-numeric arrays")
                np.savez(path, **{k: np.asarray(v, dtype=dtypes[k])
                                  for k, v in content["npz"].items()})
                digests[name] = hashlib.sha256(path.read_bytes()).hexdigest()
        for name, content in saved["files"].items():
            if "json" in content:
                meta = dict(content["json"])
                if meta.get("arrays") in digests and "sha256" in meta:
                    meta["sha256"] = digests[meta["arrays"]]
                (Path(folder) / name).write_text(json.dumps(meta))
        return cls.load(Path(folder) / saved["main"])


def model_class(model_type: str) -> Any:
    """The estimator class of a model type."""
    if model_type == "crm":
        from crm_cosim.model import ClusterRegressionModel

        return ClusterRegressionModel
    baselines = importlib.import_module("crm_cosim.model.baselines")
    return baselines.SINDYc if model_type == "sindyc" else baselines.DMDc


def model_summary(spec: ModelSpec, model: Any, test: dict[str, Any]) -> dict[str, Any]:
    """Model part of the summary."""
    centroids = getattr(model, "centroids_", None)
    terms = getattr(model, "library_terms_", None)
    total = getattr(model, "n_library_terms_", None)
    kept = None if terms is None else len(terms)
    if total is None and terms is not None:  # no QR pruning: report the active terms
        total = len(terms)
        coefficients = np.asarray(getattr(model, "coefficients_", np.ones((kept, 1))))
        kept = int(np.count_nonzero(np.any(coefficients != 0, axis=1)))
    return {"type": spec.type,
            "K": None if centroids is None else int(np.asarray(centroids).shape[0]),
            "library_terms": total, "library_terms_kept": kept, "test": test}


def crm_states(model: Any, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Labels, coefficients (T, n, K) and normalised distance to the nearest centroid."""
    K = int(model.centroids_.shape[0])
    n = X.shape[1]
    Xn = (X - model.x_min_) / model.x_range_
    d2 = np.sum((Xn[:, None, :] - model.centroids_normalized_[None]) ** 2, axis=-1)
    labels = np.argmin(d2, axis=1)
    distance = np.sqrt(d2[np.arange(len(X)), labels])
    W = np.asarray(model.decompose(X), dtype=float).reshape(len(X), n, K)
    return labels, W, distance


class ClusterStateWriter(Observer):
    """Writes ``/crm/state`` for each new sample of the model's plant, in batches."""

    batch = 2000

    def __init__(self, recorder: MCAPRecorder, store: SampleStore) -> None:
        self.recorder, self.store = recorder, store
        self.model: Any = None
        self.columns: ModelColumns | None = None
        self.written = 0
        self.phase: str | None = None

    def attach(self, model: Any, columns: ModelColumns, start_index: int,
               phases: list[tuple[str, float, float | None]]) -> None:
        """Start writing for ``model``; samples before ``start_index`` are written now,
        each tagged with its phase."""
        self.model, self.columns = model, columns
        t, _, Y = self.store.arrays(columns.plant)
        t, Y = t[:start_index], Y[:start_index]
        # a step ending at a phase's end belongs to that phase; the initial state to the first
        ends = np.array([math.inf if end is None else end for _, _, end in phases])
        owner = np.minimum(np.searchsorted(ends + _EPS, t, side="left"), len(phases) - 1)
        for index, (name, _, _) in enumerate(phases):
            mask = owner == index
            self._write(t[mask], Y[mask], name)
        self.written = start_index

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self.phase = name

    def _write(self, t: np.ndarray, Y: np.ndarray, phase: str | None) -> None:
        if len(t) == 0:
            return
        X = Y[:, self.columns.features]
        finite = np.all(np.isfinite(X), axis=1)
        if not finite.all():
            t, X = t[finite], X[finite]
            if len(t) == 0:
                return
        labels, W, distance = crm_states(self.model, X)
        self.recorder.write_crm_states(t, labels, W, distance, self.columns.feature_names,
                                       phase)

    def flush(self) -> None:
        """Write every sample not yet written."""
        if self.model is None:
            return
        t, _, Y = self.store.arrays(self.columns.plant)
        if len(t) > self.written:
            self._write(t[self.written:], Y[self.written:], self.phase)
            self.written = len(t)

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        if self.model is not None and plant == self.columns.plant \
                and self.store.count[plant] - self.written >= self.batch:
            self.flush()

    def on_phase_end(self, name: str, t: float) -> None:
        self.flush()

    def on_end(self, t: float, error: BaseException | None) -> None:
        self.flush()


class ProgressBars(Observer):
    """One progress bar per phase on stderr: simulated time, percentage and rate."""

    def __init__(self, stream: Any = None, width: int = 30) -> None:
        self.stream = stream or sys.stderr
        self.width = width
        self._name = ""
        self._t0 = 0.0
        self._duration = 1.0
        self._wall = 0.0
        self._next = 0.0
        self._plant: str | None = None

    def on_start(self, info: RunInfo) -> None:
        self._plant = info.plants[0].name if info.plants else None

    def on_phase_start(self, name: str, t: float, duration: float) -> None:
        self._name, self._t0, self._duration = name, t, max(duration, 1e-12)
        self._wall = time.perf_counter()
        self._next = 0.0
        self._draw(t)

    def on_step(self, t: float, plant: str, inputs: np.ndarray, outputs: np.ndarray) -> None:
        if self._name and plant == self._plant:
            now = time.perf_counter()
            if now >= self._next:
                self._next = now + 0.1
                self._draw(t)

    def _draw(self, t: float, final: bool = False) -> None:
        done = min(max((t - self._t0) / self._duration, 0.0), 1.0)
        filled = int(round(done * self.width))
        elapsed = time.perf_counter() - self._wall
        rate = (t - self._t0) / elapsed if elapsed > 0 else 0.0
        bar = "█" * filled + "░" * (self.width - filled)
        self.stream.write(f"\r{self._name:>12} {bar} {t - self._t0:7.2f}/{self._duration:g} s "
                          f"{100 * done:3.0f}% {rate:6.2f} sim-s/s")
        if final:
            self.stream.write("\n")
        self.stream.flush()

    def on_phase_end(self, name: str, t: float) -> None:
        self._draw(t, final=True)
        self._name = ""

    def message(self, text: str) -> None:
        """A line between phases (e.g. while a model is fitted)."""
        self.stream.write(f"{text}\n")
        self.stream.flush()


# ------------------------------------------------------------------------- controllers
def build_target(spec: Any, clusters: Any, features: Sequence[str]) -> Any:
    """A control target from its scenario table (cluster targets bound later)."""
    from crm_cosim.control import targets

    kind = spec.kind
    short = [f.split(".", 1)[-1] for f in features]

    def feature(name: str) -> int:
        return short.index(name.split(".", 1)[-1])

    if kind == "point":
        return targets.PointTarget(spec.point)
    if kind == "cluster":
        return targets.ClusterTarget(spec.cluster)
    if kind == "feature_goal":
        return targets.FeatureGoalTarget(feature(spec.feature),
                                         "highest" if spec.goal == "max" else "lowest")
    if kind == "lobe":
        return targets.LobeTarget(spec.lobe, lobe_feature=feature(spec.feature))
    if kind == "hopping":
        sequence = list(spec.clusters) or [lobe_center(clusters, side, feature(spec.feature))
                                           for side in spec.between]
        return targets.HoppingTarget(sequence, reach_distance=spec.tolerance,
                                     cycle=spec.repeat)
    if kind == "flipper":
        inner = build_target(spec.then, clusters, features)
        if clusters is not None:
            inner.bind(clusters)
        cluster = getattr(inner, "cluster", None)
        if kind == "flipper" and spec.then.kind == "lobe":
            cluster = lobe_center(clusters, spec.then.lobe, feature(spec.then.feature))
        if cluster is None:
            raise ControllerError("flipper target: 'then' must name a cluster (cluster, "
                                  "feature_goal or lobe)")
        return targets.FlipperTarget(int(cluster), spec.flipper)
    raise ControllerError(f"unknown target kind {kind!r}")


def lobe_center(clusters: Any, side: str, feature: int) -> int:
    """The cluster of the left/right lobe (community) nearest to the lobe's mean."""
    from crm_cosim.control.targets import lobe_centre

    if clusters is None:
        raise ControllerError("lobe targets need the model's cluster communities")
    return lobe_centre(clusters, side, feature)


class TargetError(ControllerError):
    """A controller's target that the fitted model cannot serve (e.g. a missing cluster)."""


def build_controller(name: str, spec: ControllerSpec, model: Any, model_spec: ModelSpec,
                     analysis: dict[str, Any] | None) -> Any:
    """The MPC controller of a scenario's ``[controller]`` table; a target the model cannot
    serve raises :class:`TargetError`, other MPC settings :class:`ControllerError`."""
    from crm_cosim.control.controller import MPCController
    from crm_cosim.control.targets import ClusterMap

    clusters = None
    if hasattr(model, "centroids_"):
        clusters = ClusterMap.from_model(model, analysis,
                                         [f.split(".", 1)[-1] for f in model_spec.features])
    try:
        target = build_target(spec.target, clusters, model_spec.features)
        target.bind(clusters)  # checked here, so that its errors name the target
    except ControllerError as error:
        raise TargetError(error.one_line()) from None
    topic = controller_topic(name)
    return MPCController(model, target, outputs=model_spec.features, inputs=model_spec.inputs,
                         clusters=clusters, analysis=analysis, topic=topic, n_p=spec.n_p,
                         n_c=spec.n_c, Ts=spec.period, Q=spec.Q, R_u=spec.R_u, R_du=spec.R_du,
                         u_min=spec.u_min, u_max=spec.u_max, solver=spec.solver,
                         max_iter=spec.max_iter, max_time=spec.max_time,
                         rk4_substeps=spec.rk4_substeps, solver_options=spec.solver_options)


# ------------------------------------------------------------------------- plants
def build_plants(scenario: Scenario, info: dict[str, dict[str, Any]],
                 image_dirs: dict[str, Path] | None = None) -> list[Any]:
    """One plant per ``[[plants]]`` table: an FMU, or a recorded log replayed open loop.

    ``image_dirs`` gives the directory each plant with ``images`` writes its images to
    (plants without an entry write none: the FMU's directory parameter stays unset).
    """
    from crm_cosim.cosim.plant import FMUPlant, ReplayPlant

    plants = []
    for spec in scenario.plants:
        images = {}
        if spec.images is not None and spec.name in (image_dirs or {}):
            images = {spec.images.parameter: str(image_dirs[spec.name])}
        variables = info[spec.name]["variables"]
        inputs = spec.inputs or variables.get("input", [])
        outputs = spec.outputs or variables.get("output", [])
        if spec.replay is not None:
            plants.append(ReplayPlant(info[spec.name]["path"], name=spec.name, outputs=outputs,
                                      inputs=inputs, time_column=spec.time_column))
            continue
        plants.append(FMUPlant(info[spec.name]["path"], name=spec.name, inputs=inputs,
                               outputs=outputs,
                               parameters={**spec.parameters, **spec.start_values, **images},
                               kind=spec.kind.upper(), integrator=spec.integrator,
                               tolerance=spec.tolerance,
                               integrator_step=spec.integrator_step))
    return plants


# ------------------------------------------------------------------------- the run
def package_versions() -> dict[str, str]:
    """Versions of crm-cosim and the libraries that shape its results (from the installed
    distributions' metadata, without importing them)."""
    from importlib import metadata

    versions = {"crm_cosim": __version__, "python": sys.version.split()[0]}
    for distribution in ("numpy", "scipy", "scikit-learn", "fmpy", "casadi", "mcap",
                         "networkx", "pydantic"):
        try:
            versions[distribution] = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            versions[distribution] = "not installed"
    return versions


def default_log_path(scenario: Scenario, now: _dt.datetime | None = None) -> Path:
    """``logs/<scenario>-<UTC time>.mcap`` (or the scenario's ``log`` with ``{name}`` and
    ``{utc}`` substituted), relative to the working directory.  A time-stamped name that
    exists already (two runs started in the same second) gets ``-2``, ``-3``, ...; a fixed
    ``log`` name is overwritten."""
    stamp = (now or _dt.datetime.now(_dt.UTC)).strftime("%Y%m%dT%H%M%SZ")
    template = scenario.log or "logs/{name}-{utc}.mcap"
    path = Path(template.replace("{name}", scenario.name).replace("{utc}", stamp))
    if "{utc}" in template:
        number = 1
        base = path
        while path.exists():
            number += 1
            path = base.with_name(f"{base.stem}-{number}{base.suffix}")
    return path


@dataclass
class RunResult:
    """What :func:`run_scenario` returns."""

    summary: dict[str, Any]
    log_path: Path | None
    models: dict[str, Any] = field(default_factory=dict)
    analysis: dict[str, dict[str, Any]] = field(default_factory=dict)


class _Run:
    """State of one run (kept together so an error at any point can finish the log)."""

    def __init__(self, scenario: Scenario, log_path: Path | None, quiet: bool) -> None:
        self.scenario = scenario
        self.log_path = log_path
        self.quiet = quiet
        self.store = SampleStore()
        self.recorder: MCAPRecorder | None = None
        self.crm_writer: ClusterStateWriter | None = None
        self.models: dict[str, Any] = {}
        self.columns: dict[str, ModelColumns] = {}
        self.analysis: dict[str, dict[str, Any]] = {}
        self.k_curves: dict[str, dict[str, list[float]]] = {}
        self.tests: dict[str, dict[str, Any]] = {}
        self.controllers: dict[str, Any] = {}
        self.plant_io: dict[str, tuple[list[str], list[str]]] = {}
        self.plots = False
        self.progress: ProgressBars | None = None
        self.t = 0.0
        self.activity = "while starting the plants"  # what the run is doing (for Ctrl-C)
        self.image_dirs: dict[str, Path] = {}
        self.image_recorders: list[ImageDirectoryRecorder] = []
        self.interrupts = InterruptGate()


def _importing(frame: Any) -> bool:
    """Whether the interrupted code is inside an import (importlib's frames on the stack)."""
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib"):
            return True
        frame = frame.f_back
    return False


class InterruptGate:
    """How Ctrl-C (SIGINT) reaches a run without ever cutting a log write in half.

    While a phase runs, the first Ctrl-C asks the orchestrator to stop at the next step;
    more presses within ``force_after`` seconds are ignored (the stop is under way, and a
    ``KeyboardInterrupt`` raised inside the recorder could leave a chunk half written);
    a press after that, when the step still has not returned (a hung plant), stops at
    once.  Between phases (a model fit has no step to stop at) a Ctrl-C stops at once,
    except inside :meth:`deferred` sections (log writes), where it is raised at their end,
    and inside an import, where the signal is delivered again 50 ms later.
    """

    force_after = 1.0

    def __init__(self) -> None:
        self.orchestrator: Any = None
        self.requested = False
        self._requested_at = math.inf
        self._depth = 0
        self._pending = False

    def on_sigint(self, signum: int, frame: Any) -> None:
        """The SIGINT handler."""
        now = time.monotonic()
        if self.orchestrator is not None and self.orchestrator.phase is not None:
            if not self.requested:
                self.requested, self._requested_at = True, now
                self.orchestrator.request_stop()
                return
            if now - self._requested_at < self.force_after:
                return
        self.requested = True
        if self._depth:
            self._pending = True
            return
        if _importing(frame):
            # a KeyboardInterrupt inside an import (the fit's first ``import sklearn``)
            # leaves half-initialised modules behind: deliver the signal again shortly
            timer = threading.Timer(0.05, os.kill, (os.getpid(), signal.SIGINT))
            timer.daemon = True
            timer.start()
            return
        raise KeyboardInterrupt

    @contextlib.contextmanager
    def deferred(self) -> Iterator[None]:
        """A section that a Ctrl-C does not interrupt; it takes effect at the end."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1
        if not self._depth and self._pending:
            self._pending = False
            raise KeyboardInterrupt


def start_recording(orchestrator: Any, observers: Sequence[Observer]) -> None:
    """Start the plants and hand their initial state to the observers as a first sample,
    so the stored and logged samples hold ``x(t_start)`` too."""
    orchestrator.start()
    for plant in orchestrator.plants:
        for observer in observers:
            observer.on_step(orchestrator.time, plant.name, plant.inputs, plant.outputs)


class RecordedInputs:
    """Controller that re-applies the inputs a run recorded (zero-order hold) and applies
    zero from ``zero_from`` on: the unforced plant over a control window, started from the
    very state the controlled run had there (the plants are deterministic)."""

    outputs: tuple[str, ...] = ()
    period = None

    def __init__(self, store_arrays: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                 names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]],
                 zero_from: float) -> None:
        self.inputs = tuple(f"{plant}.{u}" for plant, (ins, _) in names.items() for u in ins)
        self._recorded = [(store_arrays[plant][0], store_arrays[plant][1])
                          for plant, (ins, _) in names.items() if ins]
        self.zero_from = zero_from
        self._zero = np.zeros(len(self.inputs))

    def start(self, t: float, context: RunContext) -> None:
        """Nothing to reset: the inputs are a function of time."""

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        if t >= self.zero_from - _EPS:
            return self._zero
        parts = []
        for times, U in self._recorded:
            # the input applied over [t_k, t_k+1) is recorded with the step ending at t_k+1
            k = min(int(np.searchsorted(times, t - _EPS)) + 1, len(U) - 1)
            parts.append(U[k])
        return np.concatenate(parts)


def unforced_baselines(scenario: Scenario, info: dict[str, dict[str, Any]],
                       store_arrays: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                       names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]],
                       phases: list[tuple[str, float, float | None]]
                       ) -> dict[tuple[float, float], dict[str, tuple[np.ndarray, ...]]]:
    """The unforced plant over every control window of the controllers that ask for it.

    Fresh plants are run from the start with the recorded inputs up to the window, then
    with zero input to its end (so the baseline starts from the controlled run's state).
    Returns the baseline's store arrays per window ``(start, end)``.  Scenarios with
    connections between plants are skipped (their inputs are not all controller-driven).
    """
    from crm_cosim.cosim.orchestrator import Orchestrator

    if scenario.connections:
        return {}
    wanted = {name for name, spec in scenario.all_controllers.items()
              if spec.unforced_baseline}
    windows = sorted({(start, end) for phase, start, end in phases
                      if end is not None and wanted & set(_phase(scenario, phase).controllers)})
    baselines = {}
    for start, end in windows:
        store = SampleStore()
        with Orchestrator(build_plants(scenario, info), scenario.step_size,
                          observers=[store]) as orchestrator:
            start_recording(orchestrator, [store])
            controller = RecordedInputs(store_arrays, names, start)
            if start - orchestrator.time > _EPS:
                orchestrator.run_phase("replay", start - orchestrator.time, controller)
            orchestrator.run_phase("unforced", end - start, controller)
        baselines[(start, end)] = {p: store.arrays(p) for p in store.names}
    return baselines


def summarize(scenario: Scenario, store_arrays: dict[str, tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]],
              names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]],
              phases: list[tuple[str, float, float | None]], models: dict[str, Any],
              tests: dict[str, dict[str, Any]], mpc: dict[str, dict[str, np.ndarray]],
              status: str,
              unforced: dict[tuple[float, float], dict[str, tuple[np.ndarray, ...]]] | None
              = None) -> dict[str, Any]:
    """The run summary from arrays (the same for a live run and a replayed log).

    ``unforced`` holds the unforced baseline runs of :func:`unforced_baselines`; a
    controller whose windows all have one gets an ``unforced`` entry with the same figures
    (J against the same reference, time to stay, lobe switches where the target has lobes,
    residence times).
    """
    summary: dict[str, Any] = {"scenario": scenario.name, "status": status,
                               "time_unit": scenario.time_unit}
    ends = [end for _, _, end in phases if end is not None]
    if any(end is None for _, _, end in phases):  # a truncated log: the open phase's data
        ends += [float(arrays[0][-1]) for arrays in store_arrays.values() if len(arrays[0])]
    starts = [start for _, start, _ in phases]
    summary["simulated_time"] = float(max(ends) - min(starts)) if ends else 0.0
    summary["models"] = {name: model_summary(scenario.all_models[name], model,
                                             tests.get(name, {}))
                         for name, model in models.items()}
    controllers: dict[str, Any] = {}
    for name, spec in scenario.all_controllers.items():
        model_spec = scenario.all_models[spec.model]
        windows = control_windows(scenario, name, phases)
        if not windows or spec.model not in models:
            continue
        columns = model_columns(model_spec, names)
        t, X, U = model_data(store_arrays[columns.plant], columns, windows)
        if not len(t):
            continue
        records = mpc.get(name, {})
        cluster_model = models[spec.model] if hasattr(models[spec.model], "centroids_") \
            else next((m for m in models.values() if hasattr(m, "centroids_")), None)
        labels, K = None, None
        if cluster_model is not None and len(X) and \
                cluster_model.centroids_.shape[1] == X.shape[1]:
            labels = np.asarray(cluster_model.assign(X), dtype=int)
            K = int(cluster_model.centroids_.shape[0])
        lobe_feature = _lobe_feature(spec.target, model_spec.features)
        figures = control_summary(t, X, U, records, Q=spec.Q, R_u=spec.R_u, R_du=spec.R_du,
                                  reach_radius=spec.reach_radius, labels=labels, n_clusters=K,
                                  lobe_feature=lobe_feature)
        figures["solver"] = solver_summary(records)
        figures["reach_radius"] = spec.reach_radius
        if math.isinf(windows[-1][1]):  # a log cut in this phase: summarised up to the cut
            figures["cut_at"] = float(t[-1])
        if unforced and all(w in unforced for w in windows):
            tb, Xb, Ub = (np.concatenate(parts) for parts in zip(
                *(model_data(unforced[w][columns.plant], columns, [w]) for w in windows),
                strict=True))
            labels_b = None if labels is None else np.asarray(cluster_model.assign(Xb),
                                                              dtype=int)
            # the controlled run's references; its cluster columns are not the baseline's
            reference_records = {k: v for k, v in records.items() if k != "cluster"}
            baseline = control_summary(tb, Xb, Ub, reference_records, Q=spec.Q, R_u=spec.R_u,
                                       R_du=spec.R_du, reach_radius=spec.reach_radius,
                                       labels=labels_b, n_clusters=K,
                                       lobe_feature=lobe_feature)
            figures["unforced"] = {k: v for k, v in baseline.items()
                                   if k not in ("target", "target_switches")}
        controllers[name] = figures
    summary["controllers"] = controllers
    return summary


def control_windows(scenario: Scenario, controller: str,
                    phases: list[tuple[str, float, float | None]]) -> list[tuple[float, float]]:
    """The time windows of the phases a controller drives; a phase still open (a log cut
    in it) reaches to the last sample (``end = inf``)."""
    return [(start, math.inf if end is None else end) for phase, start, end in phases
            if controller in _phase(scenario, phase).controllers]


def _lobe_feature(target: Any, features: Sequence[str]) -> int | None:
    """The feature column whose sign tells the lobe, for a target defined by lobes (a lobe
    target, hopping between lobes, a flipper then a lobe); ``None`` for the others, whose
    summary has no lobe switches (a lobe means nothing for most plants)."""
    if target.kind == "flipper":
        target = target.then
    if target.kind == "lobe" or (target.kind == "hopping" and target.between):
        short = [f.split(".", 1)[-1] for f in features]
        return short.index(target.feature.split(".", 1)[-1])
    return None


def _phase(scenario: Scenario, name: str) -> PhaseSpec:
    return next(p for p in scenario.phases if p.name == name)


def validation_windows(scenario: Scenario, spec: ModelSpec,
                 phases: list[tuple[str, float, float | None]]) -> dict[str, tuple[float, float]]:
    """Time window of each test phase of a model that has run."""
    windows = {}
    for name, start, end in phases:
        if name in spec.test and end is not None:
            windows[name] = (start, end)
    return windows


def evaluate_model(spec: ModelSpec, model: Any, store_arrays: tuple[np.ndarray, np.ndarray,
                                                                    np.ndarray],
                   columns: ModelColumns, windows: dict[str, tuple[float, float]]
                   ) -> dict[str, Any]:
    """Prediction error and valid prediction time on each test phase."""
    result = {}
    for phase, window in windows.items():
        t, X, U = model_data(store_arrays, columns, [window])
        if len(t) < 2:
            continue
        try:
            result[phase] = prediction_metrics(model, t, X, U, spec.valid_time_tolerance)
        except (ModelError, ValueError, FloatingPointError) as error:
            result[phase] = {"nrmse": math.nan, "valid_time": 0.0,
                             "duration": float(t[-1] - t[0]), "error": str(error)}
    return result


class _WarningsToLog:
    """While a run records, Python warnings (numpy overflow, ...) become ``/events``
    warnings at the current simulation time instead of lines on stderr; without a log they
    are shown as usual."""

    def __init__(self) -> None:
        self.recorder: MCAPRecorder | None = None
        self.clock: Any = None
        self._show = warnings.showwarning

    def show(self, message: Any, category: type[Warning], filename: str, lineno: int,
             file: Any = None, line: str | None = None) -> None:
        recorder = self.recorder
        if recorder is None or recorder.closed:
            self._show(message, category, filename, lineno, file, line)
            return
        t = float(getattr(self.clock, "time", 0.0) or 0.0)
        recorder.log_event(t, "warning", f"{category.__name__}: {message}", source="python",
                           kind="python_warning", file=filename, line=lineno)


def run_scenario(scenario: Scenario, log_path: str | Path | None = None, *, record: bool = True,
                 quiet: bool = False, plots: str | Path | None = None) -> RunResult:
    """Run every phase of a validated scenario; returns the summary.

    Raises the run's :class:`CrmCosimError` (the log is finished first, with the error as
    an event); Ctrl-C (SIGINT) stops at the next step and raises :class:`RunInterrupted`.
    Python warnings raised during a recorded run are written to ``/events``.
    """
    sink = _WarningsToLog()
    with warnings.catch_warnings():
        warnings.showwarning = sink.show
        return _run_scenario(scenario, log_path, record, quiet, plots, sink)


def _run_scenario(scenario: Scenario, log_path: str | Path | None, record: bool, quiet: bool,
                  plots: str | Path | None, sink: _WarningsToLog) -> RunResult:
    from crm_cosim.cosim.orchestrator import Orchestrator

    wall_start = time.perf_counter()
    info = check_plant_variables(scenario)
    path = Path(log_path) if log_path else default_log_path(scenario) if record else None
    run = _Run(scenario, path, quiet)
    run.plots = bool(plots)
    observers: list[Observer] = [run.store]
    if record:
        config = {"scenario": scenario.model_dump(mode="json"), "versions": package_versions(),
                  "seeds": scenario.seeds.model_dump(), "command": sys.argv,
                  "started_utc": _dt.datetime.now(_dt.UTC).isoformat(),
                  "fmus": {name: {"path": str(v["path"]), "fmi_version": v["fmi_version"]}
                           for name, v in info.items()}}
        run.recorder = sink.recorder = MCAPRecorder(path, config=config, finish_on_end=False)
        run.crm_writer = ClusterStateWriter(run.recorder, run.store)
        observers += [run.crm_writer, run.recorder]
        for spec in scenario.plants:
            if spec.images is not None:  # FMU plants only (the scenario checks)
                folder = Path(tempfile.mkdtemp(prefix=f"crm-cosim-{spec.name}-images-"))
                run.image_dirs[spec.name] = folder
                run.image_recorders.append(ImageDirectoryRecorder(
                    folder, spec.name, str(spec.image_topic), run.recorder,
                    spec.images.frame_id))
        observers += run.image_recorders
    show_progress = not quiet and sys.stderr.isatty()
    if show_progress:
        run.progress = ProgressBars()
        observers.append(run.progress)

    orchestrator = None
    previous_handler = None
    gate = run.interrupts
    error: BaseException | None = None
    status = "completed"
    try:
        plants = build_plants(scenario, info, run.image_dirs)
        run.plant_io = {plant.name: (list(plant.input_names), list(plant.output_names))
                        for plant in plants}
        orchestrator = Orchestrator(plants, scenario.step_size,
                                    connections=[tuple(c) for c in scenario.connections],
                                    observers=observers)
        sink.clock = orchestrator
        gate.orchestrator = orchestrator
        try:
            previous_handler = signal.signal(signal.SIGINT, gate.on_sigint)
        except ValueError:  # not in the main thread
            previous_handler = None
        with gate.deferred():
            start_recording(orchestrator, observers)
        fit_after = {name: max(i for i, p in enumerate(scenario.phases) if p.name in spec.fit)
                     for name, spec in scenario.all_models.items()}
        for index, phase in enumerate(scenario.phases):
            run.activity = f"while preparing phase {phase.name!r}"
            controller = _phase_controller(run, phase, index)
            run.activity = f"in phase {phase.name!r}"
            orchestrator.run_phase(phase.name, phase.duration, controller)
            if gate.requested:
                raise RunInterrupted(f"interrupted by the user in phase {phase.name!r}")
            for name, last in fit_after.items():
                if last == index:
                    run.activity = f"while fitting model {name!r}"
                    _fit(run, name)
            for name in scenario.all_models:
                if name in run.models:
                    spec = scenario.all_models[name]
                    if phase.name in spec.test:
                        run.activity = f"while testing model {name!r} on phase {phase.name!r}"
                        run.tests.setdefault(name, {}).update(evaluate_model(
                            spec, run.models[name], run.store.arrays(run.columns[name].plant),
                            run.columns[name], validation_windows(scenario, spec,
                                                            run.store.phases)))
    except RunInterrupted as stop:
        error, status = stop, "interrupted"
    except CrmCosimError as failure:
        error, status = failure, "failed"
    except KeyboardInterrupt:
        t_now = float(getattr(orchestrator, "time", 0.0) or 0.0)
        error = RunInterrupted(f"interrupted by the user at t={t_now:.6g} {run.activity}")
        status = "interrupted"
    except Exception as failure:  # a bug: still finish the log, then re-raise
        error, status = failure, "failed"
    finally:
        if previous_handler is not None:  # finishing the log takes well under a second:
            signal.signal(signal.SIGINT, signal.SIG_IGN)  # a further Ctrl-C must not cut it

    def restore_sigint() -> None:
        if previous_handler is not None:
            signal.signal(signal.SIGINT, previous_handler)

    try:
        return _conclude(scenario, info, run, orchestrator, error, status, wall_start, plots,
                         path, restore_sigint)
    finally:
        restore_sigint()
        for folder in run.image_dirs.values():
            shutil.rmtree(folder, ignore_errors=True)


def _conclude(scenario: Scenario, info: dict[str, dict[str, Any]], run: _Run,
              orchestrator: Any, error: BaseException | None, status: str,
              wall_start: float, plots: str | Path | None, path: Path | None,
              log_finished: Any) -> RunResult:
    """After the phases: the summary, ``/metrics``, the finished log (then
    ``log_finished()``), the figures; raises the run's error."""
    if orchestrator is not None and error is None:
        orchestrator.close(None)  # on_end for every observer; the log stays open for /metrics
    store_arrays = {p: run.store.arrays(p) for p in run.store.names}
    baselines = {}
    if error is None and run.controllers:
        try:
            baselines = unforced_baselines(scenario, info, store_arrays, run.store.names,
                                           run.store.phases)
        except CrmCosimError as failure:  # the controlled run stands; say why it is missing
            if run.recorder is not None and not run.recorder.closed:
                run.recorder.log_event(run.t, "warning", "unforced baseline failed: "
                                       f"{failure.one_line()}", source="experiment")
    summary = summarize(scenario, store_arrays, run.store.names, run.store.phases,
                        run.models, run.tests, _mpc_columns(run), status, baselines)
    summary["wall_time"] = time.perf_counter() - wall_start
    if error is not None:
        summary["error"] = error_line(error)
    t_end = float(getattr(orchestrator, "time", 0.0) or 0.0)
    if run.recorder is not None and not run.recorder.closed:
        run.recorder.write("/metrics", t_end or 0.0, summary)
    _finish(orchestrator, run, error, t_end)
    if plots and run.models:
        log_finished()  # Ctrl-C works again while the figures are drawn
        write_run_plots(plots, scenario, run)
    if error is not None:
        if isinstance(error, CrmCosimError):
            if isinstance(error, RunInterrupted):
                error.summary = summary  # type: ignore[attr-defined]
            raise error
        raise error
    return RunResult(summary, path, run.models, run.analysis)


def _mpc_columns(run: _Run) -> dict[str, dict[str, np.ndarray]]:
    from crm_cosim.recording.reader import record_table

    out = {}
    for name, controller in run.controllers.items():
        records = getattr(controller, "records", None)
        if records:
            out[name] = record_table([_jsonish(record) for record in records])
    return out


class _RecordingController:
    """Wraps an MPC controller to keep its ``/mpc`` records for the summary."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.inputs, self.outputs, self.period = inner.inputs, inner.outputs, inner.period
        self.records: list[dict[str, Any]] = []

    def start(self, t: float, context: RunContext) -> None:
        """Start the inner controller with a context that also keeps its records."""
        keep = self.records
        topic = getattr(self.inner, "topic", "/mpc")

        class _Tee:
            def emit_event(self, level: str, message: str, **details: Any) -> None:
                context.emit_event(level, message, **details)

            def emit_record(self, record_topic: str, data: dict[str, Any]) -> None:
                if record_topic == topic:
                    keep.append(data)  # converted once, for the summary, at the end
                context.emit_record(record_topic, data)

        self.inner.start(t, _Tee())

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        return self.inner(t, y)


def _jsonish(data: dict[str, Any]) -> dict[str, Any]:
    from crm_cosim.recording.schemas import to_jsonable

    return to_jsonable(data)


def _connected_inputs(scenario: Scenario, plant_io: dict[str, tuple[list[str], list[str]]]
                      ) -> set[str]:
    """``plant.input`` of every input a connection drives (not excited by default)."""
    driven = set()
    for _, destination in scenario.connections:
        plant, column = resolve(destination, plant_io, 0)
        driven.add(f"{plant}.{plant_io[plant][0][column]}")
    return driven


def _phase_controller(run: _Run, phase: PhaseSpec, index: int) -> Any:
    scenario = run.scenario
    if phase.excitation is not None:
        signal_ = build_signal(phase.excitation, scenario.seeds.excitation)
        driven = _connected_inputs(scenario, run.plant_io)
        inputs = phase.inputs or [f"{p}.{u}" for p, (ins, _) in run.plant_io.items()
                                  for u in ins if f"{p}.{u}" not in driven]
        return excitation.SignalController(inputs, [signal_] * len(inputs))
    if not phase.controllers:
        return None  # a free phase: the inputs keep their values
    controllers = []
    for name in phase.controllers:
        if name not in run.controllers:
            spec = scenario.all_controllers[name]
            model_spec = scenario.all_models[spec.model]
            try:
                inner = build_controller(name, spec, run.models[spec.model], model_spec,
                                         run.analysis.get(spec.model))
            except ControllerError as error:  # e.g. a cluster the fitted model lacks
                key = "controller" if name == "controller" else f"controllers.{name}"
                where = f"{key}.target" if isinstance(error, TargetError) else key
                raise ScenarioError(f"{scenario.source}: {where}: {error.one_line()}") from None
            run.controllers[name] = _RecordingController(inner)
        controllers.append(run.controllers[name])
    return controllers[0] if len(controllers) == 1 else ControllerGroup(controllers)


def _fit(run: _Run, name: str) -> None:
    """Fit model ``name`` on its phases' samples; its errors name the model."""
    try:
        _fit_model(run, name)
    except ModelError as error:
        text = error.one_line()
        if not text.startswith(f"model {name!r}"):
            raise ModelError(f"model {name!r}: {text}") from None
        raise


def _fit_model(run: _Run, name: str) -> None:
    scenario = run.scenario
    spec = scenario.all_models[name]
    columns = model_columns(spec, run.store.names)
    windows = [(start, end) for phase, start, end in run.store.phases
               if phase in spec.fit and end is not None]
    arrays = run.store.arrays(columns.plant)
    t, X, U = model_data(arrays, columns, windows)
    if len(t) < 10:
        raise ModelError(f"model {name!r}: only {len(t)} samples in phases "
                         f"{', '.join(spec.fit)}")
    if not np.all(np.isfinite(X)) or not np.all(np.isfinite(U)):
        raise ModelError(f"model {name!r}: the training samples contain NaN or Inf")
    if run.progress is not None:
        run.progress.message(f"{'':>12} fitting model {name!r} ({spec.type}) on {len(t)} "
                             "samples ...")
    t_fit = time.perf_counter()
    model = fit_model(spec, scenario.seeds.model, t, X, U, columns.feature_names,
                      columns.input_names)
    fit_seconds = time.perf_counter() - t_fit
    run.models[name], run.columns[name] = model, columns
    analysis = None
    if hasattr(model, "centroids_"):
        labels = np.asarray(model.assign(X), dtype=int)
        analysis = cluster_analysis(model, labels, float(t[1] - t[0]), scenario.seeds.model)
        run.analysis[name] = analysis
        if spec.k_selection or spec.n_clusters == "auto" or run.plots:
            run.k_curves[name] = k_selection_curve(X, spec, scenario.seeds.model)
    t_now = windows[-1][1]
    if run.recorder is not None:
        with run.interrupts.deferred():
            _record_model(run, name, spec, model, columns, analysis, t, t_now, fit_seconds)


def _record_model(run: _Run, name: str, spec: ModelSpec, model: Any, columns: ModelColumns,
                  analysis: dict[str, Any] | None, t: np.ndarray, t_now: float,
                  fit_seconds: float) -> None:
    """The fitted model into the log: ``/model``, its event, and ``/crm/state`` so far;
    flushed, so the model is on disk before the phases that use it."""
    recorder = run.recorder
    recorder.write("/model", t_now, model_record(name, spec, model, analysis,
                                                 run.k_curves.get(name), {}))
    recorder.log_event(t_now, "info", f"model {name!r} ({spec.type}) fitted on {len(t)} "
                       f"samples in {fit_seconds:.2f} s", source="model", kind="model_fit",
                       model=name, samples=len(t))
    if run.crm_writer is not None and run.crm_writer.model is None \
            and hasattr(model, "centroids_"):
        run.crm_writer.attach(model, columns, run.store.count[columns.plant],
                              run.store.phases)
    recorder.flush()


def _finish(orchestrator: Any, run: _Run, error: BaseException | None, t: float) -> None:
    """Close the orchestrator (which calls ``on_end``) and make sure the log is finished."""
    if orchestrator is not None:
        try:
            orchestrator.close(error)
        except Exception:  # noqa: BLE001 - finishing the log below matters more
            pass
    if run.recorder is not None and not run.recorder.closed:
        if run.crm_writer is not None:
            run.crm_writer.flush()
        run.recorder.close(t, error)


def write_run_plots(directory: str | Path, scenario: Scenario, run: _Run) -> list[Path]:
    """Figures of a live run."""
    return plots_from_arrays(directory, scenario,
                             {p: run.store.arrays(p) for p in run.store.names},
                             run.store.names, run.store.phases, run.models, run.analysis,
                             _mpc_columns(run), run.k_curves,
                             {r.plant: r.images for r in run.image_recorders})


def plots_from_arrays(directory: str | Path, scenario: Scenario,
                      store_arrays: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]],
                      names: dict[str, tuple[tuple[str, ...], tuple[str, ...]]],
                      phases: list[tuple[str, float, float | None]], models: dict[str, Any],
                      analysis: dict[str, dict[str, Any]],
                      mpc: dict[str, dict[str, np.ndarray]],
                      k_curves: dict[str, dict[str, list[float]]] | None = None,
                      images: dict[str, list[tuple[float, bytes, str]]] | None = None
                      ) -> list[Path]:
    """Figures from arrays (a live run or a log read back).

    ``images`` holds the recorded images per plant (``(t, data, format)``): a model of
    such a plant also gets a figure with, for every cluster, the image taken closest to
    its centroid (the flow of each cluster state, paper Fig. 4D).
    """
    from crm_cosim.report import reference_trajectory, write_plots

    data: dict[str, dict[str, Any]] = {}
    for name, model in models.items():
        spec = scenario.all_models[name]
        columns = model_columns(spec, names)
        arrays = store_arrays[columns.plant]
        entry: dict[str, Any] = {"features": columns.feature_names}
        for part, wanted in (("train", spec.fit), ("test", spec.test)):
            windows = [(s, e) for p, s, e in phases if p in wanted and e is not None]
            if not windows:
                continue
            t, X, U = model_data(arrays, columns, windows)
            entry[f"t_{part}"], entry[f"X_{part}"] = t, X
            try:
                entry[f"P_{part}"] = model.predict(X[0], U, t)
            except (ModelError, ValueError):
                pass
        plant_images = (images or {}).get(columns.plant) or []
        if plant_images and hasattr(model, "centroids_"):
            entry["cluster_images"] = cluster_images(model, arrays, columns, plant_images)
        data[name] = entry
    controls = {}
    for name, spec in scenario.all_controllers.items():
        windows = control_windows(scenario, name, phases)
        if not windows or spec.model not in models:
            continue
        columns = model_columns(scenario.all_models[spec.model], names)
        t, X, U = model_data(store_arrays[columns.plant], columns, windows)
        if not len(t):
            continue
        controls[name] = {"t": t, "X": X, "U": U, "features": columns.feature_names,
                          "inputs": columns.input_names,
                          "reference": reference_trajectory(t, mpc.get(name, {}), X.shape[1])}
    return write_plots(directory, models=models, data=data, analysis=analysis,
                       controls=controls, k_curves=k_curves, time_unit=scenario.time_unit)


def cluster_images(model: Any, arrays: tuple[np.ndarray, np.ndarray, np.ndarray],
                   columns: ModelColumns, images: list[tuple[float, bytes, str]]
                   ) -> list[tuple[int, float, bytes] | None]:
    """For every cluster, ``(cluster, t, image)`` of the image whose sample lies closest
    to the cluster's centroid (normalised distance), or ``None`` if no image falls into it."""
    n_clusters = int(model.centroids_.shape[0])
    t_samples = arrays[0]
    if not len(t_samples):
        return [None] * n_clusters
    times = np.array([t for t, _, _ in images], dtype=float)
    index = np.clip(np.searchsorted(t_samples, times - _EPS), 0, len(t_samples) - 1)
    keep = np.abs(t_samples[index] - times) <= _EPS + 1e-9 * np.maximum(1.0, np.abs(times))
    if not keep.any():
        return [None] * n_clusters
    X = arrays[2][index[keep]][:, columns.features]
    kept = [image for image, ok in zip(images, keep, strict=True) if ok]
    labels, _, distance = crm_states(model, X)
    chosen: list[tuple[int, float, bytes] | None] = []
    for k in range(n_clusters):
        members = np.flatnonzero(labels == k)
        if not members.size:
            chosen.append(None)
            continue
        best = int(members[np.argmin(distance[members])])
        chosen.append((k, kept[best][0], kept[best][1]))
    return chosen


def controller_topic(name: str) -> str:
    """The record topic of a controller's solves."""
    return "/mpc" if name == "controller" else f"/mpc/{name}"


# ------------------------------------------------------------------------- CLI
def validate_command(args: Any) -> int:
    """``crm-cosim validate <file>``: check the scenario (and its FMUs) without running."""
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    print(f"{args.scenario}: ok — {len(scenario.plants)} plant(s), {len(scenario.phases)} "
          f"phase(s), {scenario.duration:g} {scenario.time_unit} simulated at step "
          f"{scenario.step_size:g} {scenario.time_unit}")
    return 0


def run_command(args: Any) -> int:
    """``crm-cosim run <file>``: run a scenario, print the summary."""
    scenario = load_scenario(args.scenario, overrides=args.overrides)
    if args.plots:  # before the run, so a bad folder costs nothing
        from crm_cosim.report import output_directory

        output_directory(args.plots, "--plots")
    try:
        result = run_scenario(scenario, args.log, record=not args.no_record, quiet=args.quiet,
                              plots=args.plots)
    except RunInterrupted as stop:
        from crm_cosim.cli import ignore_further_interrupts

        ignore_further_interrupts()  # stopping already: print the summary undisturbed
        summary = getattr(stop, "summary", None)
        if summary is not None:
            print(format_summary(summary))
        raise
    print(format_summary(result.summary))
    if result.log_path is not None:
        print(f"log: {result.log_path}")
    return 0

"""A run rebuilt from its log alone: arrays, scenario, models; the summary, cluster analysis,
refit and exports of ``crm-cosim replay``."""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import ValidationError

from crm_cosim.errors import CrmCosimError, LogReadError, ModelError, UsageError
from crm_cosim.model.base import is_cluster_model
from crm_cosim.recording import RunLog, read_log
from crm_cosim.runner.build import controller_topic
from crm_cosim.runner.data import RunData
from crm_cosim.runner.fitting import cluster_analysis, evaluate_model, fit_model
from crm_cosim.runner.model_log import logged_model
from crm_cosim.runner.plots import output_directory
from crm_cosim.runner.records import RunSummary
from crm_cosim.runner.signals import compare_with_baseline
from crm_cosim.runner.summary import summarize
from crm_cosim.scenario import Scenario, renamed

#: Fitted attributes compared by ``--refit`` (all that define the model's predictions).
MODEL_ARRAYS = ("centroids_", "centroids_normalized_", "x_min_", "x_range_", "u_min_",
                "u_range_", "feature_min_", "feature_max_", "kept_columns_", "exponents_",
                "coefficients_")


@dataclass
class Replay:
    """A run rebuilt from its log: arrays as the live run had them, and its models."""

    log: RunLog
    scenario: Scenario
    data: RunData
    models: dict[str, Any] = field(default_factory=dict)
    rebuilt_by: dict[str, str] = field(default_factory=dict)
    analysis: dict[str, dict[str, Any]] = field(default_factory=dict)
    tests: dict[str, dict[str, Any]] = field(default_factory=dict)


def log_data(log: RunLog, scenario: Scenario) -> RunData:
    """The log's signals as the live run had them: the plants' ``(t, inputs applied,
    outputs)``, the phases, every controller's ``/mpc`` columns and each plant's images."""
    arrays = {name: (p.t, p.inputs, p.outputs) for name, p in log.plants.items()}
    names = {name: (p.input_names, p.output_names) for name, p in log.plants.items()}
    phases = [(p.name, p.start, p.end) for p in log.phases]
    mpc = {}
    for name in scenario.all_controllers:
        columns = log.record_columns(controller_topic(name))
        if columns:
            mpc[name] = columns
    images = {spec.name: log.images[spec.image_topic] for spec in scenario.plants
              if spec.image_topic is not None and log.images.get(spec.image_topic)}
    return RunData(arrays, names, phases, mpc, images)


def load_replay(path: str | Path, *, refit_unlogged: bool = True) -> Replay:
    """Read a log and rebuild the run's scenario, arrays, phases and models.

    A model whose logged record cannot be rebuilt is fitted again from the logged samples
    when ``refit_unlogged`` (``rebuilt_by`` says so), else left out (``rebuilt_by``: "no
    usable record in the log").
    """
    log = read_log(path)
    scenario_data = log.config.get("scenario")
    if not scenario_data and log.truncated:
        raise LogReadError(f"{log.truncation}; no complete record holds the run's configuration "
                       "(/run/config), so there is nothing to replay")
    if not scenario_data:
        raise LogReadError(f"{path}: no /run/config scenario in the log (not a crm-cosim run?)")
    try:  # a log from before a key was renamed is read with the new names
        scenario = Scenario.model_validate(renamed.migrate(copy.deepcopy(scenario_data)))
    except ValidationError as error:
        raise LogReadError(f"{path}: the logged scenario does not validate: "
                       f"{error.errors()[0]['msg']}") from None
    data = log_data(log, scenario)
    replay = Replay(log, scenario, data)
    for name, message in log.models.items():
        model = None
        try:
            model = logged_model(message)
            replay.rebuilt_by[name] = "rebuilt from its logged record"
        except (CrmCosimError, ImportError, KeyError, TypeError, ValueError, OSError):
            model = None
        if model is None and name in scenario.all_models:
            if refit_unlogged:
                model = refit(replay, name)
                replay.rebuilt_by[name] = ("refit from the logged samples (no usable model "
                                           "record in the log)")
            else:
                replay.rebuilt_by[name] = ("no usable model record in the log (--refit fits "
                                           "it again from the logged samples)")
        if model is not None:
            replay.models[name] = model
    for name, model in replay.models.items():
        spec = scenario.all_models[name]
        columns = data.columns(spec)
        if is_cluster_model(model):
            t, X, _ = training_data(replay, name)
            if len(t) > 1:
                replay.analysis[name] = cluster_analysis(
                    model, np.asarray(model.assign(X), dtype=int), float(t[1] - t[0]),
                    scenario.seeds.random_state)
        replay.tests[name] = evaluate_model(spec, model, data, columns,
                                            scenario.prediction_horizon(name))
    return replay


def training_data(replay: Replay, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The samples a model was fitted on, from the log."""
    spec = replay.scenario.all_models[name]
    columns = replay.data.columns(spec)
    windows = replay.data.phase_windows(spec.fit)
    if not windows:
        raise ModelError(f"model {name!r}: its training phases are not complete in the log")
    return replay.data.model_samples(columns, windows)


def refit(replay: Replay, name: str) -> Any:
    """Fit model ``name`` again from the logged training samples, with the logged seed."""
    spec = replay.scenario.all_models[name]
    columns = replay.data.columns(spec)
    t, X, U = training_data(replay, name)
    return fit_model(spec, replay.scenario.seeds.random_state, t, X, U,
                                columns.feature_names, columns.input_names)


def compare_with_log(record: dict[str, Any], refitted: Any) -> tuple[bool, float, int]:
    """Compare a refitted model with the fitted arrays in its ``/model`` record.

    Returns (identical bit for bit, largest absolute difference, arrays compared).
    """
    identical, largest, compared = True, 0.0, 0
    for attribute in MODEL_ARRAYS:
        key = attribute.rstrip("_")
        if key not in record or not hasattr(refitted, attribute):
            continue
        logged = np.asarray(record[key], dtype=float)
        fitted = np.asarray(getattr(refitted, attribute), dtype=float)
        compared += 1
        if logged.shape != fitted.shape:
            return False, float("inf"), compared
        if not np.array_equal(logged, fitted):
            identical = False
            largest = max(largest, float(np.nanmax(np.abs(logged - fitted))))
    return identical and compared > 0, largest, compared


def replay_summary(replay: Replay) -> RunSummary:
    """The run's summary, recomputed from the log."""
    summary = summarize(replay.scenario, replay.data, replay.models, replay.tests,
                        replay.log.status)
    metrics = replay.log.metrics or {}
    # the unforced baseline is a second simulation of the live run, not in the log's streams
    for name, logged in (metrics.get("controllers") or {}).items():
        if not isinstance(logged, dict) or name not in summary.controllers:
            continue
        figures = summary.controllers[name]
        if logged.get("unforced"):
            figures["unforced"] = logged["unforced"]
            compare_with_baseline(figures)
        # how the live run's MPC solved (its formulation, compiled or not)
        solver = logged.get("solver") if isinstance(logged.get("solver"), dict) else {}
        for key in ("formulation", "compiled"):
            if key in solver:
                figures.setdefault("solver", {})[key] = solver[key]
        if isinstance(logged.get("verdict"), dict):  # computed before control, not streamed
            figures["verdict"] = logged["verdict"]
    if "wall_time" in metrics:
        summary.wall_time = metrics["wall_time"]
    if isinstance(metrics.get("ended_by"), dict):  # a plant that ended the live run
        summary.ended_by = metrics["ended_by"]
        summary.phases_not_run = list(metrics.get("phases_not_run") or [])
    errors = [e.message for e in replay.log.errors() if e.details.get("kind") != "run_end"]
    if metrics.get("error") or errors:
        summary.error = metrics.get("error") or errors[0]
    return summary


def format_analysis(replay: Replay) -> str:
    """The recomputed cluster analysis, a few lines per model."""
    lines = []
    for name, analysis in replay.analysis.items():
        P = np.asarray(analysis.get("transition_matrix"), dtype=float)
        which = "the model" if name == "model" else f"model {name}"
        lines.append(f"cluster analysis of {which} (recomputed from the log):")
        if P.ndim == 2 and P.size:
            successors = [f"{j}→{int(np.argmax(P[:, j]))}" for j in range(P.shape[1])
                          if P[:, j].sum() > 0]
            lines.append(f"  most likely transitions: {' '.join(successors)}")
        residence = analysis.get("residence_time")
        if residence is not None:
            lines.append("  residence time (fraction): "
                         + " ".join(f"{v:.2f}" for v in np.asarray(residence, dtype=float)))
        visits = analysis.get("mean_visit_duration")
        if visits is not None:
            lines.append(f"  mean visit [{replay.scenario.time_unit}]: "
                         + " ".join(f"{v:.3f}" for v in np.asarray(visits, dtype=float)))
        betweenness = analysis.get("betweenness")
        if betweenness is not None:
            lines.append("  betweenness: "
                         + " ".join(f"{v:.2f}" for v in np.asarray(betweenness, dtype=float)))
        if analysis.get("communities") is not None:
            groups = ["{" + ",".join(str(c) for c in g) + "}" for g in analysis["communities"]]
            lines.append(f"  communities: {' '.join(groups)}")
        if analysis.get("flippers") is not None:
            lines.append(f"  flipper clusters: {list(analysis['flippers'])}")
    return "\n".join(lines)


def export_csv(log: RunLog, directory: str | Path) -> list[Path]:
    """One CSV per plant channel: ``time`` then every input and output column.

    Inputs are those applied over the step ending at ``time`` (as logged); the file is the
    force-log format the log-replay plant reads.
    """
    directory = output_directory(directory, "--export-csv")
    written = []
    for name, plant in log.plants.items():
        path = directory / f"{name}.csv"
        header = ["time", *plant.input_names, *plant.output_names]
        table = np.column_stack([plant.t, plant.inputs, plant.outputs]) if plant.t.size else \
            np.empty((0, len(header)))
        try:
            np.savetxt(path, table, delimiter=",", header=",".join(header), comments="",
                       fmt="%.17g")
        except OSError as error:
            raise UsageError(f"--export-csv {directory}: cannot write {path.name}: "
                             f"{error.strerror or error}") from None
        written.append(path)
    return written


def export_images(log: RunLog, directory: str | Path) -> list[Path]:
    """Every logged image as ``<topic>/<time>.<format>`` (topic slashes become folders)."""
    directory = output_directory(directory, "--export-images")
    written = []
    for topic, images in log.images.items():
        folder = directory.joinpath(*topic.strip("/").split("/"))
        for t, data, image_format in images:
            path = folder / f"{t:013.6f}.{image_format or 'bin'}"
            try:
                folder.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
            except OSError as error:
                raise UsageError(f"--export-images {directory}: cannot write "
                                 f"{path.relative_to(directory)}: "
                                 f"{error.strerror or error}") from None
            written.append(path)
    return written

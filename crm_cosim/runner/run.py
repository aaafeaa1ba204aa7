"""Running a scenario: plants, orchestrator and observers are built, the phases run in
order, each model is fitted right after its last training phase, the controllers run, and
the summary is written to the log's ``/metrics``; every error finishes the log first."""

from __future__ import annotations

import datetime as _dt
import shutil
import signal
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim import __version__
from crm_cosim.control import excitation
from crm_cosim.control.targets import TargetError
from crm_cosim.cosim.protocols import Observer
from crm_cosim.errors import (
    ControllerError,
    CrmCosimError,
    ModelError,
    RunInterrupted,
    ScenarioError,
    error_line,
)
from crm_cosim.interrupts import InterruptGate
from crm_cosim.model.base import is_cluster_model
from crm_cosim.recording import MCAPRecorder
from crm_cosim.recording.images import ImageDirectoryRecorder
from crm_cosim.recording.live import LiveView, Pacer
from crm_cosim.runner.baseline import start_recording, unforced_baselines
from crm_cosim.runner.build import (
    ControllerGroup,
    build_controller,
    build_plants,
    build_signal,
)
from crm_cosim.runner.data import (
    ModelColumns,
    RunData,
)
from crm_cosim.runner.excited import connected_inputs, float_inputs
from crm_cosim.runner.fitting import cluster_analysis, evaluate_model, fit_model, k_selection_curve
from crm_cosim.runner.model_log import model_record
from crm_cosim.runner.observers import (
    ClusterStateWriter,
    ProgressBars,
    RecordingController,
    SampleStore,
    WarningsToLog,
    jsonish,
)
from crm_cosim.runner.plots import plots_from_arrays
from crm_cosim.runner.records import RunSummary
from crm_cosim.runner.summary import summarize
from crm_cosim.scenario import (
    ModelSpec,
    PhaseSpec,
    Scenario,
    check_plant_variables,
)
from crm_cosim.scenario.checks import PlantFileInfo


# ------------------------------------------------------------------------- the run
def package_versions() -> dict[str, str]:
    """Versions of crm-cosim and the libraries that shape its results (from the installed
    distributions' metadata, without importing them)."""
    from importlib import metadata

    versions = {"crm_cosim": __version__, "python": sys.version.split()[0]}
    for distribution in ("numpy", "scipy", "scikit-learn", "fmpy", "casadi", "mcap",
                         "foxglove-sdk", "networkx", "pydantic"):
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
    """What `run_scenario` returns."""

    summary: RunSummary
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
        #: per plant, its floating-point inputs (what an excitation drives by default)
        self.excitable: dict[str, set[str]] = {}
        self.plots = False
        self.progress: ProgressBars | None = None
        self.t = 0.0
        self.activity = "while starting the plants"  # what the run is doing (for Ctrl-C)
        self.image_dirs: dict[str, Path] = {}
        self.fit_seconds: dict[str, float] = {}
        self.image_recorders: list[ImageDirectoryRecorder] = []
        self.interrupts = InterruptGate()
        #: a plant that ended the run (an FMU that asked to terminate) and the phases
        #: that were not run after it
        self.ended_by: Any = None
        self.phases_not_run: list[str] = []


def run_scenario(scenario: Scenario, log_path: str | Path | None = None, *, record: bool = True,
                 quiet: bool = False, plots: str | Path | None = None,
                 live: LiveView | None = None, pace: float | None = None) -> RunResult:
    """Run every phase of a validated scenario; returns the summary.

    Raises the run's [`CrmCosimError`][crm_cosim.errors.CrmCosimError] (the log is finished first,
    with the error as an event); Ctrl-C (SIGINT) stops at the next step and raises
    [`RunInterrupted`][crm_cosim.errors.RunInterrupted]. Python warnings raised during a recorded
    run are written to ``/events``.  ``live`` shows every message of the log to Foxglove viewers as
    it is written (also without ``record``); ``pace`` holds the run to that multiple of real time.
    """
    sink = WarningsToLog()
    with warnings.catch_warnings():
        warnings.showwarning = sink.show
        return _run_scenario(scenario, log_path, record, quiet, plots, sink, live, pace)


def _run_scenario(scenario: Scenario, log_path: str | Path | None, record: bool, quiet: bool,
                  plots: str | Path | None, sink: WarningsToLog, live: LiveView | None,
                  pace: float | None) -> RunResult:
    from crm_cosim.cosim.orchestrator import Orchestrator

    wall_start = time.perf_counter()
    info = check_plant_variables(scenario)
    path = (Path(log_path) if log_path else default_log_path(scenario)) if record else None
    run = _Run(scenario, path, quiet)
    run.plots = bool(plots)
    observers: list[Observer] = [run.store]
    if record or live is not None:
        config = {"scenario": scenario.model_dump(mode="json"), "versions": package_versions(),
                  "seeds": scenario.seeds.model_dump(), "command": sys.argv,
                  "started_utc": _dt.datetime.now(_dt.UTC).isoformat(),
                  "fmus": {name: {"path": str(v.path), "fmi_version": v.fmi_version}
                           for name, v in info.items()}}
        run.recorder = sink.recorder = MCAPRecorder(path, config=config, finish_on_end=False,
                                                    live=live)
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
    if pace is not None:
        observers.append(Pacer(pace, stopping=lambda: run.interrupts.requested))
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
        for plant in plants:
            for notice in plant.notices:  # also logged as warning events at start
                print(f"crm-cosim: warning: {notice}", file=sys.stderr)
        run.plant_io = {plant.name: (list(plant.input_names), list(plant.output_names))
                        for plant in plants}
        run.excitable = {plant.name: float_inputs(plant) for plant in plants}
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
            if orchestrator.termination is not None:  # a plant ended the run: a normal end
                run.ended_by = orchestrator.termination
                run.phases_not_run = [p.name for p in scenario.phases[index + 1:]]
                for later in run.phases_not_run:
                    orchestrator.skip_phase(later)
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
                            spec, run.models[name], run.store.data(), run.columns[name],
                            scenario.prediction_horizon(name)))
            if run.ended_by is not None:
                break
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


def _conclude(scenario: Scenario, info: dict[str, PlantFileInfo], run: _Run,
              orchestrator: Any, error: BaseException | None, status: str,
              wall_start: float, plots: str | Path | None, path: Path | None,
              log_finished: Any) -> RunResult:
    """After the phases: the summary, ``/metrics``, the finished log (then
    ``log_finished()``), the figures; raises the run's error."""
    if orchestrator is not None and error is None:
        orchestrator.close(None)  # on_end for every observer; the log stays open for /metrics
    data = run_data(run)
    baselines = {}
    if error is None and run.controllers:
        try:
            baselines = unforced_baselines(scenario, info, data)
        except CrmCosimError as failure:  # the controlled run stands; say why it is missing
            if run.recorder is not None and not run.recorder.closed:
                run.recorder.log_event(run.t, "warning", "unforced baseline failed: "
                                       f"{failure.one_line()}", source="experiment")
    summary = summarize(scenario, data, run.models, run.tests, status, baselines)
    if run.ended_by is not None:  # where and why a plant ended the run
        summary.ended_by = {"plant": run.ended_by.plant, "t": run.ended_by.t,
                            "reason": run.ended_by.reason}
        summary.phases_not_run = list(run.phases_not_run)
    summary.wall_time = time.perf_counter() - wall_start
    for name, seconds in run.fit_seconds.items():  # wall time of each fit (the paper's
        if name in summary.models:                    # "computation time", Fig. A3C)
            summary.models[name]["fit_seconds"] = seconds
    for name, controller in run.controllers.items():  # how it solved: not in its records
        settings = controller.inner.mpc.config()
        if name in summary.controllers:
            summary.controllers[name].setdefault("solver", {}).update(
                formulation=settings["formulation"], compiled=settings["jit_active"])
            verdict = controller.inner.verdict_record()
            if verdict is not None:  # the target's feasibility verdict, before control
                summary.controllers[name]["verdict"] = verdict
    if error is not None:
        summary.error = error_line(error)
    t_end = float(getattr(orchestrator, "time", 0.0) or 0.0)
    if run.recorder is not None and not run.recorder.closed:
        run.recorder.write("/metrics", t_end or 0.0, summary.to_dict())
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


def mpc_columns(run: _Run) -> dict[str, dict[str, np.ndarray]]:
    from crm_cosim.recording.reader import record_table

    out = {}
    for name, controller in run.controllers.items():
        records = getattr(controller, "records", None)
        if records:
            out[name] = record_table([jsonish(record) for record in records])
    return out


def _phase_controller(run: _Run, phase: PhaseSpec, index: int) -> Any:
    scenario = run.scenario
    if phase.excitation is not None:
        signal_ = build_signal(phase.excitation, scenario.seeds.excitation)
        driven = connected_inputs(scenario, run.plant_io)
        inputs = phase.inputs or [f"{p}.{u}" for p, (ins, _) in run.plant_io.items()
                                  for u in ins if f"{p}.{u}" not in driven
                                  and u in run.excitable.get(p, ins)]
        return excitation.SignalController(inputs, [signal_] * len(inputs))
    if not phase.controllers:
        return None  # a free phase: the inputs keep their values
    controllers = []
    for name in phase.controllers:
        if name not in run.controllers:
            spec = scenario.all_controllers[name]
            model_spec = scenario.all_models[spec.model]
            if run.progress is not None:
                run.progress.message(f"{'':>12} preparing controller {name!r} (a compiled "
                                     "MPC is compiled once, a few seconds, then cached) ...")
            built = time.perf_counter()
            try:
                inner = build_controller(name, spec, run.models[spec.model], model_spec,
                                         run.analysis.get(spec.model))
            except ControllerError as error:  # e.g. a cluster the fitted model lacks
                key = "controller" if name == "controller" else f"controllers.{name}"
                where = f"{key}.target" if isinstance(error, TargetError) else key
                raise ScenarioError(f"{scenario.source}: {where}: {error.one_line()}") from None
            if run.progress is not None:
                run.progress.message(f"{'':>12} controller {name!r} ready in "
                                     f"{time.perf_counter() - built:.2f} s")
            _print_verdict(run, name, inner)
            run.controllers[name] = RecordingController(inner)
        controllers.append(run.controllers[name])
    return controllers[0] if len(controllers) == 1 else ControllerGroup(controllers)


def _print_verdict(run: _Run, name: str, controller: Any) -> None:
    """The target's feasibility verdict, one line on stderr before control starts (unless
    quiet; the controller logs it as an event when it starts)."""
    line = getattr(controller, "verdict_line", None)
    if not line or run.quiet:
        return
    who = "" if name == "controller" else f"controller {name!r}: "
    text = f"crm-cosim: {who}{line}"
    if run.progress is not None:
        run.progress.message(text)
    else:
        print(text, file=sys.stderr)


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
    data = run.store.data()
    columns = data.columns(spec)
    windows = data.phase_windows(spec.fit)
    t, X, U = data.model_samples(columns, windows)
    if len(t) < 10:
        raise ModelError(f"model {name!r}: only {len(t)} samples in phases "
                         f"{', '.join(spec.fit)}")
    if not np.all(np.isfinite(X)) or not np.all(np.isfinite(U)):
        raise ModelError(f"model {name!r}: the training samples contain NaN or Inf")
    if run.progress is not None:
        run.progress.message(f"{'':>12} fitting model {name!r} ({spec.type}) on {len(t)} "
                             "samples ...")
    t_fit = time.perf_counter()
    model = fit_model(spec, scenario.seeds.random_state, t, X, U, columns.feature_names,
                      columns.input_names)
    fit_seconds = time.perf_counter() - t_fit
    run.fit_seconds[name] = fit_seconds
    if run.progress is not None:
        run.progress.message(f"{'':>12} model {name!r} fitted in {fit_seconds:.2f} s")
    run.models[name], run.columns[name] = model, columns
    analysis = None
    if is_cluster_model(model):
        labels = np.asarray(model.assign(X), dtype=int)
        analysis = cluster_analysis(model, labels, float(t[1] - t[0]), scenario.seeds.random_state)
        run.analysis[name] = analysis
        if spec.k_selection or spec.n_clusters == "auto" or run.plots:
            run.k_curves[name] = k_selection_curve(X, spec, scenario.seeds.random_state)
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
            and is_cluster_model(model):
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
    return plots_from_arrays(directory, scenario, run_data(run), run.models, run.analysis,
                             run.k_curves)


def run_data(run: _Run) -> RunData:
    """The live run's signals, ``/mpc`` records and images as one `RunData`."""
    return run.store.data(mpc_columns(run), {r.plant: r.images for r in run.image_recorders})

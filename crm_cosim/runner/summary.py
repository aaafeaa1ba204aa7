"""The run summary from arrays (the same for a live run and a replayed log) and its table.

Why this module is long: each figure of the summary and the row that prints it are read
and changed together (a new figure is a key here and a row below).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from crm_cosim.control import metrics as control_metrics
from crm_cosim.control.mpc import feature_weight, training_range
from crm_cosim.model.base import is_cluster_model
from crm_cosim.runner.data import PlantArrays, RunData, control_windows, model_data
from crm_cosim.runner.fitting import model_summary
from crm_cosim.runner.records import RunSummary
from crm_cosim.runner.signals import (
    baseline_signals,
    compare_with_baseline,
    percent_change_is_meaningful,
    signal_statistics,
    window_samples,
)
from crm_cosim.scenario import (
    Scenario,
)


def summarize(scenario: Scenario, data: RunData, models: dict[str, Any],
              tests: dict[str, dict[str, Any]], status: str,
              unforced: dict[tuple[float, float], dict[str, PlantArrays]] | None = None
              ) -> RunSummary:
    """The run summary from arrays (the same for a live run and a replayed log).

    ``unforced`` holds the unforced baseline runs of `unforced_baselines`; a
    controller whose windows all have one gets an ``unforced`` entry with the same figures
    (J against the same reference, time to stay, lobe switches where the target has lobes,
    residence times, the plant's signals).  Every controller gets ``signals``: mean,
    standard deviation and dominant frequency of each output and input of its model's
    plant over its windows (`crm_cosim.runner.signals`), compared with its
    ``baseline_phase`` or else the unforced run.
    """
    phases = data.phases
    ends = [end for _, _, end in phases if end is not None]
    if any(end is None for _, _, end in phases):  # a truncated log: the open phase's data
        ends += [float(arrays[0][-1]) for arrays in data.arrays.values() if len(arrays[0])]
    starts = [start for _, start, _ in phases]
    summary = RunSummary(
        scenario=scenario.name, status=status, time_unit=scenario.time_unit,
        simulated_time=float(max(ends) - min(starts)) if ends else 0.0,
        phases=phase_signals(data),
        models={name: model_summary(scenario.all_models[name], model, tests.get(name, {}))
                for name, model in models.items()})
    for name, spec in scenario.all_controllers.items():
        model_spec = scenario.all_models[spec.model]
        windows = control_windows(scenario, name, phases)
        if not windows or spec.model not in models:
            continue
        columns = data.columns(model_spec)
        t, X, U = data.model_samples(columns, windows)
        if not len(t):
            continue
        records = data.mpc.get(name, {})
        cluster_model = models[spec.model] if is_cluster_model(models[spec.model]) \
            else next((m for m in models.values() if is_cluster_model(m)), None)
        labels, K = None, None
        if cluster_model is not None and len(X) and \
                cluster_model.centroids_.shape[1] == X.shape[1]:
            labels = np.asarray(cluster_model.assign(X), dtype=int)
            K = int(cluster_model.centroids_.shape[0])
        lobe_feature = _lobe_feature(spec.target, model_spec.features)
        Q = cost_weight(spec, models[spec.model], X.shape[1])
        figures = control_summary(t, X, U, records, Q=Q, R_u=spec.R_u, R_du=spec.R_du,
                                  reach_radius=spec.reach_radius, labels=labels, n_clusters=K,
                                  lobe_feature=lobe_feature)
        figures["solver"] = solver_summary(records)
        figures["reach_radius"] = spec.reach_radius
        if math.isinf(windows[-1][1]):  # a log cut in this phase: summarised up to the cut
            figures["cut_at"] = float(t[-1])
        plant = columns.plant
        figures["signals"] = signal_statistics(window_samples(data.arrays[plant], windows),
                                               data.names[plant], plant)
        if spec.baseline_phase is not None:
            phase_windows = data.phase_windows([spec.baseline_phase])
            if phase_windows:
                figures["baseline_phase"] = {
                    "phase": spec.baseline_phase,
                    "signals": signal_statistics(
                        window_samples(data.arrays[plant], phase_windows),
                        data.names[plant], plant)}
        if unforced and all(w in unforced for w in windows):
            tb, Xb, Ub = (np.concatenate(parts) for parts in zip(
                *(model_data(unforced[w][columns.plant], columns, [w]) for w in windows),
                strict=True))
            labels_b = None if labels is None else np.asarray(cluster_model.assign(Xb),
                                                              dtype=int)
            # the controlled run's references; its cluster columns are not the baseline's
            reference_records = {k: v for k, v in records.items() if k != "cluster"}
            baseline = control_summary(tb, Xb, Ub, reference_records, Q=Q, R_u=spec.R_u,
                                       R_du=spec.R_du, reach_radius=spec.reach_radius,
                                       labels=labels_b, n_clusters=K,
                                       lobe_feature=lobe_feature)
            figures["unforced"] = {k: v for k, v in baseline.items()
                                   if k not in ("target", "target_switches")}
            figures["unforced"]["signals"] = signal_statistics(
                [part for w in windows for part in window_samples(unforced[w][plant], [w])],
                data.names[plant], plant)
        compare_with_baseline(figures)
        summary.controllers[name] = figures
    return summary


def phase_signals(data: RunData) -> dict[str, dict[str, Any]]:
    """Per finished phase and plant: mean, standard deviation and dominant frequency of
    every output and input over the phase's steps (what an open-loop study, such as a
    sweep of forcings, compares; `crm_cosim.runner.signals.signal_statistics`)."""
    out: dict[str, dict[str, Any]] = {}
    for name, start, end in data.phases:
        if end is None:
            continue
        out[name] = {plant: {kind: stats for kind, stats in signal_statistics(
                         window_samples(arrays, [(start, end)]), data.names[plant],
                         plant).items() if kind in ("outputs", "inputs")}
                     for plant, arrays in data.arrays.items()}
    return out


def cost_weight(spec: Any, model: Any, n_features: int) -> np.ndarray:
    """The controller's tracking weight on features in original units, as its MPC applies
    it: ``Q``, or ``S⁻¹ Q S⁻¹`` (the model's training ranges) for ``feature_scaling =
    "minmax"``; Kaiser's J of the summary uses it."""
    Q = np.asarray(spec.Q, dtype=float)
    Q = Q * np.eye(n_features) if Q.ndim == 0 else (np.diag(Q) if Q.ndim == 1 else Q)
    if getattr(spec, "feature_scaling", "none") == "minmax":
        return feature_weight(Q, training_range(model, n_features))
    return Q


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


def reference_trajectory(t: np.ndarray, mpc: dict[str, np.ndarray], n_features: int,
                         key: str = "point") -> np.ndarray:
    """The target point in force at each time ``t`` (held between solves; NaN when the
    controller was inactive or before its first solve); ``key`` names another point of the
    records' target description: ``"requested"`` (the point or centroid as requested),
    ``"admissible"`` (the model's nearest admissible steady state)."""
    reference = np.full((len(t), n_features), np.nan)
    if not mpc or "t" not in mpc or "target" not in mpc:
        return reference
    times = np.asarray(mpc["t"], dtype=float)
    points = np.full((len(times), n_features), np.nan)
    for i, target in enumerate(mpc["target"]):
        active = mpc.get("active")
        if active is not None and not bool(active[i]):
            continue
        point = target.get(key) if isinstance(target, dict) else None
        if point is not None and len(point) == n_features:
            points[i] = np.asarray([np.nan if v is None else v for v in point], dtype=float)
    index = np.searchsorted(times, t + 1e-12, side="right") - 1
    ok = index >= 0
    reference[ok] = points[index[ok]]
    return reference


def control_summary(t: np.ndarray, X: np.ndarray, U: np.ndarray, mpc: dict[str, np.ndarray],
                    Q: Any = 1.0, R_u: Any = 1e-3, R_du: Any = 1e-3, reach_radius: float = 1.0,
                    labels: np.ndarray | None = None, n_clusters: int | None = None,
                    lobe_feature: int | None = None) -> dict[str, Any]:
    """Closed-loop figures of one controller over its control phase(s).

    ``t``, ``X`` (features), ``U`` (inputs applied from each sample on) are the plant's
    samples; ``mpc`` the controller's record columns.  ``lobe_feature`` (the column whose
    sign tells the lobe, for targets defined by lobes) adds ``lobe_switches``.
    """
    reference = reference_trajectory(t, mpc, X.shape[1])
    active = np.all(np.isfinite(reference), axis=1)
    figures: dict[str, Any] = {"samples": int(len(t)), "active_samples": int(active.sum())}
    if mpc and "target" in mpc and len(mpc["target"]):
        figures["target"] = _describe_target(mpc["target"][-1])
    if active.any():
        J = control_metrics.kaiser_cost(X[active], U[active], reference[active], Q=Q,
                                        R_u=R_u, R_du=R_du)
        distance = control_metrics.distance_to(X, reference)
        figures["J"] = J
        figures["time_to_target"] = control_metrics.time_to_reach(t, X, reference,
                                                                  reach_radius, active)
        figures["time_to_stay"] = control_metrics.time_to_stay(t, X, reference, reach_radius,
                                                               active)
        figures["final_distance"] = float(distance[active][-1])
        # for targets that can be approached but not held (issue 4: off-attractor point)
        recent = active & (t >= t[active][-1] - 2.0 - 1e-9)
        figures["mean_distance_last_2s"] = float(distance[recent].mean())
        figures.update(_distances_to(t, X, mpc, active))
    else:
        figures.update(J=math.nan, time_to_target=math.inf, time_to_stay=math.inf,
                       final_distance=math.nan, mean_distance_last_2s=math.nan)
    targets = mpc.get("target") if mpc else None
    if targets is not None and len(targets) and "cluster" in mpc:
        target_cluster = np.array([tg.get("cluster", np.nan) if isinstance(tg, dict) else np.nan
                                   for tg in targets], dtype=float)
        if np.isfinite(target_cluster).any():
            figures["time_to_target"] = control_metrics.time_to_cluster(
                np.asarray(mpc["t"], dtype=float) - t[0], np.asarray(mpc["cluster"], float),
                target_cluster)
            changes = np.flatnonzero(np.diff(target_cluster[np.isfinite(target_cluster)]) != 0)
            figures["target_switches"] = int(changes.size)
    figures["effort"] = control_metrics.input_effort(U)
    if lobe_feature is not None:
        figures["lobe_switches"] = control_metrics.lobe_switches(X, feature=lobe_feature)
    if labels is not None and n_clusters and active.any() and targets is not None:
        figures.update(_residence_after_entry(labels, targets, active))
    if labels is not None and n_clusters:
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        residence = control_metrics.residence_times(labels, n_clusters, dt)
        figures["residence"] = [float(v) for v in residence.fraction]
        if len(labels):  # where the plant was when the controller took over
            figures["start_cluster"] = int(labels[0])
            figures["start_state"] = [float(v) for v in X[0]]
    return figures


def _distances_to(t: np.ndarray, X: np.ndarray, mpc: dict[str, np.ndarray],
                  active: np.ndarray) -> dict[str, float]:
    """The final and the last 2 s mean distance to the requested target and to the
    admissible one, when the records name them (a target with a feasibility verdict):
    ``final_distance_requested``, ``mean_distance_last_2s_admissible``, ..."""
    out = {}
    for key in ("requested", "admissible"):
        point = reference_trajectory(t, mpc, X.shape[1], key)
        known = active & np.all(np.isfinite(point), axis=1)
        if not known.any():
            continue
        distance = control_metrics.distance_to(X, point)
        recent = known & (t >= t[known][-1] - 2.0 - 1e-9)
        out[f"final_distance_{key}"] = float(distance[known][-1])
        out[f"mean_distance_last_2s_{key}"] = float(distance[recent].mean())
    return out


def _residence_after_entry(labels: np.ndarray, targets: Sequence[Any],
                           active: np.ndarray) -> dict[str, Any]:
    """For a target of one cluster throughout (not a tour): that cluster
    (``target_cluster``) and the fraction of the active samples from the first one in it on
    that are in it (``residence_after_entry``, 0 when it is never entered), the paper's
    measure of cluster control."""
    clusters = {tg.get("cluster") for tg in targets if isinstance(tg, dict)}
    if len(clusters) != 1 or None in clusters:
        return {}
    cluster = int(clusters.pop())
    return {"target_cluster": cluster, "residence_after_entry":
            control_metrics.residence_after_entry(np.asarray(labels)[active], cluster)}


def _describe_target(target: Any) -> str:
    if not isinstance(target, dict):
        return str(target)
    kind = str(target.get("kind", "target")).replace("Target", "").lower() or "target"
    held = ""  # an admissible steady state tracked instead of the requested point
    requested = target.get("requested")
    if target.get("admissible") is not None and target.get("point") == target["admissible"] \
            and _point_text(target["admissible"]) != _point_text(requested or []):
        held = f", held at {_point_text(target['admissible'])}"
    if "cluster" in target and target["cluster"] is not None:
        text = f"{kind} → cluster {target['cluster']}"
        if target.get("sequence"):
            text += f" (tour {'-'.join(str(c) for c in target['sequence'])})"
        if target.get("flipper_cluster") is not None:
            text += f" via flipper {target['flipper_cluster']}"
        return text + held
    point = target.get("requested") or target.get("point")
    if point:
        return f"{kind} {_point_text(point)}{held}"
    return kind


def _point_text(point: Sequence[Any]) -> str:
    return f"({', '.join(f'{v:.3g}' for v in point if v is not None)})"


def solver_summary(mpc: dict[str, np.ndarray]) -> dict[str, Any]:
    """Solve-time statistics (active solves only) and failures of one controller."""
    if not mpc or "solve_time" not in mpc:
        return {"solves": 0, "median_ms": math.nan, "p99_ms": math.nan, "failures": 0,
                "fallbacks": 0}
    times = np.asarray(mpc["solve_time"], dtype=float)
    solved = np.isfinite(times)
    success = mpc.get("success")
    failures = 0 if success is None else int(sum(1 for v, ok in zip(success, solved,
                                                                     strict=True)
                                                 if ok and not bool(v)))
    fallback = mpc.get("fallback")
    fallbacks = 0 if fallback is None else int(sum(1 for v in fallback if isinstance(v, str)))
    iterations = mpc.get("iterations")
    return {
        "solves": int(solved.sum()),
        "median_ms": float(np.median(times[solved]) * 1e3) if solved.any() else math.nan,
        "p99_ms": float(np.percentile(times[solved], 99) * 1e3) if solved.any() else math.nan,
        "failures": failures,
        "fallbacks": fallbacks,
        "median_iterations": float(np.nanmedian(np.asarray(iterations, dtype=float)[solved]))
        if iterations is not None and solved.any() else math.nan,
    }


# ---------------------------------------------------------------------------- formatting
def _fmt(value: Any, unit: str = "", digits: int = 4) -> str:
    if value is None:
        return "—"
    if isinstance(value, float):
        if math.isnan(value):
            return "—"
        if math.isinf(value):
            return "never"
        return f"{value:.{digits}g}{unit}"
    return f"{value}{unit}"


def _signal_rows(label: str, control: dict[str, Any], unit: str
                 ) -> list[tuple[str, str, str]]:
    """Rows of a controller's plant signals: each output's and input's mean ± std and
    dominant frequency, with the baseline's figures and the change against it."""
    signals = control.get("signals")
    if not signals:
        return []
    baseline = baseline_signals(control) or {}
    source = str(signals.get("baseline", "")).removeprefix("phase ")
    change = signals.get("change", {})
    per = f" per{unit}"
    rows = []
    for group in ("outputs", "inputs"):
        for name, now in signals.get(group, {}).items():
            before = baseline.get(group, {}).get(name)
            spread = f"{_fmt(now['mean'])} ± {_fmt(now['std'], digits=3)}"
            if before is not None:
                spread += (f"; {source} {_fmt(before['mean'])} ± "
                           f"{_fmt(before['std'], digits=3)}")
                if name in change:
                    delta = change[name]
                    delta = {key: math.nan if value is None else value
                             for key, value in delta.items()}
                    percent = f" ({delta['mean_percent']:+.2f} %)" \
                        if percent_change_is_meaningful(before) \
                        and math.isfinite(delta["mean_percent"]) else ""
                    spread += f": Δmean {delta['mean']:+.4g}{percent}"
                    if math.isfinite(delta["std_ratio"]):
                        spread += f", std ×{_fmt(delta['std_ratio'], digits=3)}"
            rows.append((label, f"{name}: mean ± std", spread))
            frequency = _frequency_text(now, before, source, per)
            if frequency:
                rows.append((label, f"{name}: dominant frequency", frequency))
    return rows


def _oscillates(figures: dict[str, Any] | None) -> bool:
    frequency = (figures or {}).get("frequency")
    return frequency is not None and math.isfinite(frequency) and frequency > 0


def _frequency_text(now: dict[str, Any], before: dict[str, Any] | None, source: str,
                    per: str) -> str:
    """A signal's dominant frequency (and its baseline's), or ``""`` when neither
    oscillates (a constant signal, or one without two periods in the window)."""
    if not _oscillates(now) and not _oscillates(before):
        return ""
    text = _fmt(now["frequency"], per) if _oscillates(now) else "no oscillation"
    if before is not None:
        text += f"; {source} " + (_fmt(before["frequency"], per) if _oscillates(before)
                                  else "no oscillation")
    return text


def _model_label(name: str, model: dict[str, Any]) -> str:
    """``model (crm)`` for the default ``[model]``, ``model sindy (sindy)`` for a named one."""
    kind = f" ({model.get('type')})" if model.get("type") else ""
    return f"model{kind}" if name == "model" else f"model {name}{kind}"


def _control_label(name: str) -> str:
    """``control`` for the default ``[controller]``, ``control crm_mpc`` for a named one."""
    return "control" if name == "controller" else f"control {name}"


def _valid_time_text(figures: dict[str, Any], unit: str) -> str:
    """``5.252 s of the 10 s phase``, or ``the whole 10 s phase`` when the prediction never
    left the tolerance (it spans from the phase's first sample to its last)."""
    length = figures.get("phase_length", figures.get("duration"))
    valid, spanned = figures.get("valid_time"), figures.get("duration")
    phase = f"the {_fmt(length, unit)} phase"
    if valid is not None and spanned is not None and valid >= spanned - 1e-12 and spanned > 0:
        return f"the whole {_fmt(length, unit)} phase"
    return f"{_fmt(valid, unit)} of {phase}"


#: the summary's rows fit this many columns; a longer value wraps under itself
WIDTH = 100


def _table(rows: Sequence[tuple[str, str, str]], width: int = WIDTH) -> list[str]:
    """The rows as lines of at most ``width`` columns: section and key left-aligned in
    columns, the value wrapped at spaces (never the label) and continued under itself."""
    import textwrap

    widths = [max(len(row[i]) for row in rows) for i in range(2)]
    indent = 2 + widths[0] + 2 + widths[1] + 2
    room = max(width - indent, 24)
    lines, previous = [], None
    for section, key, value in rows:
        shown = section if section != previous else ""
        previous = section
        parts = textwrap.wrap(value, room, break_long_words=False,
                              break_on_hyphens=False) or [""]
        lines.append(f"  {shown:<{widths[0]}}  {key:<{widths[1]}}  {parts[0]}".rstrip())
        lines.extend(" " * indent + part for part in parts[1:])
    return lines


def format_summary(summary: RunSummary, include_wall_time: bool = True) -> str:
    """The summary table printed by ``run`` and ``replay``."""
    unit = f" {summary.time_unit}"  # of the scenario's time axis
    lines = [f"scenario {summary.scenario}: {summary.status}, "
             f"{_fmt(summary.simulated_time, unit)} simulated"]
    rows: list[tuple[str, str, str]] = []
    for name, model in summary.models.items():
        label = _model_label(name, model)
        if model.get("K") is not None:
            rows.append((label, "clusters K", _fmt(model.get("K"))))
        rows.append((label, "library terms (all → kept)",
                     f"{_fmt(model.get('library_terms'))} → "
                     f"{_fmt(model.get('library_terms_kept'))}"))
        for phase, figures in model.get("test", {}).items():
            rows.append((label, f"{phase}: prediction NRMSE", _fmt(figures.get("nrmse"))))
            rows.append((label, f"{phase}: valid prediction time",
                         _valid_time_text(figures, unit)))
            if figures.get("horizon_nrmse") is not None:
                names = figures.get("features") or [
                    f"x{i}" for i in range(len(figures["horizon_nrmse"]))]
                rows.append((label, f"{phase}: NRMSE {_fmt(figures.get('horizon'), unit)} "
                             "ahead (controller horizon)", ", ".join(
                                 f"{feature} {_fmt(value, digits=3)}" for feature, value
                                 in zip(names, figures["horizon_nrmse"], strict=False))))
    for name, control in summary.controllers.items():
        label = _control_label(name)
        if control.get("cut_at") is not None:
            rows.append((label, "log cut in this phase", "summarised up to t = "
                         f"{_fmt(control['cut_at'], unit)}"))
        rows.append((label, "target", str(control.get("target", "—"))))
        verdict = control.get("verdict")
        if isinstance(verdict, dict) and verdict.get("line"):
            rows.append((label, "feasibility verdict", str(verdict["line"])))
        rows.append((label, "time to target", _fmt(control.get("time_to_target"), unit)))
        if "time_to_stay" in control:
            radius = float(control.get("reach_radius", 1.0))
            rows.append((label, f"time to stay within {radius!r}",
                         _fmt(control.get("time_to_stay"), unit)))
        if control.get("target_switches") is not None:
            rows.append((label, "target switches (hops)", _fmt(control["target_switches"])))
        rows.append((label, "final distance", _fmt(control.get("final_distance"))))
        if "mean_distance_last_2s" in control:
            rows.append((label, f"mean distance, last 2{unit}",
                         _fmt(control.get("mean_distance_last_2s"))))
        for which in ("requested", "admissible"):  # a target with a feasibility verdict
            if f"final_distance_{which}" in control:
                rows.append((label, f"distance to {which}",
                             f"final {_fmt(control.get(f'final_distance_{which}'))}, mean "
                             f"last 2{unit} "
                             f"{_fmt(control.get(f'mean_distance_last_2s_{which}'))}"))
        rows.append((label, "Kaiser's J", _fmt(control.get("J"))))
        rows.append((label, "effort Σu²", _fmt(control.get("effort"))))
        if "lobe_switches" in control:
            rows.append((label, "lobe switches", _fmt(control["lobe_switches"])))
        if control.get("residence_after_entry") is not None:
            rows.append((label, f"residence in cluster {control.get('target_cluster')} "
                         "after entry", _fmt(control["residence_after_entry"], digits=3)))
        if control.get("residence") is not None:
            rows.append((label, "residence (fraction per cluster)",
                         " ".join(f"{v:.2f}" for v in control["residence"])))
        unforced = control.get("unforced")
        if unforced:
            rows.append((label, "unforced: Kaiser's J", _fmt(unforced.get("J"))))
            rows.append((label, "unforced: final distance",
                         _fmt(unforced.get("final_distance"))))
            rows.append((label, f"unforced: mean distance, last 2{unit}",
                         _fmt(unforced.get("mean_distance_last_2s"))))
            if "lobe_switches" in unforced:
                rows.append((label, "unforced: lobe switches",
                             _fmt(unforced["lobe_switches"])))
            if unforced.get("residence_after_entry") is not None:
                rows.append((label, "unforced: residence after entry",
                             _fmt(unforced["residence_after_entry"], digits=3)))
            if unforced.get("residence") is not None:
                rows.append((label, "unforced: residence (fraction per cluster)",
                             " ".join(f"{v:.2f}" for v in unforced["residence"])))
        rows += _signal_rows(label, control, unit)
        solver = control.get("solver", {})
        if solver.get("formulation"):
            rows.append((label, "MPC", solver["formulation"].replace("_", " ")
                         + (", compiled" if solver.get("compiled") else
                            ", CasADi virtual machine")))
        rows.append((label, "solves (failures/fallbacks)",
                     f"{_fmt(solver.get('solves'))} ({_fmt(solver.get('failures'))}/"
                     f"{_fmt(solver.get('fallbacks'))})"))
        rows.append((label, "solve time median / p99",
                     f"{_fmt(solver.get('median_ms'), ' ms', 3)} / "
                     f"{_fmt(solver.get('p99_ms'), ' ms', 3)}"))
    if not summary.controllers:  # an open-loop run: what each phase's signals did
        free_run = not summary.models  # nothing else to say: the outputs in full
        for phase, plants in summary.phases.items():
            for plant, groups in plants.items():
                label = f"phase {phase} ({plant})"
                for name, figures in groups.get("outputs", {}).items():
                    rows.append((label, f"{name}: mean ± std",
                                 f"{_fmt(figures['mean'])} ± {_fmt(figures['std'], digits=3)}"))
                    if free_run and "min" in figures:
                        rows.append((label, f"{name}: min / max / final",
                                     f"{_fmt(figures['min'])} / {_fmt(figures['max'])} / "
                                     f"{_fmt(figures['final'])}"))
    if summary.ended_by:
        ended_by = summary.ended_by
        rows.append(("run", "ended by", f"plant {ended_by.get('plant')!r} at t = "
                     f"{_fmt(ended_by.get('t'), unit)}: {ended_by.get('reason')}"))
        rows.append(("run", "phases not run", ", ".join(summary.phases_not_run) or "none"))
    if summary.error:
        rows.append(("run", "error", summary.error))
    if include_wall_time and summary.wall_time is not None:
        rows.append(("run", "wall time", _fmt(summary.wall_time, " s", 3)))
    if not rows:
        return lines[0]
    return "\n".join(lines + _table(rows))

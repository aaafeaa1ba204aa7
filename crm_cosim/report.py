"""Summaries and figures of a run, from arrays (a live run or a log read back).

Everything here is pure numpy (and matplotlib for the figures): the experiment and the
replay hand in arrays and fitted models, so that a run's summary and the summary of its
log are computed by the same code.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.control import metrics as control_metrics
from crm_cosim.errors import UsageError

# ---------------------------------------------------------------------------- metrics


def prediction_metrics(model: Any, t: np.ndarray, X: np.ndarray, U: np.ndarray,
                       tolerance: float = 0.2) -> dict[str, float]:
    """Open-loop prediction of ``model`` from ``X[0]`` under ``U`` against ``X``.

    ``nrmse``: RMS error over the RMS deviation of the data from its mean (1 = no better
    than the mean).  ``valid_time``: time until the error first exceeds ``tolerance``
    times that scale (the whole window if it never does).
    """
    if len(t) < 2:
        return {"nrmse": math.nan, "valid_time": 0.0, "duration": 0.0}
    predicted = np.asarray(model.predict(X[0], U, t), dtype=float)
    scale = float(np.sqrt(np.mean(np.sum((X - X.mean(axis=0)) ** 2, axis=1))))
    error = np.sqrt(np.sum((predicted - X) ** 2, axis=1))
    error = np.where(np.isfinite(error), error, np.inf)
    nrmse = float(np.sqrt(np.mean(np.minimum(error, 1e12) ** 2)) / scale) if scale > 0 \
        else math.nan
    bad = np.flatnonzero(error > tolerance * scale)
    valid = float((t[bad[0]] if bad.size else t[-1]) - t[0])
    return {"nrmse": nrmse, "valid_time": valid, "duration": float(t[-1] - t[0])}


def reference_trajectory(t: np.ndarray, mpc: dict[str, np.ndarray], n_features: int
                         ) -> np.ndarray:
    """The target point in force at each time ``t`` (held between solves; NaN when the
    controller was inactive or before its first solve)."""
    reference = np.full((len(t), n_features), np.nan)
    if not mpc or "t" not in mpc or "target" not in mpc:
        return reference
    times = np.asarray(mpc["t"], dtype=float)
    points = np.full((len(times), n_features), np.nan)
    for i, target in enumerate(mpc["target"]):
        active = mpc.get("active")
        if active is not None and not bool(active[i]):
            continue
        point = target.get("point") if isinstance(target, dict) else None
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
    summary: dict[str, Any] = {"samples": int(len(t)), "active_samples": int(active.sum())}
    if mpc and "target" in mpc and len(mpc["target"]):
        summary["target"] = _describe_target(mpc["target"][-1])
    if active.any():
        J = control_metrics.kaiser_cost(X[active], U[active], reference[active], Q=Q,
                                        R_u=R_u, R_du=R_du)
        distance = np.linalg.norm(X - reference, axis=1)
        inside = np.flatnonzero(active & (distance <= reach_radius))
        summary["J"] = J
        summary["time_to_target"] = float(t[inside[0]] - t[0]) if inside.size else math.inf
        # reach *and stay*: after the last active sample outside the radius
        outside = np.flatnonzero(active & ~(distance <= reach_radius))
        last_active = np.flatnonzero(active)[-1]
        if distance[last_active] > reach_radius:
            summary["time_to_stay"] = math.inf
        else:
            first = np.flatnonzero(active)[0] if outside.size == 0 else outside[-1] + 1
            summary["time_to_stay"] = float(t[first] - t[0])
        summary["final_distance"] = float(distance[active][-1])
        # for targets that can be approached but not held (issue 4: off-attractor point)
        recent = active & (t >= t[active][-1] - 2.0 - 1e-9)
        summary["mean_distance_last_2s"] = float(distance[recent].mean())
    else:
        summary.update(J=math.nan, time_to_target=math.inf, time_to_stay=math.inf,
                       final_distance=math.nan, mean_distance_last_2s=math.nan)
    targets = mpc.get("target") if mpc else None
    if targets is not None and len(targets) and "cluster" in mpc:
        target_cluster = np.array([tg.get("cluster", np.nan) if isinstance(tg, dict) else np.nan
                                   for tg in targets], dtype=float)
        if np.isfinite(target_cluster).any():
            # a record's target is described after the target advanced, so a reached
            # cluster shows as a switch of target cluster
            previous = np.concatenate([[target_cluster[0]], target_cluster[:-1]])
            assigned = np.asarray(mpc["cluster"], dtype=float)
            reached = np.flatnonzero((assigned == target_cluster) | (assigned == previous)
                                     & (previous != target_cluster))
            times = np.asarray(mpc["t"], dtype=float)
            summary["time_to_target"] = float(times[reached[0]] - t[0]) if reached.size \
                else math.inf
            changes = np.flatnonzero(np.diff(target_cluster[np.isfinite(target_cluster)]) != 0)
            summary["target_switches"] = int(changes.size)
    summary["effort"] = control_metrics.input_effort(U)
    if lobe_feature is not None:
        summary["lobe_switches"] = control_metrics.lobe_switches(X, feature=lobe_feature)
    if labels is not None and n_clusters:
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
        residence = control_metrics.residence_times(labels, n_clusters, dt)
        summary["residence"] = [float(v) for v in residence.fraction]
    return summary


def _describe_target(target: Any) -> str:
    if not isinstance(target, dict):
        return str(target)
    kind = str(target.get("kind", "target")).replace("Target", "").lower() or "target"
    if "cluster" in target and target["cluster"] is not None:
        text = f"{kind} → cluster {target['cluster']}"
        if target.get("sequence"):
            text += f" (tour {'-'.join(str(c) for c in target['sequence'])})"
        if target.get("flipper_cluster") is not None:
            text += f" via flipper {target['flipper_cluster']}"
        return text
    point = target.get("point")
    if point:
        return f"{kind} ({', '.join(f'{v:.3g}' for v in point if v is not None)})"
    return kind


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


def format_summary(summary: dict[str, Any], include_wall_time: bool = True) -> str:
    """The summary table printed by ``run`` and ``replay``."""
    unit = f" {summary.get('time_unit') or 's'}"  # of the scenario's time axis
    lines = [f"scenario {summary.get('scenario', '?')}: {summary.get('status', '?')}, "
             f"{_fmt(summary.get('simulated_time'), unit)} simulated"]
    rows: list[tuple[str, str, str]] = []
    for name, model in summary.get("models", {}).items():
        label = f"model {name} ({model.get('type')})"
        if model.get("K") is not None:
            rows.append((label, "clusters K", _fmt(model.get("K"))))
        rows.append((label, "library terms (all → kept)",
                     f"{_fmt(model.get('library_terms'))} → "
                     f"{_fmt(model.get('library_terms_kept'))}"))
        for phase, figures in model.get("test", {}).items():
            rows.append((label, f"{phase}: prediction NRMSE", _fmt(figures.get("nrmse"))))
            rows.append((label, f"{phase}: valid prediction time",
                         f"{_fmt(figures.get('valid_time'), unit)} of "
                         f"{_fmt(figures.get('duration'), unit)}"))
    for name, control in summary.get("controllers", {}).items():
        label = f"control {name}"
        if control.get("cut_at") is not None:
            rows.append((label, "log cut in this phase", "summarised up to t = "
                         f"{_fmt(control['cut_at'], unit)}"))
        rows.append((label, "target", str(control.get("target", "—"))))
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
        rows.append((label, "Kaiser's J", _fmt(control.get("J"))))
        rows.append((label, "effort Σu²", _fmt(control.get("effort"))))
        if "lobe_switches" in control:
            rows.append((label, "lobe switches", _fmt(control["lobe_switches"])))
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
            if unforced.get("residence") is not None:
                rows.append((label, "unforced: residence (fraction per cluster)",
                             " ".join(f"{v:.2f}" for v in unforced["residence"])))
        solver = control.get("solver", {})
        rows.append((label, "solves (failures/fallbacks)",
                     f"{_fmt(solver.get('solves'))} ({_fmt(solver.get('failures'))}/"
                     f"{_fmt(solver.get('fallbacks'))})"))
        rows.append((label, "solve time median / p99",
                     f"{_fmt(solver.get('median_ms'), ' ms', 3)} / "
                     f"{_fmt(solver.get('p99_ms'), ' ms', 3)}"))
    if summary.get("error"):
        rows.append(("run", "error", str(summary["error"])))
    if include_wall_time and summary.get("wall_time") is not None:
        rows.append(("run", "wall time", _fmt(summary.get("wall_time"), " s", 3)))
    if not rows:
        return lines[0]
    width = [max(len(r[i]) for r in rows) for i in range(2)]
    previous = None
    for section, key, value in rows:
        shown = section if section != previous else ""
        previous = section
        lines.append(f"  {shown:<{width[0]}}  {key:<{width[1]}}  {value}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- figures
def output_directory(path: str | Path, option: str) -> Path:
    """Create the output folder of ``option`` (e.g. ``--plots``) if needed; a path that is a
    file, or a folder that cannot be created or written, is one :class:`UsageError` line."""
    import os

    directory = Path(path)
    if directory.exists() and not directory.is_dir():
        raise UsageError(f"{option} {path}: not a directory (a file of that name exists)")
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise UsageError(f"{option} {path}: cannot create the directory: "
                         f"{error.strerror or error}") from None
    if not os.access(directory, os.W_OK | os.X_OK):
        raise UsageError(f"{option} {path}: the directory is not writable")
    return directory


def _cluster_image_figure(plt: Any, name: str, model: Any,
                          chosen: Sequence[tuple[int, float, bytes]],
                          features: Sequence[str]) -> Any:
    """A panel per cluster: the recorded image closest to its centroid."""
    import io

    from matplotlib.image import imread

    columns = min(5, len(chosen))
    rows = -(-len(chosen) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(3.2 * columns, 1.9 * rows + 0.4),
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (k, t, data) in zip(axes.ravel(), chosen, strict=False):
        try:
            ax.imshow(imread(io.BytesIO(data)))
        except (OSError, ValueError, SyntaxError):  # a damaged image stays an empty panel
            ax.text(0.5, 0.5, "unreadable image", ha="center", transform=ax.transAxes)
        centroid = np.asarray(model.centroids_)[k]
        where = ", ".join(f"{f}={v:.3g}" for f, v in zip(features, centroid, strict=False))
        ax.set_title(f"cluster {k} (t={t:g})\n{where}", fontsize=7)
    fig.suptitle(f"{name}: recorded image closest to each cluster centroid")
    return fig


def write_plots(directory: str | Path, *, models: dict[str, Any],
                data: dict[str, dict[str, np.ndarray]], analysis: dict[str, Any],
                controls: dict[str, dict[str, np.ndarray]],
                k_curves: dict[str, dict[str, Sequence[float]]] | None = None,
                time_unit: str = "s") -> list[Path]:
    """PNG figures like the paper's; returns the files written.

    ``data[model]`` holds ``t_train, X_train, U_train, t_test, X_test, U_test`` and the
    model predictions ``P_train, P_test``; ``analysis[model]`` the cluster analysis dict
    (``transition_matrix``, ``residence_time``, ``betweenness``); ``controls[name]`` has
    ``t, X, U, reference`` and the ``features`` and ``inputs`` names of each controller;
    ``data[model]["cluster_images"]`` the image closest to each centroid
    (``(cluster, t, bytes)`` or ``None``).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    directory = output_directory(directory, "--plots")
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        path = directory / name
        fig.tight_layout()
        try:
            fig.savefig(path, dpi=110)
        except OSError as error:
            raise UsageError(f"--plots {directory}: cannot write {name}: "
                             f"{error.strerror or error}") from None
        finally:
            plt.close(fig)
        written.append(path)

    for name, model in models.items():
        d = data.get(name, {})
        if hasattr(model, "centroids_") and "X_train" in d and d["X_train"].shape[1] >= 2:
            X, C = d["X_train"], model.centroids_
            axes_shown = min(X.shape[1], 3)  # the first three features of a larger model
            names = list(d.get("features", []))[:axes_shown] or \
                [f"x{j}" for j in range(axes_shown)]
            fig = plt.figure(figsize=(6, 5))
            ax = fig.add_subplot(projection="3d" if axes_shown == 3 else None)
            labels = np.asarray(model.assign(X))
            ax.scatter(*X[::5, :axes_shown].T, c=labels[::5], cmap="tab10", s=1)
            ax.scatter(*C[:, :axes_shown].T, c="k", s=40, marker="x")
            for k, c in enumerate(C):
                ax.text(*c[:axes_shown], str(k))
            ax.set_xlabel(names[0])
            ax.set_ylabel(names[1])
            if axes_shown == 3:
                ax.set_zlabel(names[2])
            ax.set_title(f"{name}: clusters in feature space")
            save(fig, f"{name}_clusters.png")
        if k_curves and name in k_curves:
            curve = k_curves[name]
            fig, ax = plt.subplots(figsize=(5, 3.5))
            ax.plot(curve["K"], curve["ratio"], "o-")
            ax.axhline(0.9, color="grey", ls="--")
            ax.set_xlabel("K")
            ax.set_ylabel("J_i / J_T")
            ax.set_title(f"{name}: K selection")
            save(fig, f"{name}_k_selection.png")
        for part in ("train", "test"):
            if f"X_{part}" not in d or f"P_{part}" not in d:
                continue
            X, P, t = d[f"X_{part}"], d[f"P_{part}"], d[f"t_{part}"]
            fig, axes = plt.subplots(X.shape[1], 1, figsize=(8, 1.8 * X.shape[1]), sharex=True)
            for i, ax in enumerate(np.atleast_1d(axes)):
                ax.plot(t, X[:, i], "k", lw=1, label="plant")
                ax.plot(t, P[:, i], "r--", lw=1, label="model")
                ax.set_ylabel(d.get("features", [f"x{j}" for j in range(X.shape[1])])[i])
            np.atleast_1d(axes)[0].legend(loc="upper right")
            np.atleast_1d(axes)[-1].set_xlabel(f"t [{time_unit}]")
            fig.suptitle(f"{name}: model vs plant ({part})")
            save(fig, f"{name}_{part}_prediction.png")
        coefficients = getattr(model, "coefficients_", None)
        if coefficients is not None:
            fig, ax = plt.subplots(figsize=(8, 5))
            coefficients = np.asarray(coefficients, dtype=float)
            scale = float(np.max(np.abs(coefficients))) or 1.0
            shown = np.where(np.abs(coefficients) > 1e-9 * scale, coefficients, np.nan)
            image = ax.imshow(shown.T, aspect="auto", cmap="coolwarm", vmin=-scale,
                              vmax=scale, interpolation="nearest")
            terms = list(getattr(model, "library_terms_", []))
            if terms and len(terms) <= 40:
                ax.set_xticks(range(len(terms)), terms, rotation=90, fontsize=6)
            latent = list(getattr(model, "latent_names_", []))
            if latent and len(latent) == coefficients.shape[1] and len(latent) <= 40:
                ax.set_yticks(range(len(latent)), [f"d{v}/dt" for v in latent], fontsize=6)
            ax.set_ylabel("equation")
            ax.set_title(f"{name}: active model coefficients (white: zero)")
            fig.colorbar(image)
            save(fig, f"{name}_coefficients.png")
        a = analysis.get(name) or {}
        if a.get("transition_matrix") is not None:
            fig, ax = plt.subplots(figsize=(5, 4.5))
            image = ax.imshow(np.asarray(a["transition_matrix"], dtype=float), cmap="Blues")
            ax.set_xlabel("from cluster j")
            ax.set_ylabel("to cluster i")
            ax.set_title(f"{name}: transition matrix P_ij")
            fig.colorbar(image)
            save(fig, f"{name}_transitions.png")
        if a.get("residence_time") is not None:
            fig, axes = plt.subplots(1, 2, figsize=(9, 3.5))
            residence = np.asarray(a["residence_time"], dtype=float)
            axes[0].bar(range(residence.size), residence)
            axes[0].set_title("residence time")
            axes[0].set_xlabel("cluster")
            if a.get("betweenness") is not None:
                between = np.asarray(a["betweenness"], dtype=float)
                axes[1].bar(range(between.size), between, color="C1")
            axes[1].set_title("betweenness centrality")
            axes[1].set_xlabel("cluster")
            save(fig, f"{name}_residence_betweenness.png")
        chosen = [c for c in d.get("cluster_images", []) if c is not None]
        if chosen:
            save(_cluster_image_figure(plt, name, model, chosen, d.get("features", [])),
                 f"{name}_cluster_images.png")
    for name, c in controls.items():
        X, t = c["X"], c["t"]
        fig, axes = plt.subplots(X.shape[1] + 1, 1, figsize=(8, 1.7 * (X.shape[1] + 1)),
                                 sharex=True)
        features = c.get("features", [f"x{j}" for j in range(X.shape[1])])
        for i in range(X.shape[1]):
            axes[i].plot(t, X[:, i], "k", lw=1)
            if "reference" in c:
                axes[i].plot(t, c["reference"][:, i], "g--", lw=1)
            axes[i].set_ylabel(features[i])
        U = np.asarray(c["U"], dtype=float).reshape(len(t), -1)
        inputs = list(c.get("inputs") or [f"u{j}" for j in range(U.shape[1])])
        for j in range(U.shape[1]):
            axes[-1].plot(t, U[:, j], lw=1, label=inputs[j])
        if U.shape[1] > 1:
            axes[-1].legend(fontsize=7)
        axes[-1].set_ylabel(", ".join(inputs))
        axes[-1].set_xlabel(f"t [{time_unit}]")
        fig.suptitle(f"{name}: controlled trajectory and input")
        save(fig, f"{name}_control.png")
    return written

"""Figures like the paper's, from arrays (a live run or a log read back)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.errors import (
    ModelError,
    UsageError,
)
from crm_cosim.model.base import is_cluster_model
from crm_cosim.runner.data import TIME_EPS, ModelColumns, RunData, control_windows
from crm_cosim.runner.fitting import crm_states
from crm_cosim.runner.summary import reference_trajectory
from crm_cosim.scenario import (
    Scenario,
)


def plots_from_arrays(directory: str | Path, scenario: Scenario, run: RunData,
                      models: dict[str, Any], analysis: dict[str, dict[str, Any]],
                      k_curves: dict[str, dict[str, list[float]]] | None = None
                      ) -> list[Path]:
    """Figures from a run's data (a live run or a log read back).

    A model of a plant with recorded images (``run.images``) also gets a figure with, for
    every cluster, the image taken closest to its centroid (the flow of each cluster
    state, paper Fig. 4D).
    """

    data: dict[str, dict[str, Any]] = {}
    for name, model in models.items():
        spec = scenario.all_models[name]
        columns = run.columns(spec)
        arrays = run.arrays[columns.plant]
        entry: dict[str, Any] = {"features": columns.feature_names}
        for part, wanted in (("train", spec.fit), ("test", spec.test)):
            windows = run.phase_windows(wanted)
            if not windows:
                continue
            t, X, U = run.model_samples(columns, windows)
            entry[f"t_{part}"], entry[f"X_{part}"] = t, X
            try:
                entry[f"P_{part}"] = model.predict(X[0], U, t)
            except (ModelError, ValueError):
                pass
        plant_images = run.images.get(columns.plant) or []
        if plant_images and is_cluster_model(model):
            entry["cluster_images"] = cluster_images(model, arrays, columns, plant_images)
        data[name] = entry
    controls = {}
    for name, spec in scenario.all_controllers.items():
        windows = control_windows(scenario, name, run.phases)
        if not windows or spec.model not in models:
            continue
        columns = run.columns(scenario.all_models[spec.model])
        t, X, U = run.model_samples(columns, windows)
        if not len(t):
            continue
        controls[name] = {"t": t, "X": X, "U": U, "features": columns.feature_names,
                          "inputs": columns.input_names,
                          "reference": reference_trajectory(t, run.mpc.get(name, {}), X.shape[1])}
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
    index = np.clip(np.searchsorted(t_samples, times - TIME_EPS), 0, len(t_samples) - 1)
    keep = np.abs(t_samples[index] - times) <= TIME_EPS + 1e-9 * np.maximum(1.0, np.abs(times))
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


# ---------------------------------------------------------------------------- figures
def output_directory(path: str | Path, option: str) -> Path:
    """Create the output folder of ``option`` (e.g. ``--plots``) if needed; a path that is a
    file, or a folder that cannot be created or written, is one
    [`UsageError`][crm_cosim.errors.UsageError] line."""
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
        if is_cluster_model(model) and "X_train" in d and d["X_train"].shape[1] >= 2:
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

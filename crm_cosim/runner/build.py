"""Scenario tables → objects: excitation signals, plants, models, controllers (whose
tables are already the MPC's and the targets' settings)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crm_cosim.control import excitation
from crm_cosim.control.clusters import ClusterMap
from crm_cosim.control.controller import MPCController
from crm_cosim.cosim.plant import Plant
from crm_cosim.cosim.protocols import RunContext
from crm_cosim.errors import (
    ScenarioError,
)
from crm_cosim.model.base import is_cluster_model
from crm_cosim.scenario import (
    ControllerSpec,
    ModelSpec,
    Scenario,
)
from crm_cosim.scenario.checks import PlantFileInfo


# ------------------------------------------------------------------------- signals
def build_signal(spec: Any, seed: int = 0) -> excitation.Signal:
    """An excitation signal from its scenario table: the class its ``type`` names, with
    the table's parameters (a PRBS without its own ``seed`` takes ``seed``, the
    scenario's ``seeds.excitation``)."""
    parameters = {name: getattr(spec, name) for name in type(spec).model_fields
                  if name != "type"}
    if spec.type == "prbs" and parameters["seed"] is None:
        parameters["seed"] = seed
    if spec.type == "sum":
        parameters["terms"] = tuple(build_signal(term, seed) for term in spec.terms)
    return excitation.SIGNAL_KINDS[spec.type](**parameters)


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


# ------------------------------------------------------------------------- models
def build_model(spec: ModelSpec, seed: int) -> Any:
    """An unfitted model from its scenario table: a strategy's name is passed as it is (the
    model resolves it), its table becomes the strategy object; ``optimizer`` and
    ``threshold`` name the optimizer together (see `model_optimizer`)."""
    if spec.type == "crm":
        from crm_cosim.model import ClusterRegressionModel, Decomposition

        decomposition = spec.decomposition if isinstance(spec.decomposition, str) \
            else Decomposition.from_record(spec.decomposition.model_dump())
        return ClusterRegressionModel(
            n_clusters=10 if spec.n_clusters == "auto" else spec.n_clusters,
            poly_order=spec.poly_order, decomposition=decomposition,
            optimizer=model_optimizer(spec) or "lstsq", random_state=seed,
            n_init=spec.n_init, qr_tol=spec.qr_tol, differentiation=spec.differentiation)
    from crm_cosim.model.baselines import DMDc, SINDYc
    from crm_cosim.model.regression import TruncatedLeastSquares

    if spec.type == "sindyc":
        return SINDYc(poly_order=spec.poly_order, optimizer=model_optimizer(spec) or "stlsq",
                      differentiation=spec.differentiation)
    return DMDc(optimizer=TruncatedLeastSquares(rank=spec.rank))


def model_optimizer(spec: ModelSpec) -> Any:
    """The optimizer object of a model table: its ``optimizer`` table, or its name with
    ``threshold`` (λ of ``"stlsq"``, α of ``"lasso"``; a threshold without a name is
    STLSQ's for SINDYc, least squares' for the CRM); ``None`` when the table names neither
    (the model's own default)."""
    from crm_cosim.model.regression import from_flat

    if spec.optimizer is None and spec.threshold == 0.0:
        return None
    if spec.optimizer is not None and not isinstance(spec.optimizer, str):
        return from_flat(spec.optimizer.model_dump())
    name = spec.optimizer or ("stlsq" if spec.type == "sindyc" else "lstsq")
    return from_flat(name, spec.threshold)


def model_class(model_type: str) -> Any:
    """The estimator class of a model type."""
    from crm_cosim.model import DMDc, SINDYc
    from crm_cosim.model.crm import ClusterRegressionModel

    return {"crm": ClusterRegressionModel, "sindyc": SINDYc, "dmdc": DMDc}[model_type]


# ------------------------------------------------------------------------- controllers
def build_controller(name: str, spec: ControllerSpec, model: Any, model_spec: ModelSpec,
                     analysis: dict[str, Any] | None) -> MPCController:
    """The MPC controller of a scenario's ``[controller]`` table: the table is the MPC's
    settings and its ``target`` the target's, bound to the fitted model's clusters (named
    by the model's features); a target the model cannot serve raises
    [`TargetError`][crm_cosim.control.targets.TargetError], other settings
    [`ControllerError`][crm_cosim.errors.ControllerError]."""
    features = [f.split(".", 1)[-1] for f in model_spec.features]
    clusters = ClusterMap.from_model(model, analysis, features) \
        if is_cluster_model(model) else None
    return MPCController(model, spec.target, settings=spec, outputs=model_spec.features,
                         inputs=model_spec.inputs, clusters=clusters, analysis=analysis,
                         topic=controller_topic(name))


def build_plants(scenario: Scenario, info: dict[str, PlantFileInfo],
                 image_dirs: dict[str, Path] | None = None) -> list[Plant]:
    """One plant per ``[[plants]]`` table: an FMU (its table is the plant's
    [`FMUSettings`][crm_cosim.cosim.settings.FMUSettings]), or a recorded log replayed open loop.

    ``image_dirs`` gives the directory each plant with ``images`` writes its images to
    (plants without an entry write none: the FMU's directory parameter stays unset).
    """
    from crm_cosim.cosim.fmu_plant import open_fmu_plant
    from crm_cosim.cosim.replay_plant import ReplayPlant

    plants: list[Plant] = []
    for spec in scenario.plants:
        images = {}
        if spec.images is not None and spec.name in (image_dirs or {}):
            images = {spec.images.parameter: str(image_dirs[spec.name])}
        found = info[spec.name]
        inputs = spec.inputs or found.default_inputs
        outputs = spec.outputs or found.default_outputs
        if spec.replay is not None:
            plants.append(ReplayPlant(found.path, name=spec.name, outputs=outputs,
                                      inputs=inputs, time_column=spec.time_column))
            continue
        plants.append(open_fmu_plant(  # no names: its defaults (and what they leave out)
            found.path, name=spec.name, inputs=spec.inputs, outputs=spec.outputs,
            parameters={**spec.parameters, **spec.start_values, **images}, settings=spec))
    return plants


def controller_topic(name: str) -> str:
    """The record topic of a controller's solves."""
    return "/mpc" if name == "controller" else f"/mpc/{name}"

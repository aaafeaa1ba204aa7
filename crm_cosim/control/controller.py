"""The MPC as a `Controller` for the orchestrator.

Every ``period`` the controller reads the plant's measured features, assigns them to a
cluster, lets the target advance (hopping, flipper trigger), encodes the measurement with
the model (the feedback state is the measured output decomposed into cluster
coefficients, not a model-integrated state), solves the MPC and returns the input.  Each
sample is published as a ``/mpc`` record; fallbacks and target switches are events.

Before control starts, a point or cluster target gets its feasibility verdict from the model
alone (`crm_cosim.control.steady_state`): the nearest steady state an input within the bounds
holds (a cluster: inside its cell).  It is the controller's ``verdict`` and ``verdict_line``,
and an event at ``start``; with ``hold = "admissible"`` the target is that steady state and its
steady input the MPC's input reference.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from crm_cosim.control.clusters import ClusterMap
from crm_cosim.control.mpc import ClusterMPC, MPCResult
from crm_cosim.control.settings import MPCSettings
from crm_cosim.control.steady_state import (
    SteadyStateVerdict,
    admissible_steady_state,
    bounds_text,
)
from crm_cosim.control.targets import (
    FixedTarget,
    TargetError,
    TargetSettings,
    TourTarget,
    TriggeredTarget,
)
from crm_cosim.errors import ControllerError
from crm_cosim.model.base import is_cluster_model
from crm_cosim.model.dynamics import ControlModel

if TYPE_CHECKING:  # the science does not import the co-simulation at run time
    from crm_cosim.cosim.protocols import RunContext


class _NoContext:
    def emit_event(self, level: str, message: str, **details: Any) -> None:
        pass

    def emit_record(self, topic: str, data: dict[str, Any]) -> None:
        pass


class MPCController:
    """Closed-loop MPC controller over a fitted model.

    Args:
        model: the fitted model (``dynamics()`` and ``encode(X)``).
        target: the target's settings (a
            [`TargetSettings`][crm_cosim.control.targets.TargetSettings] such as
            ``PointTarget(...)``), bound here to the model's clusters.
        settings: the [`MPCSettings`][crm_cosim.control.settings.MPCSettings] of the MPC built
            from ``model`` (a scenario's ``[controller]`` table is one).
        outputs: names of the measured plant outputs, in the model's feature order.
        inputs: names of the plant inputs the controller drives.
        mpc: a prebuilt [`ClusterMPC`][crm_cosim.control.mpc.ClusterMPC] instead of ``settings``.
        clusters: the cluster map for cluster targets; default
            ``ClusterMap.from_model(model, analysis)`` when the model has clusters.
        analysis: the model's cluster analysis (transitions, communities, flippers).
        topic: record topic of the solves.
        **changes: MPC settings by name (``n_p=20``, ``period=0.01``, ...), alone or
            changing ``settings``.

    Attributes:
        target: the [`BoundTarget`][crm_cosim.control.targets.BoundTarget] the target's settings
            resolved into (a target the model cannot serve raises
            [`TargetError`][crm_cosim.control.targets.TargetError]).
        period: the controller's period, the MPC's ``period``.
        verdict: the target's
            [`SteadyStateVerdict`][crm_cosim.control.steady_state.SteadyStateVerdict] (``None``
            for the targets that visit several clusters, and for a model whose steady states
            cannot be computed).
        cluster_verdicts: the verdict of each cluster a tour (hopping, lobe) or a flipper
            target steers to, by cluster (empty for the others); these targets are tracked
            as requested, the verdicts are told.
        verdict_line: the verdict and what the controller does with it, in one line
            (``None`` when there is no verdict to tell).
        hold: the target's ``hold`` mode (``"requested"`` for the kinds without one).
    """

    def __init__(self, model: ControlModel, target: TargetSettings, *,
                 settings: MPCSettings | None = None,
                 outputs: Sequence[str] = ("x", "y", "z"), inputs: Sequence[str] = ("u",),
                 mpc: ClusterMPC | None = None, clusters: ClusterMap | None = None,
                 analysis: Any = None, topic: str = "/mpc", **changes: Any) -> None:
        if not isinstance(target, TargetSettings):
            raise ControllerError(
                f"MPCController: target must be a target's settings (PointTarget(...), "
                f"ClusterTarget(...), ...), got {type(target).__name__}")
        if mpc is not None and (settings is not None or changes):
            raise ControllerError("MPCController: give a prebuilt mpc or its settings, "
                                  "not both")
        self.model = model
        if clusters is None and is_cluster_model(model):
            clusters = ClusterMap.from_model(model, analysis)
        self.clusters = clusters
        try:  # before the MPC is built: a target the model lacks is told without a build
            self.target = target.bind(clusters)
        except ControllerError as error:
            raise TargetError(error.one_line()) from None
        self.mpc = mpc if mpc is not None else ClusterMPC(model, settings, **changes)
        self.outputs, self.inputs = tuple(outputs), tuple(inputs)
        if len(self.outputs) != self.mpc.n_features:
            raise ControllerError(
                f"MPCController: {len(self.outputs)} outputs {self.outputs} but the model "
                f"has {self.mpc.n_features} features")
        if len(self.inputs) != self.mpc.n_inputs:
            raise ControllerError(
                f"MPCController: {len(self.inputs)} inputs {self.inputs} but the model has "
                f"{self.mpc.n_inputs} inputs")
        self.period = self.mpc.period
        self.topic = topic
        self.hold = str(getattr(target, "hold", "requested"))
        self.verdict: SteadyStateVerdict | None = None
        self.cluster_verdicts: dict[int, SteadyStateVerdict] = {}
        self.verdict_line: str | None = None
        self._judge_target()
        self._context: RunContext | _NoContext = _NoContext()
        self.last_result: MPCResult | None = None
        self.fallbacks = 0

    def _judge_target(self) -> None:
        """The feasibility verdict of a fixed target (point, cluster, feature goal) and, with
        ``hold = "admissible"`` and an admissible state, the target held there."""
        target = self.target
        if isinstance(target, TourTarget | TriggeredTarget):
            self._judge_clusters(target)
            return
        if not isinstance(target, FixedTarget):
            return  # a target of one's own: nothing to judge
        subject = "point target" if target.cluster is None else f"cluster {target.cluster}"
        what = "the point" if target.cluster is None else "its centroid"
        try:
            verdict = admissible_steady_state(self.model, target.requested, self.mpc.u_min,
                                              self.mpc.u_max, cluster=target.cluster)
        except Exception as error:  # noqa: BLE001 - advisory: a failure never stops a run
            reason = error.one_line() if isinstance(error, ControllerError) \
                else f"{type(error).__name__}: {' '.join(str(error).split())[:120]}"
            self.verdict_line = (f"{subject}: no feasibility verdict ({reason}); "
                                 f"the controller tracks {what} as requested")
            return
        self.verdict = verdict
        if not verdict.feasible:
            then = f"the controller tracks {what} as requested"
        elif self.hold == "admissible":
            then = 'the controller holds it (hold = "admissible")'
        else:
            then = f'the controller tracks {what} as requested (hold = "requested")'
        if verdict.feasible:
            target.admit(verdict.state, verdict.input, hold=self.hold == "admissible")
        self.verdict_line = f"{verdict.message}; {then}"

    def _judge_clusters(self, target: TourTarget | TriggeredTarget) -> None:
        """The verdict of each cluster a tour or a flipper target steers to, in one line
        (the target is tracked as requested: its centroids)."""
        if isinstance(target, TourTarget):
            clusters = list(dict.fromkeys(target.sequence))
            subject = f"{type(target.settings).__name__.removesuffix('Target').lower()} " \
                f"tour {'-'.join(str(k) for k in target.sequence)}"
        else:
            clusters = [target.target_cluster]
            subject = f"flipper target cluster {target.target_cluster}"
        centroids = target.clusters.centroids
        try:
            for k in clusters:
                self.cluster_verdicts[k] = admissible_steady_state(
                    self.model, centroids[k], self.mpc.u_min, self.mpc.u_max, cluster=k)
        except Exception as error:  # noqa: BLE001 - advisory: a failure never stops a run
            self.cluster_verdicts = {}
            reason = error.one_line() if isinstance(error, ControllerError) \
                else f"{type(error).__name__}: {' '.join(str(error).split())[:120]}"
            self.verdict_line = f"{subject}: no feasibility verdict ({reason})"
            return
        held = [f"{k} ({v.distance:.3g} from its centroid)"
                for k, v in self.cluster_verdicts.items() if v.feasible]
        none = [str(k) for k, v in self.cluster_verdicts.items() if not v.feasible]
        parts = []
        if held:
            parts.append("a steady state of the model inside the cell of " + ", ".join(held))
        if none:
            parts.append("none inside the cell of " + ", ".join(none))
        within = bounds_text(self.mpc.u_min, self.mpc.u_max,
                             list(getattr(self.model, "input_names_", ()) or ()))
        what = "the centroids" if isinstance(target, TourTarget) else "its centroid"
        self.verdict_line = (f"{subject}: {'; '.join(parts)} within {within}; the controller "
                             f"tracks {what} as requested")

    def verdict_record(self) -> dict[str, Any] | None:
        """The verdict as the summary and the event carry it: its record (a tour's: one per
        cluster under ``clusters``), the ``line`` and the ``hold`` mode (``None`` without a
        verdict line)."""
        if self.verdict_line is None:
            return None
        if self.cluster_verdicts:
            return {"feasible": all(v.feasible for v in self.cluster_verdicts.values()),
                    "clusters": {str(k): v.to_record()
                                 for k, v in self.cluster_verdicts.items()},
                    "line": self.verdict_line, "hold": self.hold}
        record = {} if self.verdict is None else self.verdict.to_record()
        return {**record, "line": self.verdict_line, "hold": self.hold}

    def config(self) -> dict[str, Any]:
        """JSON-friendly description: MPC settings, target, names."""
        return {"mpc": self.mpc.config(), "target": self.target.describe(),
                "inputs": list(self.inputs), "outputs": list(self.outputs),
                "model": type(self.model).__name__}

    def start(self, t: float, context: RunContext) -> None:
        """Reset warm start, plan and target; input before the phase counts as zero.

        Says, as an info event, how the MPC solves: the formulation (``"auto"`` chose
        one) and whether its NLP runs compiled or in CasADi's virtual machine."""
        self._context = context
        self.mpc.reset()
        self.target.reset(t)
        self.last_result = None
        self.fallbacks = 0
        settings = self.mpc.config()
        how = "compiled" if settings["jit_active"] else "CasADi virtual machine"
        self._context.emit_event(
            "info", f"MPC on {self.topic}: {settings['formulation'].replace('_', ' ')}, "
            f"n_p={settings['n_p']}, n_c={settings['n_c']}, {settings['solver']}, {how}",
            **{key: settings[key] for key in ("formulation", "n_p", "n_c", "solver",
                                              "qp_solver", "jit", "jit_active")})
        verdict = self.verdict_record()
        if verdict is not None:
            # a warning when a target that is held as told has nothing to hold; a tour's
            # clusters are tracked as requested, told as info
            level = "info" if verdict.get("feasible") or self.cluster_verdicts else "warning"
            self._context.emit_event(level, verdict["line"], kind="target_verdict",
                                     verdict=verdict)

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        x = np.asarray(y, dtype=float).reshape(self.mpc.n_features)
        cluster = None
        if self.clusters is not None and np.all(np.isfinite(x)):
            cluster = int(self.clusters.assign(x))
        for event in self.target.update(t, x, cluster):
            self._context.emit_event("info", event.message,
                                     **event.details)
        reference = self.target.reference()
        record: dict[str, Any] = {"t": float(t), "x": x.tolist(),
                                  "cluster": cluster, "target": self.target.describe()}
        if reference is None:
            u = np.zeros(self.mpc.n_inputs)
            self.mpc.reset(u)
            # Same keys as an active record, so a log has one schema per topic.
            record.update(active=False, u=u.tolist(),
                          planned=np.zeros((self.mpc.n_p, self.mpc.n_inputs)).tolist(),
                          predicted=[], predicted_next=[None] * self.mpc.n_features,
                          cost=None, status="inactive", success=True,
                          iterations=0, solve_time=0.0, fallback=None)
            self._context.emit_record(self.topic, record)
            return u
        if np.all(np.isfinite(x)):
            z = np.asarray(self.model.encode(x), dtype=float).reshape(-1)
        else:  # the MPC falls back (invalid_state) instead of the encoder raising
            z = np.full(self.mpc.n_state, np.nan)
        result = self.mpc.solve(z, reference, u_ref=self.target.input_reference())
        self.last_result = result
        # the first predicted step on its own (a flat list: a viewer's message path indexes
        # one level, /mpc.predicted_next[0], where predicted[1][0] would need two)
        next_step = result.predicted[1] if len(result.predicted) > 1 else result.predicted[0]
        record.update(active=True, **result.to_record(), predicted_next=next_step.tolist())
        self._context.emit_record(self.topic, record)
        if result.fallback is not None:
            self.fallbacks += 1
            self._context.emit_event(
                "warning",
                f"MPC solve failed at t={t:.4f} ({result.status}); applied fallback "
                f"'{result.fallback}' u={np.array2string(result.u, precision=4)}",
                status=result.status, fallback=result.fallback,
                u=result.u.tolist(), iterations=result.iterations,
                solver_messages=getattr(self.mpc, "solver_messages", ""))
        return result.u

"""The MPC as a :class:`~crm_cosim.cosim.protocols.Controller` for the orchestrator.

Every period ``Ts`` the controller reads the plant's measured features, assigns them to a
cluster, lets the target advance (hopping, flipper trigger), encodes the measurement with
the model (the feedback state is the measured output decomposed into cluster
coefficients, not a model-integrated state), solves the MPC and returns the input.  Each
sample is published as a ``/mpc`` record; fallbacks and target switches are events.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from crm_cosim.control.mpc import ClusterMPC, MPCResult
from crm_cosim.control.targets import ClusterMap, Target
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
        target: a :class:`~crm_cosim.control.targets.Target`.
        outputs: names of the measured plant outputs, in the model's feature order.
        inputs: names of the plant inputs the controller drives.
        mpc: a prebuilt :class:`ClusterMPC` (else one is built from ``model`` and
            ``mpc_options``).
        clusters: the cluster map for cluster targets; default
            ``ClusterMap.from_model(model, analysis)`` when the model has clusters.
        analysis: the model's cluster analysis (transitions, communities, flippers).
        topic: record topic of the solves.
        **mpc_options: :class:`ClusterMPC` arguments (``n_p``, ``Ts``, ``Q``, ...).
    """

    def __init__(self, model: ControlModel, target: Target, *,
                 outputs: Sequence[str] = ("x", "y", "z"), inputs: Sequence[str] = ("u",),
                 mpc: ClusterMPC | None = None, clusters: ClusterMap | None = None,
                 analysis: Any = None, topic: str = "/mpc", **mpc_options: Any) -> None:
        self.model = model
        self.mpc = mpc if mpc is not None else ClusterMPC(model, **mpc_options)
        self.outputs, self.inputs = tuple(outputs), tuple(inputs)
        if len(self.outputs) != self.mpc.n_features:
            raise ControllerError(
                f"MPCController: {len(self.outputs)} outputs {self.outputs} but the model "
                f"has {self.mpc.n_features} features")
        if len(self.inputs) != self.mpc.n_inputs:
            raise ControllerError(
                f"MPCController: {len(self.inputs)} inputs {self.inputs} but the model has "
                f"{self.mpc.n_inputs} inputs")
        if clusters is None and is_cluster_model(model):
            clusters = ClusterMap.from_model(model, analysis)
        self.clusters = clusters
        self.target = target
        target.bind(clusters)
        self.period = self.mpc.Ts
        self.topic = topic
        self._context: RunContext | _NoContext = _NoContext()
        self.last_result: MPCResult | None = None
        self.fallbacks = 0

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
        result = self.mpc.solve(z, reference)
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


MPC_OPTIONS = ("n_p", "n_c", "Ts", "Q", "feature_scaling", "R_u", "R_du", "u_min", "u_max",
               "rk4_substeps", "solver", "qp_solver", "formulation", "max_iter", "max_time",
               "jit", "solver_options")


def controller_from_config(model: ControlModel, target: dict[str, Any],
                           mpc: dict[str, Any] | None = None, *, analysis: Any = None,
                           outputs: Sequence[str] = ("x", "y", "z"),
                           inputs: Sequence[str] = ("u",), clusters: Any = None,
                           topic: str = "/mpc") -> MPCController:
    """Build an :class:`MPCController` from plain tables: the one controller factory (the
    scenario runner translates its tables into these and calls it).

    ``target`` is ``{"kind": "point"|"cluster"|"feature_goal"|"hopping"|"lobe"|"flipper",
    ...constructor arguments}``; ``mpc`` holds :class:`ClusterMPC` arguments
    (:data:`MPC_OPTIONS`).  Unknown keys raise :class:`ControllerError` naming them; a
    target the model cannot serve raises :class:`~crm_cosim.control.targets.TargetError`.
    """
    from crm_cosim.control.targets import TargetError, make_target

    mpc = dict(mpc or {})
    unknown = sorted(set(mpc) - set(MPC_OPTIONS))
    if unknown:
        raise ControllerError(
            f"unknown MPC option(s) {', '.join(unknown)} (known: {', '.join(MPC_OPTIONS)})")
    spec = dict(target)
    if "kind" not in spec:
        raise ControllerError("the target needs a 'kind' (point, cluster, feature_goal, "
                              "hopping, lobe, flipper)")
    kind = spec.pop("kind")
    if clusters is None and is_cluster_model(model):
        clusters = ClusterMap.from_model(model, analysis)
    try:
        built = make_target(kind, **spec)
        built.bind(clusters)  # checked here, so that its errors are the target's
    except ControllerError as error:
        raise TargetError(error.one_line()) from None
    return MPCController(model, built, analysis=analysis, outputs=outputs, inputs=inputs,
                         clusters=clusters, topic=topic, **mpc)

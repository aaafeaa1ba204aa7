"""Model predictive control over an identified polynomial model (paper Section 2.3).

[`ClusterMPC`][crm_cosim.control.mpc.ClusterMPC] builds, once, a small NLP in CasADi from the arrays
of a [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] (the CRM, SINDYc or DMDc):

* decision variables (``formulation="single_shooting"``): the ``n_c`` input moves ``u_0 …
  u_{n_c-1}``; after ``n_c`` the last move is held up to the prediction horizon ``n_p``.  With
  ``formulation="multiple_shooting"`` the predicted states are decision variables too and the
  model's step is an equality constraint per sample, ordered stage by stage (``u_0, s_1, u_1, s_2,
  …``) so that the Hessian is block diagonal and the solver's work grows about linearly with ``n_p``
  (see `ClusterMPC._multiple_shooting`); ``formulation="auto"`` (the default) picks single shooting
  below ``n_p = 20`` and multiple shooting from there on;
* compilation (``jit``): the multiple-shooting NLP is one stage function mapped over the horizon, so
  its C code stays small whatever ``n_p``; by default it is compiled with the system C compiler (a
  few seconds, once: the compiled code is cached on disk, see `crm_cosim.control.compiled`) and
  falls back to CasADi's virtual machine when there is no working compiler;
* prediction: the model's own discretisation — RK4 with ``rk4_substeps`` sub-steps per
  ``period`` (the sample time) for continuous dynamics, ``period/dt`` applications of the
  map for a discrete model;
* cost (as the authors' / Kaiser et al.'s objective)::

      J = Σ_{k=1..n_p} ‖x_{j+k} − T_k‖²_Q
          + Σ_{k=0..n_p-1} (‖u_k − u_ref‖²_{R_u} + ‖u_k − u_{k-1}‖²_{R_Δu})

  with ``x = C z + d`` the features in original units (the model's affine read-out),
  ``T_k`` the target trajectory, ``u_{-1}`` the input applied before this solve and
  ``u_ref`` the input reference (a held target's steady input, else 0);
  with ``feature_scaling="minmax"`` the tracking error is measured in min–max-normalised
  features, as the authors' MATLAB objective does: each feature's error is divided by its
  range (max − min) over the model's training data, i.e. the weight on the original units
  is ``S⁻¹ Q S⁻¹`` with ``S = diag(range)`` (`feature_weight`);
* parameters (latent state, target trajectory, ``u_ref``, previous input) are NLP
  parameters,
  so the solver is built once and every solve is warm-started from the previous plan
  shifted by one sample;
* the prediction runs in the exact reduced coordinates the library and the read-out depend on (see
  `ClusterMPC._reduction`).

A solve never raises on a numerical failure: when the solver fails, exceeds its cap or
returns non-finite numbers, the *fallback* applies — the previous plan shifted by one
sample while it lasts, else the previous input, clipped to the bounds — and the result
says so (``fallback``, ``success=False``).  The `crm_cosim.control.controller`
turns that into an event for the observers.

Why this module is long: the NLP, its exact reduction, the solver options, the time-cap
callback and the fallback share one object's state (plan, warm start, multipliers) and
are tested as one; split, each part would reach into the others' private state.
"""

from __future__ import annotations

import contextlib
import io
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from pydantic import ValidationError

from crm_cosim.control.compiled import compiled_nlpsol
from crm_cosim.control.settings import MPCSettings, settings_error
from crm_cosim.errors import ControllerError
from crm_cosim.model.dynamics import ControlModel, PolynomialDynamics
from crm_cosim.timegrid import steps_in

#: The formulations an MPC solves with ("auto" in the settings resolves to one of them).
FORMULATIONS = ("single_shooting", "multiple_shooting")
# "auto" takes multiple shooting from this horizon on (benchmarks/bench_mpc_horizon.py):
# from n_p = 20 it is faster compiled or not; at n_p = 10 only compiled (0.73x), and its
# first compile (~4 s) costs more than a shipped run's 500 solves
MULTIPLE_SHOOTING_FROM = 20
SQP_QP_SOLVERS = ("qrqp", "osqp", "qpoases", "daqp", "proxqp", "hpipm")


@dataclass(frozen=True)
class MPCResult:
    """The outcome of one MPC solve.

    Attributes:
        u: (n_inputs,) the input to apply now (after any fallback, inside the bounds).
        planned: (n_p, n_inputs) the input sequence over the prediction horizon (held
            after ``n_c``); for a fallback, the sequence that was actually assumed.
        predicted: (n_p + 1, n_features) model-predicted features ``x_j … x_{j+n_p}`` under
            ``planned`` (row 0 is the read-out of the current state).
        cost: the objective value of ``planned``.
        status: the solver's return status (or ``"invalid_state"``, ``"time_cap_exceeded"``).
        success: whether the solver converged within its caps (``False`` → fallback used).
        iterations: solver iterations.
        solve_time: wall-clock seconds spent in the solver call.
        fallback: ``None``, ``"shifted_plan"`` or ``"previous_input"``.
    """

    u: np.ndarray
    planned: np.ndarray
    predicted: np.ndarray
    cost: float
    status: str
    success: bool
    iterations: int
    solve_time: float
    fallback: str | None = None

    def to_record(self) -> dict[str, Any]:
        """JSON-friendly dict (lists and floats) of this solve."""
        return {
            "u": [float(v) for v in self.u],
            "planned": self.planned.tolist(),
            "predicted": self.predicted.tolist(),
            "cost": float(self.cost) if math.isfinite(self.cost) else None,
            "status": self.status,
            "success": bool(self.success),
            "iterations": int(self.iterations),
            "solve_time": float(self.solve_time),
            "fallback": self.fallback,
        }


def _settings(settings: MPCSettings | None, changes: dict[str, Any]) -> MPCSettings:
    """The settings an MPC runs with: ``settings`` as given (no validation again),
    ``changes`` alone, or ``settings`` with ``changes``; a one-line ControllerError for an
    invalid or unknown setting."""
    if settings is not None and not isinstance(settings, MPCSettings):
        raise ControllerError(f"ClusterMPC: settings must be an MPCSettings, got "
                              f"{type(settings).__name__} (give single settings by name)")
    if not changes:
        return settings if settings is not None else MPCSettings()
    values = {} if settings is None else {
        name: getattr(settings, name) for name in MPCSettings.model_fields}
    try:
        return MPCSettings.model_validate({**values, **changes})
    except ValidationError as error:
        raise settings_error(error, "ClusterMPC") from None


def _as_dynamics(model: ControlModel | PolynomialDynamics) -> PolynomialDynamics:
    if isinstance(model, PolynomialDynamics):
        return model
    if hasattr(model, "dynamics"):
        dynamics = model.dynamics()
        if isinstance(dynamics, PolynomialDynamics):
            return dynamics
    raise ControllerError(
        f"ClusterMPC: model must be a PolynomialDynamics or expose dynamics() -> "
        f"PolynomialDynamics, got {type(model).__name__}"
    )


def _weight_matrix(value: Any, size: int, name: str) -> np.ndarray:
    """A (size, size) weight from a scalar, a diagonal or a matrix (the settings have
    checked it is finite, symmetric and positive semi-definite; its size is the model's)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        return float(array) * np.eye(size)
    if array.ndim == 1 and array.shape == (size,):
        return np.diag(array)
    if array.ndim == 2 and array.shape == (size, size):
        return array.copy()
    raise ControllerError(
        f"ClusterMPC: {name} must be a scalar, a length-{size} diagonal or a "
        f"{size}x{size} matrix, got shape {array.shape}"
    )


def feature_weight(Q: np.ndarray, feature_range: np.ndarray | None) -> np.ndarray:
    """The tracking weight on features in original units: ``Q`` itself without scaling,
    ``S⁻¹ Q S⁻¹`` with ``S = diag(feature_range)`` for min–max-normalised features."""
    Q = np.asarray(Q, dtype=float)
    if feature_range is None:
        return Q
    inverse = 1.0 / np.asarray(feature_range, dtype=float)
    return Q * np.outer(inverse, inverse)


def training_range(model: Any, n_features: int) -> np.ndarray:
    """Per-feature range (max − min) of a fitted model's training data, from its
    ``feature_min_`` and ``feature_max_``; a [`ControllerError`][crm_cosim.errors.ControllerError]
    when the model has none or a feature was constant in training (its error cannot be
    normalised)."""
    low, high = getattr(model, "feature_min_", None), getattr(model, "feature_max_", None)
    if low is None or high is None:
        raise ControllerError(
            f"ClusterMPC: feature_scaling='minmax' needs the training data's ranges of the "
            f"model (feature_min_, feature_max_); {type(model).__name__} has none (pass the "
            f"fitted model, not its dynamics; a model saved before they existed: fit it again)")
    span = np.asarray(high, dtype=float).reshape(-1) - np.asarray(low, dtype=float).reshape(-1)
    if span.shape != (n_features,):
        raise ControllerError(
            f"ClusterMPC: the model's training ranges have {span.size} features, its dynamics "
            f"{n_features}")
    flat = np.flatnonzero(~(span > 0) | ~np.isfinite(span))
    if flat.size:
        names = list(getattr(model, "feature_names_", []) or [])
        which = names[flat[0]] if len(names) == n_features else f"feature {flat[0]}"
        raise ControllerError(
            f"ClusterMPC: feature_scaling='minmax': {which} has range {span[flat[0]]:g} in "
            f"the training data, so its error cannot be normalised")
    return span


def _bounds(value: Any, size: int, name: str) -> np.ndarray:
    """One bound per input from a scalar or a per-input list (no NaN: the settings)."""
    array = np.asarray(value, dtype=float)
    if array.ndim == 0:
        array = np.full(size, float(array))
    if array.shape != (size,):
        raise ControllerError(
            f"ClusterMPC: {name} must be a scalar or have {size} entries, got shape "
            f"{array.shape}"
        )
    return array


def _symbolic_monomials(s: ca.SX, exponents: np.ndarray) -> list[ca.SX]:
    terms = []
    for row in exponents:
        term = ca.SX(1.0)
        for i, power in enumerate(row):
            power = int(power)
            if power:
                term = term * (s[i] if power == 1 else s[i] ** power)
        terms.append(term)
    return terms


class _Deadline(ca.Callback):
    """SQP iteration callback that asks ``sqpmethod`` to stop once a wall-clock deadline
    has passed (CasADi's SQP has no time cap of its own; IPOPT has ``max_wall_time``)."""

    def __init__(self, n_x: int, n_p: int, n_g: int = 0) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"x": n_x, "lam_x": n_x, "lam_p": n_p, "g": n_g, "lam_g": n_g, "f": 1}
        self.deadline = math.inf
        self.construct("cluster_mpc_deadline", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes.get(ca.nlpsol_out(i), 0), 1)

    def eval(self, arg: list[Any]) -> list[float]:
        return [1.0 if time.perf_counter() > self.deadline else 0.0]


@dataclass
class _SolverOutcome:
    """What one call of the NLP solver gave, already checked."""

    status: str
    success: bool
    iterations: int
    moves: np.ndarray | None = None   # (n_c, n_inputs), finite
    lam_x: np.ndarray | None = None   # multipliers for the next warm start
    states: np.ndarray | None = None  # multiple shooting: (n_p + 1, n_s) planned states
    lam_g: np.ndarray | None = None   # multiple shooting: the dynamics' multipliers


#: sqpmethod's dual tolerance (its ``tol_du``), also the check of a tiny-step stop.
TOL_DU = 1e-6
#: The status of an SQP solve that stopped because its step became too small ...
TINY_STEP = "Search_Direction_Becomes_Too_Small"
#: ... and the status when its point passed the first-order check (a success).
TINY_STEP_OPTIMAL = TINY_STEP + "; first-order optimal"
#: How close to a bound (relative, at least absolute) a move counts as on it.
BOUND_TOLERANCE = 1e-9


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return (text or type(exc).__name__)[:120]


def _int_or_zero(value: Any) -> int:
    try:
        return int(value)
    except (TypeError, ValueError, OverflowError):
        return 0


class _StageCost:
    """One sample's term of the objective: ``‖C z + d − T_k‖²_Q + ‖u − u_ref‖²_{R_u} +
    ‖u − u_before‖²_{R_Δu}`` (features in original units; ``Q`` already scaled)."""

    def __init__(self, C: ca.DM, d: ca.DM, Q: ca.DM, R_u: ca.DM, R_du: ca.DM) -> None:
        self.C, self.d, self.Q, self.R_u, self.R_du = C, d, Q, R_u, R_du

    def features(self, z: ca.SX) -> ca.SX:
        return ca.mtimes(self.C, z) + self.d

    def __call__(self, z: ca.SX, u: ca.SX, u_before: ca.SX, target: ca.SX,
                 u_ref: ca.SX) -> ca.SX:
        e = self.features(z) - target
        du = u - u_before
        eu = u - u_ref
        return ca.bilin(self.Q, e, e) + ca.bilin(self.R_u, eu, eu) \
            + ca.bilin(self.R_du, du, du)


@dataclass
class _Plan:
    """The last planned input sequence and how far into it we are."""

    inputs: np.ndarray  # (n_p, n_inputs)
    offset: int = 0
    states: np.ndarray | None = None  # multiple shooting: (n_p + 1, n_s), row 0 = now


class ClusterMPC:
    """Nonlinear MPC over a model's
    [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics], solved with CasADi.

    Args:
        model: a fitted model exposing ``dynamics()`` (CRM, SINDYc, DMDc) or the
            [`PolynomialDynamics`][crm_cosim.model.dynamics.PolynomialDynamics] itself.
        settings: the [`MPCSettings`][crm_cosim.control.settings.MPCSettings] (a scenario's
            ``[controller]`` table is one); each attribute is documented there.
        **changes: settings given by name instead, or changing ``settings``' values, e.g.
            ``ClusterMPC(crm, n_p=20, period=0.01)``.

    The settings are kept as given (`settings`); what the MPC resolves from them
    for the model lives in its own attributes:

    Attributes:
        settings: the settings as given.
        n_c: the control horizon in use (``settings.n_c``, or ``n_p`` without it).
        formulation: the formulation in use (``settings.formulation`` with ``"auto"``
            resolved: single shooting below ``n_p = 20``, multiple shooting from there).
        jit: whether the NLP is to be compiled (``settings.jit`` with ``None`` resolved:
            compiled for multiple shooting, whose code does not grow with ``n_p`` and is
            cached on disk; not for single shooting, unrolled over the horizon, which takes
            minutes to compile at ``n_p = 40``).
        jit_active: whether it runs compiled (``False`` after a failed compilation).
        Q, R_u, R_du: the weights as matrices of the model's sizes.
        feature_range: the training data's per-feature range with
            ``feature_scaling="minmax"`` (else ``None``).
        Q_features: the tracking weight applied to features in original units, ``Q`` or
            ``S⁻¹ Q S⁻¹`` with ``S = diag(feature_range)``.
        u_min, u_max: the input bounds, one per input.
        map_steps: applications of a discrete model's map per period (0: continuous).

    The model-dependent checks are made here, as one-line
    [`ControllerError`][crm_cosim.errors.ControllerError]: the sizes of the weights and bounds,
    ``u_min ≤ u_max``, a period that is a whole number of a discrete model's steps, the training
    ranges ``"minmax"`` needs, and a QP solver this CasADi has.  ``max_time`` is a wall-clock cap
    per solve: IPOPT stops at it (``max_wall_time``); SQP is stopped by an iteration callback at the
    first iteration after it, and a solve that converged but took longer is rejected too; either way
    the result has status ``"time_cap_exceeded"`` and the fallback applies.
    """

    def __init__(self, model: ControlModel | PolynomialDynamics,
                 settings: MPCSettings | None = None, **changes: Any) -> None:
        self.settings = _settings(settings, changes)
        self.model = model
        self.dynamics = _as_dynamics(model)
        dyn = self.dynamics
        self.n_state, self.n_inputs = dyn.n_state, dyn.n_inputs
        self.n_features = int(dyn.output_matrix.shape[0])
        self._resolve()
        self.jit_active = False
        self.solver_messages = ""  # what CasADi printed during the last solve
        self._build()
        self.reset()

    @property
    def n_p(self) -> int:
        """The prediction horizon (``settings.n_p``)."""
        return self.settings.n_p

    @property
    def period(self) -> float:
        """The sample time, the controller's period (``settings.period``)."""
        return self.settings.period

    # ------------------------------------------------------------------ set-up
    def _resolve(self) -> None:
        """The settings resolved for this model, each in its own attribute; the checks
        that need the model's sizes or kind."""
        settings = self.settings
        self.n_c = settings.n_p if settings.n_c is None else settings.n_c
        self.formulation = settings.formulation if settings.formulation != "auto" else (
            "multiple_shooting" if settings.n_p >= MULTIPLE_SHOOTING_FROM
            else "single_shooting")
        self.jit = self.formulation == "multiple_shooting" if settings.jit is None \
            else settings.jit
        if settings.solver == "sqp" and not ca.has_conic(settings.qp_solver):
            raise ControllerError(
                f"ClusterMPC: QP solver {settings.qp_solver!r} is not available in this "
                f"CasADi (try one of {', '.join(p for p in SQP_QP_SOLVERS if ca.has_conic(p))})"
            )
        self.Q = _weight_matrix(settings.Q, self.n_features, "Q")
        self.feature_range = None if settings.feature_scaling == "none" \
            else training_range(self.model, self.n_features)
        self.Q_features = feature_weight(self.Q, self.feature_range)
        self.R_u = _weight_matrix(settings.R_u, self.n_inputs, "R_u")
        self.R_du = _weight_matrix(settings.R_du, self.n_inputs, "R_du")
        self.u_min = _bounds(settings.u_min, self.n_inputs, "u_min")
        self.u_max = _bounds(settings.u_max, self.n_inputs, "u_max")
        bad = np.flatnonzero(self.u_min > self.u_max)
        if bad.size:
            i = int(bad[0])
            raise ControllerError(
                f"ClusterMPC: empty input bounds for input {i}: u_min={self.u_min[i]:g} > "
                f"u_max={self.u_max[i]:g}"
            )
        dt = self.dynamics.dt
        self.map_steps = 0
        if dt is not None:
            map_steps = steps_in(settings.period, dt)
            if map_steps is None:
                raise ControllerError(
                    f"ClusterMPC: period={settings.period:g} is not an integer multiple of "
                    f"the discrete model's step dt={dt:g}"
                )
            self.map_steps = map_steps

    def _reduction(self) -> None:
        """Exact reduction to the coordinates the dynamics and the read-out depend on.

        The library reads only the latent states with a non-zero exponent (``z_S``) and
        the cost only ``C z``; ``y = B z`` with ``B`` an orthonormal basis of the rows of
        ``[I_S; C]`` is then a closed system, ``ẏ = B Ξᵀ Θ(A_S y, v)`` (and so is its RK4
        step or map), with ``z_S = A_S y`` and ``C z = A_C y``.  For a pinv-decomposed CRM
        (n·K = 30 coefficients for Lorenz) this is 6 states instead of 30.
        """
        dyn = self.dynamics
        used = np.flatnonzero(np.asarray(dyn.exponents)[:, : self.n_state].any(axis=0))
        C = np.asarray(dyn.output_matrix, dtype=float)
        M = np.vstack([np.eye(self.n_state)[used], C])
        _, singular, vt = np.linalg.svd(M, full_matrices=False)
        rank = int(np.sum(singular > 1e-12 * max(singular.max(initial=0.0), 1.0)))
        if rank >= self.n_state:
            B = np.eye(self.n_state)
        else:
            B = vt[:rank]
        self.reduced_basis = B                      # y = B z
        self.n_reduced = int(B.shape[0])
        self._used_states = used
        self._state_map = np.eye(self.n_state)[used] @ B.T   # z_S = A_S y
        self._output_map = C @ B.T                            # C z = A_C y

    def _step_function(self) -> ca.Function:
        dyn = self.dynamics
        y = ca.SX.sym("y", self.n_reduced)
        u = ca.SX.sym("u", self.n_inputs)
        v = u * ca.DM(dyn.input_scale) + ca.DM(dyn.input_offset)
        z_used = ca.mtimes(ca.sparsify(ca.DM(self._state_map)), y)
        z_full = [ca.SX(0.0)] * self.n_state
        for i, index in enumerate(self._used_states):
            z_full[int(index)] = z_used[i]
        theta = _symbolic_monomials(ca.vertcat(*z_full, v), np.asarray(dyn.exponents))
        xi = np.asarray(dyn.coefficients, dtype=float)
        projected = ca.sparsify(ca.DM(self.reduced_basis @ xi.T))
        field_ = ca.Function("f", [y, u], [ca.mtimes(projected, ca.vertcat(*theta))])
        yk = y
        if self.map_steps:
            for _ in range(self.map_steps):
                yk = field_(yk, u)
        else:
            h = self.period / self.settings.rk4_substeps
            for _ in range(self.settings.rk4_substeps):
                k1 = field_(yk, u)
                k2 = field_(yk + 0.5 * h * k1, u)
                k3 = field_(yk + 0.5 * h * k2, u)
                k4 = field_(yk + h * k3, u)
                yk = yk + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("step", [y, u], [yk])

    def _build(self) -> None:
        n_p, n_c, n_u, n_f = self.n_p, self.n_c, self.n_inputs, self.n_features
        self._reduction()
        step = self._step_function()
        stage = self._stage_cost()

        U = ca.SX.sym("U", n_u, n_c)
        z0 = ca.SX.sym("y0", self.n_reduced)
        T = ca.SX.sym("T", n_f, n_p)
        u_ref = ca.SX.sym("u_ref", n_u)
        u_prev = ca.SX.sym("u_prev", n_u)

        z, previous = z0, u_prev
        cost = ca.SX(0.0)
        features, states = [stage.features(z0)], [ca.vertcat(z0, u_prev)]
        for k in range(n_p):
            uk = U[:, min(k, n_c - 1)]
            z = step(z, uk)
            features.append(stage.features(z))
            states.append(ca.vertcat(z, uk))
            cost += stage(z, uk, previous, T[:, k], u_ref)
            previous = uk
        p = ca.vertcat(z0, ca.vec(T), u_ref, u_prev)
        w = ca.vec(U)
        self._rollout = ca.Function("rollout", [w, p], [ca.horzcat(*features), cost])
        # the rolled-out states (n_s, n_p + 1): the multiple-shooting cold start
        self._trajectory = ca.Function("trajectory", [w, p], [ca.horzcat(*states)])
        if self.formulation == "multiple_shooting":
            nlp = self._multiple_shooting(step, stage, p.shape[0])
        else:
            nlp = {"x": w, "p": p, "f": cost}
            self._u_index = np.arange(n_c * n_u).reshape(n_c, n_u)
            # the cost's gradient, to check a solve that stopped on a tiny step (below)
            self._cost_gradient = ca.Function("cost_gradient", [w, p], [ca.gradient(cost, w)])
        n_g = nlp["g"].shape[0] if "g" in nlp else 0
        self._deadline = _Deadline(nlp["x"].shape[0], p.shape[0], n_g) \
            if self.settings.solver == "sqp" and self.settings.max_time is not None else None
        self._solver = self._make_solver(nlp)

    def _stage_cost(self) -> _StageCost:
        """The one construction of the objective's terms, shared by both formulations."""
        C = ca.DM(self._output_map)
        d = ca.DM(np.asarray(self.dynamics.output_offset, dtype=float))
        return _StageCost(C, d, ca.DM(self.Q_features), ca.DM(self.R_u), ca.DM(self.R_du))

    def _multiple_shooting(self, step: ca.Function, stage: _StageCost,
                           n_parameters: int) -> dict[str, ca.MX]:
        """The multiple-shooting NLP over the same parameters as single shooting.

        The state is ``s = (y, u_before)``: the reduced state and the input applied
        before, so that the rate penalty stays inside one stage.  ``s_0`` comes from the
        parameters; the variables are ``u_0, s_1, u_1, …, s_{n_c-1}, u_{n_c-1}, s_{n_c}, …,
        s_{n_p}`` (after ``n_c`` a stage has no input: the held one is ``s_k``'s own) and
        the constraints ``g_k = step(s_k, u_k) − s_{k+1} = 0`` in the same order: the
        stage-wise layout structure-exploiting QP solvers (``hpipm``) detect.

        One stage, ``(s_k, u_k, s_{k+1}, T_k) → (g_k, cost_k)``, is an SX function mapped
        over the horizon in an MX graph: the NLP's code (and its compile time) is one
        stage's, whatever ``n_p``; uncompiled, the solver expands it back into SX.
        """
        n_p, n_c, n_u, n_y = self.n_p, self.n_c, self.n_inputs, self.n_reduced
        n_s, n_f = n_y + n_u, self.n_features
        s_k, u_k = ca.SX.sym("s", n_s), ca.SX.sym("u", n_u)
        s_next, target = ca.SX.sym("s_next", n_s), ca.SX.sym("T", n_f)
        reference = ca.SX.sym("u_ref", n_u)
        one_stage = ca.Function(
            "stage", [s_k, u_k, s_next, target, reference],
            [ca.vertcat(step(s_k[:n_y], u_k), u_k) - s_next,
             stage(s_next[:n_y], u_k, s_k[n_y:], target, reference)])

        p = ca.MX.sym("p", n_parameters)
        z0, u_prev = p[:n_y], p[n_parameters - n_u:]
        u_ref = p[n_parameters - 2 * n_u: n_parameters - n_u]
        T = ca.reshape(p[n_y: n_y + n_f * n_p], n_f, n_p)
        x = ca.MX.sym("x", n_c * (n_u + n_s) + (n_p - n_c) * n_s)
        moving = ca.reshape(x[: n_c * (n_u + n_s)], n_u + n_s, n_c)
        S = ca.horzcat(moving[n_u:, :],
                       ca.reshape(x[n_c * (n_u + n_s):], n_s, n_p - n_c))  # s_1 … s_{n_p}
        S_before = ca.horzcat(ca.vertcat(z0, u_prev), S[:, : n_p - 1])   # s_0 … s_{n_p-1}
        U = ca.horzcat(moving[:n_u, :], S_before[n_y:, n_c:])            # u_0 … u_{n_p-1}
        gaps, costs = one_stage.map(n_p)(S_before, U, S, T, ca.repmat(u_ref, 1, n_p))

        block = n_u + n_s
        u_index = [np.arange(k * block, k * block + n_u) for k in range(n_c)]
        s_index = [np.arange(k * block + n_u, (k + 1) * block) for k in range(n_c)]
        s_index += [np.arange(n_c * block + j * n_s, n_c * block + (j + 1) * n_s)
                    for j in range(n_p - n_c)]
        self._u_index = np.array(u_index)    # (n_c, n_u) positions of the moves in x
        self._s_index = np.array(s_index)    # (n_p, n_s) positions of s_1 … s_{n_p}
        self._n_s = n_s
        return {"x": x, "p": p, "f": ca.sum2(costs), "g": ca.vec(gaps)}

    def _solver_options(self) -> tuple[str, dict[str, Any]]:
        settings = self.settings
        common: dict[str, Any] = {"print_time": False, "error_on_fail": False}
        if settings.solver == "sqp":
            qp_options: dict[str, Any] = {"error_on_fail": False}
            if settings.qp_solver == "qrqp":
                qp_options.update(print_iter=False, print_header=False, print_info=False)
            elif settings.qp_solver == "osqp":
                qp_options.update(osqp={"verbose": False, "polish": False})
            elif settings.qp_solver == "qpoases":
                qp_options.update(printLevel="none")
            options = {
                **common,
                "qpsol": settings.qp_solver,
                "qpsol_options": qp_options,
                "hessian_approximation": "exact",
                # clip negative Hessian eigenvalues: "regularize" shifts the whole
                # Hessian and stalled every solve of a cubic (Van der Pol) model at its
                # initial cost; the Lorenz results are identical with both
                "convexify_strategy": "eigen-clip",
                "max_iter": int(settings.max_iter),
                "print_header": False,
                "print_iteration": False,
                "print_status": False,
                "tol_du": TOL_DU,
                "tol_pr": 1e-8,
            }
            if self.formulation == "single_shooting":
                # the eigen-clip's decomposition of the dense Hessian needs more than
                # CasADi's default 50 iterations at long horizons: at n_p = 80 most solves
                # stopped in their first iteration without a status (the stats() failure)
                options["max_iter_eig"] = 1000
            if self.formulation == "multiple_shooting":
                # The exact, block-diagonal Lagrangian Hessian as it is: clipping each
                # stage's block (eigen-clip) distorts the step so much that every cold
                # solve at n_p = 40 stopped in CasADi 3.8.2 (its eigen-decomposition of the
                # large blocks did not converge); the QP solver handles the indefinite QP
                options["convexify_strategy"] = "none"
            if settings.max_time is not None:
                options["iteration_callback"] = self._deadline
            plugin = "sqpmethod"
        else:
            ipopt: dict[str, Any] = {
                "print_level": 0,
                "sb": "yes",
                "max_iter": int(settings.max_iter),
                "tol": 1e-8,
                "warm_start_init_point": "yes",
            }
            if settings.max_time is not None:
                ipopt["max_wall_time"] = float(settings.max_time)
            options = {**common, "ipopt": ipopt}
            plugin = "ipopt"
        for key, value in settings.solver_options.items():
            if isinstance(value, dict) and isinstance(options.get(key), dict):
                options[key] = {**options[key], **value}
            else:
                options[key] = value
        return plugin, options

    def _make_solver(self, nlp: dict[str, Any]) -> ca.Function:
        plugin, options = self._solver_options()
        if self.jit:
            try:
                solver = compiled_nlpsol("cluster_mpc", plugin, nlp, options)
                self.jit_active = True
                return solver
            except RuntimeError:
                self.jit_active = False
        if self.formulation == "multiple_shooting":
            options = {"expand": True, **options}  # the mapped stages back into SX: faster
        try:
            return ca.nlpsol("cluster_mpc", plugin, nlp, options)
        except RuntimeError as exc:
            raise ControllerError(
                f"ClusterMPC: cannot build the {self.settings.solver} solver: "
                f"{' '.join(str(exc).split())[:200]}"
            ) from None

    def config(self) -> dict[str, Any]:
        """JSON-friendly settings of this MPC as resolved for its model (for a run's
        recorded configuration and the summary): the horizons, formulation and
        compilation in use, the weights and bounds as arrays."""
        settings = self.settings
        return {
            "n_p": self.n_p, "n_c": self.n_c, "period": self.period, "Q": self.Q.tolist(),
            "feature_scaling": settings.feature_scaling,
            "feature_range": None if self.feature_range is None
            else self.feature_range.tolist(),
            "Q_features": self.Q_features.tolist(),
            "R_u": self.R_u.tolist(), "R_du": self.R_du.tolist(),
            "u_min": self.u_min.tolist(), "u_max": self.u_max.tolist(),
            "rk4_substeps": int(settings.rk4_substeps), "map_steps": int(self.map_steps),
            "solver": settings.solver, "qp_solver": settings.qp_solver,
            "formulation": self.formulation,
            "max_iter": int(settings.max_iter), "max_time": settings.max_time,
            "jit": bool(self.jit), "jit_active": bool(self.jit_active),
            "n_state": self.n_state, "n_reduced": self.n_reduced,
        }

    # ------------------------------------------------------------------ solving
    def reset(self, u_prev: Sequence[float] | np.ndarray | None = None) -> None:
        """Forget the warm start and the plan; set the previously applied input."""
        self._plan: _Plan | None = None
        self._lam_x: np.ndarray | None = None
        self._lam_g: np.ndarray | None = None
        u0 = np.zeros(self.n_inputs) if u_prev is None else np.asarray(u_prev, float)
        self.u_prev = np.clip(u0.reshape(self.n_inputs), self.u_min, self.u_max)

    def target_trajectory(self, target: np.ndarray) -> np.ndarray:
        """(n_p, n_features) from a point (n_features,) or a trajectory (n_p, n_features)."""
        target = np.asarray(target, dtype=float)
        if target.shape == (self.n_features,):
            return np.tile(target, (self.n_p, 1))
        if target.shape == (self.n_p, self.n_features):
            return target
        raise ControllerError(
            f"ClusterMPC: target must have shape ({self.n_features},) or "
            f"({self.n_p}, {self.n_features}), got {target.shape}"
        )

    def _latent(self, z0: np.ndarray) -> np.ndarray:
        z0 = np.asarray(z0, dtype=float)
        if z0.size != self.n_state:
            raise ControllerError(
                f"ClusterMPC: latent state has {z0.size} entries, the model has "
                f"{self.n_state} (pass model.encode(x), not the features)")
        return z0.reshape(self.n_state)

    def _held(self, moves: np.ndarray) -> np.ndarray:
        """(n_p, n_u) from (n_c, n_u) moves, holding the last one."""
        index = np.minimum(np.arange(self.n_p), self.n_c - 1)
        return moves[index]

    def _parameters(self, z0: np.ndarray, T: np.ndarray, u_prev: np.ndarray,
                    u_ref: np.ndarray) -> np.ndarray:
        # ca.vec(T) with T (n_f, n_p) is column-major, i.e. numpy (n_p, n_f) in C order.
        return np.concatenate([self.reduced_basis @ z0, T.ravel(), u_ref, u_prev])

    def input_reference(self, u_ref: Sequence[float] | np.ndarray | None) -> np.ndarray:
        """The input reference ``R_u`` weighs the deviation from: ``u_ref`` as
        (n_inputs,), zero for ``None``; a
        [`ControllerError`][crm_cosim.errors.ControllerError] for a wrong size or a
        non-finite entry."""
        if u_ref is None:
            return np.zeros(self.n_inputs)
        u_ref = np.asarray(u_ref, dtype=float).reshape(-1)
        if u_ref.shape != (self.n_inputs,) or not np.all(np.isfinite(u_ref)):
            raise ControllerError(
                f"ClusterMPC: u_ref must be {self.n_inputs} finite number(s), got {u_ref}")
        return u_ref

    def predict(self, z0: np.ndarray, moves: np.ndarray, target: np.ndarray | None = None,
                u_prev: np.ndarray | None = None,
                u_ref: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Predicted features (n_p+1, n_features) and cost of the moves (n_c, n_inputs)."""
        z0 = self._latent(z0)
        T = self.target_trajectory(
            np.zeros(self.n_features) if target is None else target)
        u_prev = self.u_prev if u_prev is None else np.asarray(u_prev, float)
        moves = np.asarray(moves, dtype=float).reshape(self.n_c, self.n_inputs)
        X, cost = self._rollout(moves.ravel(), self._parameters(
            z0, T, u_prev, self.input_reference(u_ref)))
        return np.asarray(X).T, float(cost)

    def solve(self, z0: np.ndarray, target: np.ndarray,
              u_prev: np.ndarray | None = None,
              u_ref: np.ndarray | None = None) -> MPCResult:
        """One MPC step from latent state ``z0`` towards ``target``; updates the warm start.

        ``target`` is a feature point (n_features,) or a trajectory (n_p, n_features).
        ``u_prev`` defaults to the input this MPC applied last (or
        [`reset`][crm_cosim.control.mpc.ClusterMPC.reset]'s value). ``u_ref`` (n_inputs,)
        is the input reference ``R_u`` weighs the deviation from (default zero: ``R_u``
        weighs the input itself); an admissible target's steady input
        ([`SteadyStateVerdict`][crm_cosim.control.steady_state.SteadyStateVerdict]). Never
        raises on a solver failure: see the module docstring for the fallback.
        """
        z0 = self._latent(z0)
        T = self.target_trajectory(target)
        u_ref = self.input_reference(u_ref)
        u_prev = self.u_prev if u_prev is None else np.clip(
            np.asarray(u_prev, float).reshape(self.n_inputs), self.u_min, self.u_max)
        if not (np.all(np.isfinite(z0)) and np.all(np.isfinite(T))):
            return self._fallback(z0, T, u_prev, "invalid_state", 0, 0.0, u_ref)

        p = self._parameters(z0, T, u_prev, u_ref)
        args = self._solver_arguments(p, u_prev)
        max_time = self.settings.max_time
        start = time.perf_counter()
        if self._deadline is not None:
            self._deadline.deadline = start + max_time
        outcome = self._call_solver(args)
        elapsed = time.perf_counter() - start
        status, success = outcome.status, outcome.success
        if max_time is not None and (
                status in ("User_Requested_Stop", "Maximum_WallTime_Exceeded")
                or (success and elapsed > max_time)):
            success, status = False, "time_cap_exceeded"
        if not success:
            return self._fallback(z0, T, u_prev, status, outcome.iterations, elapsed, u_ref)
        moves = np.clip(outcome.moves, self.u_min, self.u_max)
        self._lam_x, self._lam_g = outcome.lam_x, outcome.lam_g
        planned = self._held(moves)
        self._plan = _Plan(planned, states=outcome.states)
        X, cost = self._rollout(moves.ravel(), p)
        u = planned[0].copy()
        self.u_prev = u
        return MPCResult(u, planned, np.asarray(X).T, float(cost), status, True,
                         outcome.iterations, elapsed)

    def _solver_arguments(self, p: np.ndarray, u_prev: np.ndarray) -> dict[str, Any]:
        """Initial guess, bounds and multipliers of one solve: the previous plan shifted
        by one sample (its states too, for multiple shooting), else the previous input
        held (and its rolled-out states)."""
        plan, n_c = self._plan, self.n_c
        if plan is not None:
            guess = plan.inputs[min(plan.offset + 1, self.n_p - 1):]
            guess = np.concatenate([guess, np.repeat(guess[-1:], n_c, axis=0)])
            moves = guess[:n_c]
        else:
            moves = np.tile(u_prev, (n_c, 1))
        moves = np.clip(moves, self.u_min, self.u_max)
        if self.formulation == "single_shooting":
            args: dict[str, Any] = {"x0": moves.ravel(), "p": p,
                                    "lbx": np.tile(self.u_min, n_c),
                                    "ubx": np.tile(self.u_max, n_c)}
            if self._lam_x is not None:
                args["lam_x0"] = self._lam_x
            return args
        size = int(self._s_index[-1, -1]) + 1
        x0, lbx, ubx = np.zeros(size), np.full(size, -np.inf), np.full(size, np.inf)
        x0[self._u_index] = moves
        lbx[self._u_index] = self.u_min
        ubx[self._u_index] = self.u_max
        if plan is not None and plan.states is not None:
            rows = np.minimum(np.arange(plan.offset + 2, plan.offset + 2 + self.n_p), self.n_p)
            x0[self._s_index] = plan.states[rows]
        else:
            x0[self._s_index] = np.asarray(self._trajectory(moves.ravel(), p)).T[1:]
        args = {"x0": x0, "p": p, "lbx": lbx, "ubx": ubx, "lbg": 0.0, "ubg": 0.0}
        if self._lam_x is not None:
            args["lam_x0"] = self._lam_x
        if self._lam_g is not None:  # the costates shifted by one stage, like the states
            n_s = self._n_s
            args["lam_g0"] = np.concatenate([self._lam_g[n_s:], self._lam_g[-n_s:]])
        return args

    def _call_solver(self, args: dict[str, Any]) -> _SolverOutcome:
        """Run the NLP solver and read its statistics; never raises.

        Everything the solver hands back is treated as untrusted: the call itself, its
        ``stats()`` (CasADi 3.8 raises from ``stats()`` after a solve that raised), every
        field of the statistics and the solution's arrays.  Any failure becomes an
        unsuccessful outcome whose status says what went wrong.
        """
        # CasADi writes its warnings (NaN/Inf in an evaluation, failed multipliers, ...)
        # to sys.stderr; they belong to this solve's outcome, not to the user's terminal
        messages = io.StringIO()
        solution: Any = None
        error: str | None = None
        try:
            with contextlib.redirect_stderr(messages):
                solution = self._solver(**args)
        except Exception as exc:  # noqa: BLE001 - e.g. a NaN in a function evaluation
            error = _one_line(exc)
        self.solver_messages = " ".join(messages.getvalue().split())[:500]
        try:
            stats = self._solver.stats()
            if not isinstance(stats, dict):
                raise TypeError(f"stats() returned {type(stats).__name__}, not a dict")
        except Exception as exc:  # noqa: BLE001 - stats() itself may fail
            stats = {}
            if error is None:
                error = f"solver statistics unavailable: {_one_line(exc)}"
        iterations = _int_or_zero(stats.get("iter_count"))
        if error is not None:
            return _SolverOutcome(error, False, iterations)
        if "success" not in stats:
            return _SolverOutcome("solver statistics lack 'success'", False, iterations)
        status = str(stats.get("return_status", "unknown"))
        if not bool(stats["success"]):
            if status == TINY_STEP and self.formulation == "single_shooting":
                return self._checked_tiny_step(solution, args, iterations)
            return _SolverOutcome(status, False, iterations)
        try:
            x = np.asarray(solution["x"], dtype=float).ravel()
            lam_x = np.asarray(solution["lam_x"], dtype=float).ravel()
            if x.size != self._u_index.size + (
                    0 if self.formulation == "single_shooting" else self._s_index.size):
                raise ValueError(f"x has {x.size} entries")
            moves = x[self._u_index]
            states = lam_g = None
            if self.formulation == "multiple_shooting":
                s0 = np.concatenate([args["p"][: self.n_reduced], args["p"][-self.n_inputs:]])
                states = np.vstack([s0, x[self._s_index]])
                lam_g = np.asarray(solution["lam_g"], dtype=float).ravel()
        except Exception as exc:  # noqa: BLE001 - a solution without the expected arrays
            return _SolverOutcome(f"malformed solution: {_one_line(exc)}", False, iterations)
        if not np.all(np.isfinite(x)):
            return _SolverOutcome("non_finite_solution", False, iterations)
        if not np.all(np.isfinite(lam_x)):
            lam_x = None
        if lam_g is not None and not np.all(np.isfinite(lam_g)):
            lam_g = None
        return _SolverOutcome(status, True, iterations, moves, lam_x, states, lam_g)

    def _checked_tiny_step(self, solution: Any, args: dict[str, Any],
                           iterations: int) -> _SolverOutcome:
        """A single-shooting SQP solve that stopped on a tiny step: a success if its point
        satisfies the first-order conditions of the box-constrained NLP.

        sqpmethod tests convergence with the multipliers it was given before it solves
        the QP; from a warm start that is already optimal (typically every move at a
        bound) with the previous solve's multipliers, that test fails, the QP's step is
        zero and it stops with ``Search_Direction_Becomes_Too_Small``.  The projected
        gradient needs no multipliers: each move's gradient must vanish, or point out of
        the bound the move sits on, within the solver's own ``tol_du``.  The multipliers
        kept for the next warm start are then the exact ones (minus the gradient on the
        active bounds).
        """
        failed = _SolverOutcome(TINY_STEP, False, iterations)
        try:
            x = np.asarray(solution["x"], dtype=float).ravel()
            gradient = np.asarray(self._cost_gradient(x, args["p"]), dtype=float).ravel()
        except Exception:  # noqa: BLE001 - no usable point: the failure stands
            return failed
        lower, upper = np.asarray(args["lbx"], float), np.asarray(args["ubx"], float)
        if x.size != self._u_index.size or not np.all(np.isfinite(gradient)) \
                or not np.all(np.isfinite(x)):
            return failed
        at_lower = x <= lower + BOUND_TOLERANCE * np.maximum(1.0, np.abs(lower))
        at_upper = x >= upper - BOUND_TOLERANCE * np.maximum(1.0, np.abs(upper))
        inside = (x >= lower - BOUND_TOLERANCE) & (x <= upper + BOUND_TOLERANCE)
        projected = np.where(at_lower, np.minimum(gradient, 0.0),
                             np.where(at_upper, np.maximum(gradient, 0.0), gradient))
        if not (np.all(inside) and np.max(np.abs(projected), initial=0.0) <= TOL_DU):
            return failed
        lam_x = np.where(at_lower | at_upper, -gradient, 0.0)
        return _SolverOutcome(TINY_STEP_OPTIMAL, True, iterations,
                              x[self._u_index], lam_x)

    def _fallback(self, z0: np.ndarray, T: np.ndarray, u_prev: np.ndarray, status: str,
                  iterations: int, elapsed: float, u_ref: np.ndarray) -> MPCResult:
        """Shifted previous plan while it lasts, else the previous input; clipped."""
        plan = self._plan
        if plan is not None and plan.offset + 1 < self.n_p:
            plan.offset += 1
            planned = plan.inputs[plan.offset:]
            planned = np.concatenate(
                [planned, np.repeat(planned[-1:], self.n_p - planned.shape[0], axis=0)])
            kind = "shifted_plan"
        else:
            self._plan = None
            planned = np.tile(u_prev, (self.n_p, 1))
            kind = "previous_input"
        planned = np.clip(planned, self.u_min, self.u_max)
        self._lam_x = self._lam_g = None
        if np.all(np.isfinite(z0)):
            X, cost = self._rollout(
                planned[: self.n_c].ravel(),
                self._parameters(z0, np.nan_to_num(T), u_prev, u_ref))
            predicted, cost = np.asarray(X).T, float(cost)
        else:
            predicted = np.full((self.n_p + 1, self.n_features), np.nan)
            cost = float("nan")
        u = planned[0].copy()
        self.u_prev = u
        return MPCResult(u, planned, predicted, cost, status, False, iterations, elapsed,
                         fallback=kind)

"""The settings of the control components, validated once:
[`MPCSettings`][crm_cosim.control.settings.MPCSettings] (the
[`ClusterMPC`][crm_cosim.control.mpc.ClusterMPC]'s) and the base every target's settings share.

A settings object is a frozen pydantic model: every attribute is documented once, by its
``description=`` (the scenario schema, ``crm-cosim schema`` and the docs' key table show
the same text), has one default and one name, and is checked when the object is made.  The
scenario's ``[controller]`` table *is* an [`MPCSettings`][crm_cosim.control.settings.MPCSettings]
(its schema class extends it), so a scenario file validates into exactly the object the MPC takes.
The components never rewrite their settings: what they resolve from them (the control horizon for
``n_c = None``, the formulation in use for ``"auto"``, the weights as matrices) lives in
their own attributes.

An invalid value raises pydantic's ``ValidationError``, which `crm_cosim.scenario.load`
puts in the scenario's words and `settings_error` in one line for the components
that take settings by name (``ClusterMPC(model, n_p=0)``, ``make_target("cluster", ...)``).
This module imports neither CasADi nor the models: the scenario schema imports it.
"""

from __future__ import annotations

import re
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    PositiveInt,
    ValidationError,
    field_validator,
    model_validator,
)

from crm_cosim.errors import ControllerError

#: A weight as a scenario writes it: a number, a diagonal or a matrix.
Weight = float | list[float] | list[list[float]]
#: An input bound: one value for every input, or one per input.
Bound = float | list[float]

#: pydantic's names for the members of a union in an error's location (left out of a key)
_MEMBER = re.compile(r"^(constrained-[a-z]+|float|int|bool|str|none|function-.*|"
                     r"[a-z_-]+\[.*\])$")


def settings_error(error: ValidationError, owner: str) -> ControllerError:
    """A [`ControllerError`][crm_cosim.errors.ControllerError] of one line from a pydantic
    validation error: ``"<owner>: <key>: <what was wrong> (got <value>)"``, naming the first
    problem."""
    problems = error.errors()
    first = problems[0]
    key = ".".join(str(part) for part in first["loc"]
                   if isinstance(part, int) or not _MEMBER.match(str(part)))
    if first["type"] == "extra_forbidden":
        text = "unknown setting"
    elif first["type"] == "missing":
        text = "missing required setting"
    else:
        text = re.sub(r"^(Value error|Assertion failed), ", "", str(first["msg"]))
        given = first.get("input")
        if not isinstance(given, dict | list | tuple | np.ndarray):
            text += f" (got {given!r})"
    more = len(problems) - 1
    suffix = f" (and {more} more error{'s' if more > 1 else ''})" if more else ""
    where = f"{key}: " if key else ""
    return ControllerError(f"{owner}: {where}{text}{suffix}")


class Settings(BaseModel):
    """Base of the control components' settings: frozen, unknown keys forbidden.

    Made from Python, a settings object takes its leading attributes (``positional``)
    by position too, e.g. ``ClusterTarget(4)``; an invalid value raises pydantic's
    ``ValidationError`` (a ``ValueError``), as inside a scenario (the components that take
    settings by name, such as ``ClusterMPC(model, n_p=0)``, turn it into a one-line
    [`ControllerError`][crm_cosim.errors.ControllerError]).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    #: attributes that may be given by position when made from Python
    positional: ClassVar[tuple[str, ...]] = ()

    def __init__(self, *args: Any, **values: Any) -> None:
        if len(args) > len(self.positional):
            raise TypeError(f"{type(self).__name__} takes at most {len(self.positional)} "
                            f"positional argument(s), got {len(args)}")
        for name, value in zip(self.positional, args, strict=False):
            if name in values:
                raise TypeError(f"{type(self).__name__} got {name!r} twice")
            values[name] = value
        super().__init__(**values)

    @model_validator(mode="before")
    @classmethod
    def _numpy_as_python(cls, values: Any) -> Any:
        return _plain(values)


def _plain(value: Any) -> Any:
    """numpy arrays and scalars as Python lists and numbers (what the schema types take),
    elsewhere the value itself."""
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if type(value) in (list, tuple):
        return type(value)(_plain(item) for item in value)
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    return value


def _weight_problem(value: Weight) -> str | None:
    """What is wrong with a weight regardless of the model's sizes, else ``None``: every
    entry finite, the weight symmetric and positive semi-definite (a diagonal: no negative
    entry).  Its shape is checked against the model's sizes, where they are known (the
    scenario's cross-checks, the MPC), and so is a matrix that is not square."""
    try:
        array = np.asarray(value, dtype=float)
    except ValueError:  # rows of different lengths: a matter of its shape
        return None
    if array.ndim == 2 and array.shape[0] != array.shape[1]:
        return None
    if not np.all(np.isfinite(array)):
        return "expected finite entries"
    scale = 1e-12 * max(1.0, float(np.abs(array).max(initial=0.0)))
    if array.ndim == 2 and not np.allclose(array, array.T, atol=scale):
        return "expected a symmetric matrix"
    lowest = np.linalg.eigvalsh(array).min(initial=0.0) if array.ndim == 2 \
        else float(np.min(array, initial=0.0))
    if lowest < -scale:
        return "expected a positive semi-definite weight"
    return None


class MPCSettings(Settings):
    """The settings of the cluster-model MPC ([`ClusterMPC`][crm_cosim.control.mpc.ClusterMPC]),
    one attribute per scenario key of ``[controller]``; see each field's description."""

    period: PositiveFloat = Field(0.01, allow_inf_nan=False, description=(
        "MPC sample time (the controller's period), a multiple of step_size."))
    n_p: PositiveInt = Field(10, description="Prediction horizon.")
    n_c: PositiveInt | None = Field(None, description=(
        "Control horizon (default: n_p; not more than n_p)."))
    Q: Weight = Field(1.0, description="State weight: a number, a diagonal list, or a matrix.")
    feature_scaling: Literal["none", "minmax"] = Field("none", description=(
        'Units Q weighs the tracking error in: "none" the features\' own units, "minmax" '
        "each feature's error divided by its range (max - min) over the model's training "
        "data, as the paper's authors track min-max-normalised features (the summary's J "
        "then too)."))
    R_u: Weight = Field(1e-3, description="Input weight: a number, a diagonal list, or a matrix.")
    R_du: Weight = Field(1e-3, description=(
        "Input-change weight: a number, a diagonal list, or a matrix."))
    u_min: Bound = Field(-50.0, description=(
        "Lower input bound (one value, or one per input)."))
    u_max: Bound = Field(50.0, description=(
        "Upper input bound (one value, or one per input)."))
    solver: Literal["sqp", "ipopt"] = Field("sqp", description='"sqp" or "ipopt".')
    qp_solver: str = Field("qrqp", min_length=1, description=(
        'The QP solver of "sqp", one that ships with CasADi: "qrqp" (default), "osqp", '
        '"qpoases", "daqp", "proxqp" or "hpipm" (checked when the controller is built).'))
    formulation: Literal["auto", "single_shooting", "multiple_shooting"] = Field(
        "auto", description=(
            '"single_shooting" (only the inputs are variables, a dense Hessian), '
            '"multiple_shooting" (the predicted states too, the model step as constraints: '
            'the cost grows about linearly with n_p; same optimum) or "auto" (single '
            "shooting below n_p = 20, multiple shooting from 20 on: the faster of the two "
            "there)."))
    jit: bool | None = Field(None, description=(
        "Compile the controller's NLP with the system C compiler (default: for multiple "
        "shooting, a few seconds once, then cached in $CRM_COSIM_CACHE_DIR/mpc; false: "
        "CasADi's virtual machine). Without a working compiler it falls back to the "
        "virtual machine."))
    max_iter: PositiveInt = Field(50, description="Iteration cap per solve.")
    max_time: PositiveFloat | None = Field(None, description=(
        "Time cap per solve in s (default: none)."))
    rk4_substeps: PositiveInt = Field(1, description=(
        "RK4 sub-steps per period (a model of continuous time)."))
    solver_options: dict[str, Any] = Field({}, description=(
        "Extra CasADi nlpsol options merged into the defaults, e.g. { convexify_strategy = "
        '"regularize" } for the SQP or { ipopt = { tol = 1e-6 } } (an unknown option fails '
        "when the controller is built, naming controller)."))

    @field_validator("Q", "R_u", "R_du")
    @classmethod
    def _a_weight(cls, value: Weight) -> Weight:
        problem = _weight_problem(value)
        if problem is not None:
            raise ValueError(problem)
        return value

    @field_validator("u_min", "u_max")
    @classmethod
    def _a_bound(cls, value: Bound) -> Bound:
        if np.any(np.isnan(np.asarray(value, dtype=float))):
            raise ValueError("expected numbers, not NaN")
        return value

    @model_validator(mode="after")
    def _horizons(self) -> MPCSettings:
        if self.n_c is not None and self.n_c > self.n_p:
            raise ValueError(f"n_c ({self.n_c}) must not exceed n_p ({self.n_p})")
        return self

"""How an FMU runs as a plant: [`FMUSettings`][crm_cosim.cosim.settings.FMUSettings], one object for
the scenario and the plant.

A scenario's ``[[plants]]`` table *is* these settings (`PlantSpec` derives from
[`FMUSettings`][crm_cosim.cosim.settings.FMUSettings] and adds what only a scenario knows: the
plant's name and source, its variables, ``images``), and
[`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] takes them as they are: each setting
has one name, one default, one description and one check, here.  The keys are those of the scenario
file: ``kind``, ``integrator``, ``tolerance``, ``integrator_step``, ``isolation``, ``step_timeout``,
``init_timeout``.

In Python, ``integrator`` may also be an [`Integrator`][crm_cosim.cosim.integrators.Integrator]
object (``RK4(step=1e-3)``, a subclass of your own); the names ``"cvode"`` and ``"rk4"``
with ``tolerance`` and ``integrator_step`` are the scenario's way of naming the same objects
([`FMUSettings.make_integrator`][crm_cosim.cosim.settings.FMUSettings.make_integrator]).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    ValidationError,
    model_validator,
)
from pydantic.json_schema import SkipJsonSchema

from crm_cosim.cosim.integrators import RK4, CVode, Integrator
from crm_cosim.errors import FMUError

#: seconds an isolated plant's step may take before its worker is killed as hung, when
#: ``step_timeout`` is not given; far beyond any step of the built-in FMUs (the plate's
#: slowest is a few seconds)
DEFAULT_STEP_TIMEOUT = 300.0

#: the settings that belong to Model Exchange only
_ME_ONLY = ("integrator", "tolerance", "integrator_step")


class FMUSettings(BaseModel):
    """How an FMU runs as a plant: its kind, its Model Exchange integrator, its process.

    Frozen and checked once, at construction (a `pydantic.ValidationError`;
    [`open_fmu_plant`][crm_cosim.cosim.fmu_plant.open_fmu_plant] turns it into a one-line
    [`FMUError`][crm_cosim.errors.FMUError]).  Every attribute is documented in its field's
    ``description``, which is also the scenario key reference.
    """

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)

    kind: Literal["cs", "me"] = Field("cs", description=(
        '"cs" (Co-Simulation) or "me" (Model Exchange, integrated by the plant adapter).'))
    integrator: Literal["cvode", "rk4"] | SkipJsonSchema[Integrator] = Field(
        "cvode", description=(
            'Only with kind = "me": "cvode" (relative tolerance) or "rk4" (fixed step).'))
    tolerance: PositiveFloat = Field(1e-10, description=(
        'Only with kind = "me" and integrator = "cvode": relative tolerance.'))
    integrator_step: PositiveFloat | None = Field(None, description=(
        'Only with kind = "me" and integrator = "rk4": the fixed step (default: the '
        "communication step)."))
    isolation: Literal["none", "process"] = Field("none", description=(
        'Where the FMU runs: "none" (in the run\'s process) or "process" (in a worker '
        "process: a crash, exit() or hang of the FMU fails the run with one line and a "
        "finished log)."))
    step_timeout: PositiveFloat | None = Field(None, description=(
        'Only with isolation = "process": seconds one step may take before the worker is '
        "killed and the run fails as hung (default 300)."))
    init_timeout: PositiveFloat | None = Field(None, description=(
        'Only with isolation = "process": seconds the worker\'s start and the FMU\'s '
        "loading, instantiation and initialisation may take before the worker is killed "
        "and the run fails as hung (default: step_timeout's value, at least 300)."))

    @model_validator(mode="after")
    def _settings_that_apply(self) -> FMUSettings:
        self.check_what_applies()
        return self

    def check_what_applies(self) -> None:
        """Raise ``ValueError`` for a setting that does not apply: an integrator setting
        of a Co-Simulation plant, ``tolerance``/``integrator_step`` beside an integrator
        object (they are its own), ``step_timeout``/``init_timeout`` of a plant that is
        not isolated."""
        defaults = FMUSettings.model_fields
        given = sorted(name for name in _ME_ONLY if getattr(self, name) != defaults[name]
                       .get_default(call_default_factory=True))
        if self.kind == "cs" and given:
            raise ValueError(f"{', '.join(given)} only apply to kind = \"me\" (a "
                             "Co-Simulation FMU integrates itself)")
        if isinstance(self.integrator, Integrator):
            numbers = [name for name in given if name != "integrator"]
            if numbers:
                raise ValueError(f"{', '.join(numbers)} only apply to integrator = \"cvode\" "
                                 "or \"rk4\"; an integrator object has its own "
                                 "(CVode(tolerance=...), RK4(step=...))")
        else:  # each number belongs to one of the named integrators
            owner = {"tolerance": "cvode", "integrator_step": "rk4"}
            for name in given:
                if name in owner and owner[name] != self.integrator:
                    raise ValueError(f"'{name}' only applies to integrator = "
                                     f"\"{owner[name]}\", not \"{self.integrator}\"")
        for name in ("step_timeout", "init_timeout"):
            if getattr(self, name) is not None and self.isolation != "process":
                raise ValueError(f"'{name}' only applies to isolation = \"process\"")

    def make_integrator(self) -> Integrator:
        """The Model Exchange integrator these settings name: the object itself, or
        ``CVode(tolerance=tolerance)`` for ``"cvode"``, ``RK4(step=integrator_step)`` for
        ``"rk4"``.  A plant works on a deep copy of it (one object may serve many plants)."""
        if isinstance(self.integrator, Integrator):
            return self.integrator
        if self.integrator == "rk4":
            return RK4(step=self.integrator_step)
        return CVode(tolerance=self.tolerance)

    @property
    def integrator_label(self) -> str:
        """The integrator's name in a plant's description (``"cvode"``, ``"rk4"``)."""
        integrator = self.integrator
        return integrator.label if isinstance(integrator, Integrator) else integrator

    @property
    def timeout_seconds(self) -> float:
        """``step_timeout``, or its default (`DEFAULT_STEP_TIMEOUT`); ``math.inf``
        is no limit."""
        return DEFAULT_STEP_TIMEOUT if self.step_timeout is None else self.step_timeout

    @property
    def init_timeout_seconds(self) -> float:
        """``init_timeout``, or else as generous as a step
        ([`timeout_seconds`][crm_cosim.cosim.settings.FMUSettings.timeout_seconds]) and at least
        `DEFAULT_STEP_TIMEOUT` (the start includes the worker's own: a few tenths of a second, more
        on a loaded machine, whatever the step takes)."""
        if self.init_timeout is not None:
            return self.init_timeout
        return max(self.timeout_seconds, DEFAULT_STEP_TIMEOUT)

    def in_process(self) -> FMUSettings:
        """These settings with ``isolation = "none"`` (what an isolated plant's worker
        runs), as a plain [`FMUSettings`][crm_cosim.cosim.settings.FMUSettings] (not a scenario
        table)."""
        fields = {name: getattr(self, name) for name in FMUSettings.model_fields}
        fields.update(isolation="none", step_timeout=None, init_timeout=None)
        return FMUSettings(**fields)


#: one line per field for a value it refuses (the plant's lines, as they always were)
_REFUSED = {
    "integrator": "unknown ME integrator {value!r}; use 'cvode' or 'rk4'",
    "isolation": "unknown isolation {value!r}; use 'none' or 'process'",
    "tolerance": "tolerance must be > 0, got {value}",
    "integrator_step": "integrator_step must be > 0, got {value}",
    "step_timeout": "step_timeout must be > 0 seconds (or None), got {value}",
    "init_timeout": "init_timeout must be > 0 seconds (or None), got {value}",
}


def settings_from(settings: FMUSettings | None, options: dict[str, Any],
                  kind_refused: Callable[[Any], str]) -> FMUSettings:
    """``settings`` with ``options`` (fields by name) over them, as one checked
    [`FMUSettings`][crm_cosim.cosim.settings.FMUSettings]; a refused value is a one-line
    [`FMUError`][crm_cosim.errors.FMUError] (``kind_refused(kind)`` for a kind that is not "cs" or
    "me"), an unknown name a ``TypeError``, as for any keyword argument."""
    for name in options:
        if name not in FMUSettings.model_fields:
            raise TypeError(f"open_fmu_plant() got an unexpected keyword argument {name!r}")
    if settings is not None and not options and type(settings) is FMUSettings:
        return settings
    fields = ({name: getattr(settings, name) for name in FMUSettings.model_fields}
              if settings is not None else {})
    fields.update(options)
    try:
        return FMUSettings(**fields)
    except ValidationError as error:
        first = error.errors()[0]
        where = first["loc"][0] if first["loc"] else None
        if where == "kind":
            raise FMUError(kind_refused(first["input"])) from None
        if where in _REFUSED:
            raise FMUError(_REFUSED[str(where)].format(value=first["input"])) from None
        raise FMUError(str(first["msg"]).removeprefix("Value error, ")) from None

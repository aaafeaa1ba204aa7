"""FMUSettings: how an FMU runs, checked once, with the plant's one-line errors; the
resolver picks the plant that runs it (Co-Simulation, Model Exchange, isolated)."""

from __future__ import annotations

import math

import pytest

from crm_cosim.cosim.fmu_plant import (
    CoSimulationPlant,
    ModelExchangePlant,
    open_fmu_plant,
)
from crm_cosim.cosim.integrators import RK4
from crm_cosim.cosim.isolated_plant import IsolatedPlant
from crm_cosim.cosim.orchestrator import Orchestrator
from crm_cosim.cosim.settings import DEFAULT_STEP_TIMEOUT, FMUSettings
from crm_cosim.errors import FMUError

#: settings -> the one line they are refused with (the plant's lines, as before)
REFUSED = [
    (dict(isolation="thread"), "unknown isolation 'thread'; use 'none' or 'process'"),
    (dict(kind="me", integrator="euler"),
     "unknown ME integrator 'euler'; use 'cvode' or 'rk4'"),
    (dict(kind="me", tolerance=-1.0), "tolerance must be > 0, got -1.0"),
    (dict(kind="me", integrator="rk4", integrator_step=0), "integrator_step must be > 0, got 0"),
    (dict(isolation="process", step_timeout=0),
     "step_timeout must be > 0 seconds (or None), got 0"),
    (dict(integrator="rk4", integrator_step=0.1),
     'integrator, integrator_step only apply to kind = "me" (a Co-Simulation FMU '
     "integrates itself)"),
    (dict(step_timeout=5.0), "'step_timeout' only applies to isolation = \"process\""),
    (dict(kind="me", integrator=RK4(step=0.1), tolerance=1e-6),
     'tolerance only apply to integrator = "cvode" or "rk4"; an integrator object has its '
     "own (CVode(tolerance=...), RK4(step=...))"),
    (dict(kind="me", integrator="cvode", integrator_step=0.5),
     "'integrator_step' only applies to integrator = \"rk4\", not \"cvode\""),
    (dict(kind="me", integrator="rk4", tolerance=1e-3),
     "'tolerance' only applies to integrator = \"cvode\", not \"rk4\""),
    (dict(kind="CS"), "unknown kind 'CS'; use 'cs' or 'me'"),
    (dict(kind="SE"), "FMU lorenz-fmi2.fmu does not offer kind 'SE'; it offers: CS, ME"),
]


@pytest.mark.parametrize("options, line", REFUSED, ids=[line[:30] for _, line in REFUSED])
def test_a_refused_setting_is_one_line(options, line, lorenz_fmi2):
    with pytest.raises(FMUError) as refused:
        open_fmu_plant(lorenz_fmi2, "lorenz", **options)
    assert str(refused.value) == line
    if "FMU lorenz" not in line and "unknown kind" not in line:  # the object says the same
        with pytest.raises(ValueError, match="|".join(("Input should", "greater than",
                                                       "only appl", "unknown"))):
            FMUSettings(**options)


def test_an_unknown_setting_is_an_unknown_keyword(lorenz_fmi2):
    with pytest.raises(TypeError, match="unexpected keyword argument 'integrater'"):
        open_fmu_plant(lorenz_fmi2, integrater="rk4")


def test_the_resolver_picks_the_plant_the_settings_name(lorenz_fmi2, lorenz_fmi3):
    assert type(open_fmu_plant(lorenz_fmi2)) is CoSimulationPlant
    assert type(open_fmu_plant(lorenz_fmi3, kind="me")) is ModelExchangePlant
    isolated = open_fmu_plant(lorenz_fmi2, kind="me", isolation="process")
    assert type(isolated) is IsolatedPlant and isolated.worker_pid is None
    assert isolated.description == "Lorenz (FMI 2.0 ME, cvode) from lorenz-fmi2.fmu, in a " \
                                   "worker process"
    # a settings object and options over it; the plant keeps plain settings
    base = FMUSettings(kind="me", integrator="rk4", integrator_step=0.002)
    plant = open_fmu_plant(lorenz_fmi2, settings=base, integrator_step=0.001)
    assert type(plant) is ModelExchangePlant
    assert plant.settings == FMUSettings(kind="me", integrator="rk4", integrator_step=0.001)
    assert open_fmu_plant(lorenz_fmi2, settings=base).settings is base


def test_step_timeout_defaults_and_no_limit(lorenz_fmi2):
    assert FMUSettings(isolation="process").timeout_seconds == DEFAULT_STEP_TIMEOUT == 300.0
    worker_side = FMUSettings(kind="me", isolation="process", step_timeout=5.0).in_process()
    assert worker_side == FMUSettings(kind="me")
    plant = open_fmu_plant(lorenz_fmi2, "lorenz", isolation="process", step_timeout=math.inf)
    with Orchestrator([plant], 0.01) as orchestrator:  # inf: the channel waits unbounded
        orchestrator.run_phase("p", 0.05)
    assert plant.outputs[0] != -8.0

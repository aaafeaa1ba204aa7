"""External FMUs plugged into a scenario by path run the whole pipeline (fit + MPC), exactly
like the built-in ones: the Lorenz FMU copied elsewhere and used as Model Exchange with the
RK4 integrator, and a Van der Pol FMU made with pythonfmu (not written by the project)."""

from __future__ import annotations

import re
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from crm_cosim.builtin import built_in_fmu
from crm_cosim.errors import ScenarioError
from crm_cosim.recording import read_log
from crm_cosim.scenario import load_scenario
from tests.runner.conftest import SHORT_PIPELINE, ShortRun, cli
from tests.runner.logcheck import check_log

LORENZ_ME = """
name = "third_party_lorenz"
step_size = 0.001

[[plants]]
name = "lorenz"
fmu = "plants/ThirdPartyLorenz.fmu"
kind = "me"
integrator = "rk4"
integrator_step = 0.001
start_values = { x0 = -8.0, y0 = 8.0, z0 = 27.0 }

""" + SHORT_PIPELINE


def test_lorenz_fmu_by_path_as_model_exchange_runs_the_pipeline(short_run: ShortRun,
                                                                 tmp_path: Path) -> None:
    (tmp_path / "plants").mkdir()
    shutil.copy(built_in_fmu("lorenz", "2.0"), tmp_path / "plants" / "ThirdPartyLorenz.fmu")
    scenario = tmp_path / "third_party.toml"
    scenario.write_text(LORENZ_ME)
    checked = cli("validate", str(scenario))
    assert checked.returncode == 0 and "ok — 1 plant(s), 3 phase(s), 3.5 s" in checked.stdout
    log = tmp_path / "me.mcap"
    result = cli("run", str(scenario), "--output", str(log), "--quiet")
    assert result.returncode == 0, result.stderr
    assert re.search(r"solves \(failures/fallbacks\) +50 \(0/0\)", result.stdout)
    counts = check_log(log)
    assert counts["/plant/lorenz"] == counts["/crm/state"] == 3501 and counts["/mpc"] == 50
    me, cs = read_log(log), read_log(short_run.log)
    assert me.config["fmus"]["lorenz"]["path"].endswith("plants/ThirdPartyLorenz.fmu")
    # the adapter's RK4 on the ME derivatives = the FMU's own RK4 in CS (same input, step)
    train = slice(0, 2001)
    np.testing.assert_allclose(me.plants["lorenz"].outputs[train],
                               cs.plants["lorenz"].outputs[train], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(me.plants["lorenz"].inputs[train],
                                  cs.plants["lorenz"].inputs[train])
    assert me.model["n_clusters"] == 6 and len(me.model["library_terms"]) == 15
    assert me.metrics["controllers"]["controller"]["solver"]["solves"] == 50
    replay = cli("replay", str(log))  # the logged scenario (kind, integrator) validates again
    assert replay.returncode == 0, replay.stderr
    assert replay.stdout.startswith("scenario third_party_lorenz: completed, 3.5 s simulated")


def test_integrator_keys_only_apply_to_model_exchange(tmp_path: Path) -> None:
    scenario = tmp_path / "cs.toml"
    scenario.write_text(LORENZ_ME.replace('kind = "me"', 'kind = "cs"'))
    with pytest.raises(ScenarioError, match=r"plants\[0\]: integrator, integrator_step only "
                                            r"apply to kind = \"me\""):
        load_scenario(scenario, check_fmus=False)
    spec = load_scenario(scenario, overrides=["plants.lorenz.kind=me"],
                         check_fmus=False).plants[0]
    assert (spec.kind, spec.integrator, spec.integrator_step) == ("me", "rk4", 0.001)
    with pytest.raises(ScenarioError, match=r"'integrator_step' only applies to integrator = "
                                            r"\"rk4\", not \"cvode\""):  # not ignored
        load_scenario(scenario, overrides=["plants.lorenz.kind=me",
                                           "plants.lorenz.integrator=cvode"], check_fmus=False)


VAN_DER_POL = """
name = "van_der_pol"
step_size = 0.01

[[plants]]
name = "vdp"
fmu = "VanDerPol.fmu"
parameters = { mu = 1.0 }

[[phases]]
name = "train"
duration = 10.0
excitation = { type = "schroeder", period = 5.0, n_harmonics = 8, amplitude = 1.0 }

[[phases]]
name = "test"
duration = 2.0
excitation = { type = "sine", amplitude = 1.0, omega = 2.0 }

[[phases]]
name = "control"
duration = 5.0
controller = "controller"

[model]
features = ["x", "v"]
inputs = ["u"]
fit = ["train"]
test = ["test"]
n_clusters = 4
poly_order = 3
k_selection = false

[controller]
period = 0.1
u_min = -5.0
u_max = 5.0
target = { kind = "point", point = [0.0, 0.0] }
"""


def test_pythonfmu_van_der_pol_by_path_is_identified_and_stabilised(tmp_path: Path) -> None:
    from pythonfmu.builder import FmuBuilder

    from tests.cosim.conftest import _PYTHON_FMUS

    source = tmp_path / "vanderpol.py"
    source.write_text(textwrap.dedent(_PYTHON_FMUS["VanDerPol"]))
    FmuBuilder.build_FMU(source, dest=tmp_path)
    scenario = tmp_path / "vdp.toml"
    scenario.write_text(VAN_DER_POL)
    log = tmp_path / "vdp.mcap"
    result = cli("run", str(scenario), "--output", str(log), "--quiet", "--plots",
                 str(tmp_path / "plots"))
    assert result.returncode == 0, result.stderr
    assert len(list((tmp_path / "plots").glob("*.png"))) == 8  # two features: 2-D clusters
    check_log(log)
    recovered = read_log(log)
    model = recovered.metrics["models"]["model"]
    assert model["K"] == 4 and model["test"]["test"]["nrmse"] < 0.05
    control = recovered.metrics["controllers"]["controller"]
    assert control["solver"]["solves"] == 50 and control["solver"]["failures"] == 0
    plant = recovered.plants["vdp"]
    last = plant.t >= 16.5 - 1e-9  # the limit cycle (|x| up to 2) is left for the origin
    assert np.linalg.norm(plant.outputs[last], axis=1).max() < 0.15

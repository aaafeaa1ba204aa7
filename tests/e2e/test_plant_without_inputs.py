"""A plant without inputs (an observation-only FMU, like the FMI Reference FMU VanDerPol):
observe, record, fit an autonomous CRM, predict the test phase, replay and refit."""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import pytest
from mcap.reader import make_reader

from .conftest import cli, no_traceback, one_error_line, sets

_VAN_DER_POL = '''
    from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


    class VanDerPol(Fmi2Slave):
        """x0'' = mu (1 - x0^2) x0' - x0, explicit Euler sub-steps; no inputs."""

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.x0, self.x1, self.mu = 2.0, 0.0, 1.0
            self.register_variable(Real("x0", causality=Fmi2Causality.output))
            self.register_variable(Real("x1", causality=Fmi2Causality.output))
            self.register_variable(Real("mu", causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))

        def do_step(self, current_time, step_size):
            h = step_size / 10
            for _ in range(10):
                self.x0, self.x1 = (self.x0 + h * self.x1,
                                    self.x1 + h * (self.mu * (1 - self.x0 ** 2) * self.x1
                                                   - self.x0))
            return True
'''

#: two free-running phases: no excitation, no controller, a model without inputs
_SCENARIO = '''
name = "van_der_pol"
step_size = 0.01

[[plants]]
name = "oscillator"
fmu = "VanDerPol.fmu"

[[phases]]
name = "observe"
duration = 20.0

[[phases]]
name = "test"
duration = 5.0

[model]
features = ["x0", "x1"]
fit = ["observe"]
test = ["test"]
n_clusters = 4
n_init = 2
poly_order = 3
'''


@pytest.fixture(scope="module")
def oscillator(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with ``VanDerPol.fmu`` (no inputs) and ``van_der_pol.toml``."""
    from pythonfmu.builder import FmuBuilder

    folder = tmp_path_factory.mktemp("no-inputs")
    source = folder / "src" / "vanderpol.py"
    source.parent.mkdir()
    source.write_text(textwrap.dedent(_VAN_DER_POL))
    shutil.move(FmuBuilder.build_FMU(source, dest=source.parent), folder / "VanDerPol.fmu")
    (folder / "van_der_pol.toml").write_text(_SCENARIO)
    return folder


def test_validate_and_run_an_autonomous_model(oscillator: Path) -> None:
    scenario = oscillator / "van_der_pol.toml"
    checked = cli("validate", scenario)
    assert checked.returncode == 0, checked.stderr
    log = oscillator / "run.mcap"
    result = cli("run", scenario, "--output", log, "--quiet")
    no_traceback(result.stdout, result.stderr)
    assert result.returncode == 0, result.stderr
    # x0'' = mu(1-x0^2)x0' - x0 is cubic: order 3 spans it, so 5 s are predicted closely
    assert "test: valid prediction time  the whole 5 s phase" in result.stdout, result.stdout
    nrmse = float(next(line for line in result.stdout.splitlines()
                       if "prediction NRMSE" in line).split()[-1])
    assert nrmse < 1e-3
    with open(log, "rb") as stream:
        reader = make_reader(stream)
        topics = {channel.topic for channel in reader.get_summary().channels.values()}
        plant = [m for _, _, m in reader.iter_messages(topics=["/plant/oscillator"])]
    assert {"/plant/oscillator", "/model", "/crm/state", "/metrics"} <= topics
    assert len(plant) == 2501  # the initial state and every step

    replay = cli("replay", log, "--refit", "--plots", oscillator / "figures")
    assert replay.returncode == 0, replay.stderr
    assert "reproduces the logged model exactly" in replay.stdout
    assert (oscillator / "figures" / "model_test_prediction.png").exists()


@pytest.mark.parametrize("model_type", ["sindyc", "dmdc"])
def test_baselines_fit_without_inputs(oscillator: Path, model_type: str) -> None:
    result = cli("run", oscillator / "van_der_pol.toml", "--no-record", "--quiet",
                 *sets(f"model.type={model_type}"))
    assert result.returncode == 0, result.stderr
    assert f"  model ({model_type})" in result.stdout


@pytest.mark.parametrize(
    ("override", "key", "message"),
    [
        ('phases.observe.excitation={type="sine", amplitude=1.0, omega=1.0}',
         "phases[0].excitation", "no plant input to excite"),
        ('phases.test.controller="controller"', "controller.model",
         "model 'model' has no inputs, so there is nothing to control"),
    ],
    ids=["excitation", "controller"],
)
def test_what_needs_an_input_is_refused_before_the_run(oscillator: Path, override: str,
                                                       key: str, message: str) -> None:
    extra = ['controller.target={kind="point", point=[0.0, 0.0]}'] if "controller" in key \
        else []
    result = cli("run", oscillator / "van_der_pol.toml", "--no-record",
                 *sets(override, *extra))
    one_error_line(result, 2, f"van_der_pol.toml: {key}: {message}")

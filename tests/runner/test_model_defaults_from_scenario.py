"""A scenario's model table means what the same names mean in Python (issue 28): its
``differentiation`` is the models' strategy of that name, and a table that names no
optimizer gets the model's own default; the old key ``derivative`` is a renamed key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crm_cosim.errors import ScenarioError
from crm_cosim.model import SINDYc
from crm_cosim.model.crm import ClusterRegressionModel
from crm_cosim.plate.force_log import SHIPPED_LOG, read_force_log
from crm_cosim.runner.build import build_model
from crm_cosim.runner.fitting import fit_model
from crm_cosim.scenario import load_scenario

SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "plate_replay_fit.toml"
NAMES = (["C_L", "C_L_dot", "C_D"], ["u_jet"])


def spec(*overrides: str):
    return load_scenario(SCENARIO, overrides=list(overrides)).model


@pytest.mark.parametrize("decomposition", ["pinv", "knn"])
def test_differentiation_is_the_models_strategy_of_that_name(decomposition):
    log = read_force_log(SHIPPED_LOG)
    t, X, U = log.time[:200], log.X[:200], log.u_jet[:200, None]
    second = fit_model(spec('model.differentiation="central2"',
                            f'model.decomposition="{decomposition}"'), 0, t, X, U, *NAMES)
    fourth = fit_model(spec(f'model.decomposition="{decomposition}"'), 0, t, X, U, *NAMES)
    in_python = ClusterRegressionModel(n_clusters=10, poly_order=1, optimizer="lstsq",
                                       decomposition=decomposition, random_state=0,
                                       differentiation="central2").fit(
        X, U, t, feature_names=NAMES[0], input_names=NAMES[1])
    np.testing.assert_array_equal(second.coefficients_, in_python.coefficients_)
    assert not np.allclose(second.coefficients_, fourth.coefficients_, rtol=1e-6, atol=0)


def test_the_old_key_is_named_with_its_new_name():
    with pytest.raises(ScenarioError, match=r"model\.derivative: renamed to 'differentiation'"):
        spec('model.derivative="central2"')


def test_a_table_without_an_optimizer_gets_the_models_own():
    unnamed = spec().model_copy(update={"optimizer": None})
    sindyc = build_model(unnamed.model_copy(update={"type": "sindyc"}), 0)
    assert sindyc.optimizer == SINDYc().optimizer == "stlsq"  # STLSQ(threshold=0.05)
    crm = build_model(unnamed, 0)
    assert crm.optimizer == ClusterRegressionModel().optimizer == "lstsq"
    thresholded = build_model(unnamed.model_copy(update={"type": "sindyc", "threshold": 0.2}),
                              0)
    assert type(thresholded.optimizer).__name__ == "STLSQ"
    assert thresholded.optimizer.threshold == 0.2


def test_a_threshold_for_least_squares_is_refused_not_ignored():
    with pytest.raises(ScenarioError, match=r'least squares \("lstsq"\) has none'):
        spec("model.threshold=0.1")  # the scenario names optimizer = "lstsq"


def test_the_model_tables_defaults_are_the_models():
    """One default per setting: each key the model table shares with a model's constructor
    has that constructor's default (``optimizer``: see above; a scenario's ``n_clusters``
    may also be "auto")."""
    import inspect

    from crm_cosim.scenario.schema import ModelSpec

    for model in (ClusterRegressionModel, SINDYc):
        parameters = inspect.signature(model).parameters
        shared = (set(ModelSpec.model_fields) & set(parameters)) - {"optimizer"}
        assert shared, model
        for name in shared:
            assert ModelSpec.model_fields[name].default == parameters[name].default, \
                (model.__name__, name)

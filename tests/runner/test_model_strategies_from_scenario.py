"""A model table's strategies: names (as before) or tables, the model's own strategy objects."""

from __future__ import annotations

from pathlib import Path
from typing import get_args

import pytest

from crm_cosim.errors import ScenarioError
from crm_cosim.model import (
    STLSQ,
    Decomposition,
    DMDc,
    InverseDistance,
    Lasso,
    LeastSquares,
    NearestCentroids,
    Optimizer,
    PseudoInverse,
    SINDYc,
    SparseCoding,
    TruncatedLeastSquares,
)
from crm_cosim.runner.build import build_model
from crm_cosim.scenario import load_scenario
from crm_cosim.scenario.schema import DecompositionTable, OptimizerTable

FIXED_POINT = Path(__file__).resolve().parents[2] / "scenarios" / "lorenz_fixed_point.toml"


def model_of(*overrides: str):
    spec = load_scenario(FIXED_POINT, overrides=list(overrides), check_fmus=False).model
    return spec, build_model(spec, seed=3)


def error_of(*overrides: str) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(FIXED_POINT, overrides=list(overrides), check_fmus=False)
    return info.value.one_line()


def test_names_stay_names_and_tables_become_the_objects() -> None:
    spec, model = model_of()
    assert model.decomposition == "pinv" and model.optimizer == LeastSquares()
    assert spec.model_dump(mode="json")["decomposition"] == "pinv"  # the log's spec as before
    spec, model = model_of('model.decomposition={kind="knn", n_neighbors=5}',
                           'model.optimizer={kind="stlsq", threshold=0.2}')
    assert model.decomposition == NearestCentroids(n_neighbors=5, power=2.0)
    assert model.optimizer == STLSQ(threshold=0.2, max_iter=20)
    assert spec.model_dump(mode="json")["decomposition"] == {"kind": "knn", "n_neighbors": 5,
                                                             "power": 2.0}
    _, model = model_of('model.optimizer="lasso"', "model.threshold=0.01",
                        'model.decomposition={kind="lasso", alpha=0.1}')
    assert model.optimizer == Lasso(alpha=0.01) and model.decomposition == SparseCoding(0.1)
    _, sindy = model_of('model.type="sindyc"', 'model.optimizer="stlsq"', "model.threshold=0.1")
    assert isinstance(sindy, SINDYc) and sindy.optimizer == STLSQ(threshold=0.1)
    _, dmdc = model_of('model.type="dmdc"', "model.rank=2")
    assert isinstance(dmdc, DMDc) and dmdc.optimizer == TruncatedLeastSquares(rank=2)


def test_bad_strategy_tables_are_one_line_each() -> None:
    assert error_of('model.decomposition="svd"').endswith(
        "model.decomposition: expected 'pinv', 'idw', 'knn' or 'lasso' or a table "
        "(got 'svd')")
    assert error_of('model.decomposition={kind="knn", n_neighbors=0}').endswith(
        "model.decomposition.n_neighbors: expected a number > 0 (got 0)")
    assert error_of('model.decomposition={kind="svd"}').endswith(
        "model.decomposition: expected 'kind' to be one of 'pinv', 'idw', 'knn', 'lasso' "
        "(got 'svd')")
    assert error_of('model.optimizer={kind="stlsq"}', "model.threshold=0.1").endswith(
        "give its threshold (stlsq) or alpha (lasso) in the table, not as model.threshold")


@pytest.mark.parametrize(("table", "family"), [(DecompositionTable, Decomposition),
                                               (OptimizerTable, Optimizer)])
def test_the_schema_tables_are_the_strategies_parameters(table, family) -> None:
    """Each table's keys and defaults are its strategy's ``__init__`` parameters."""
    members = {PseudoInverse, InverseDistance, NearestCentroids, SparseCoding, LeastSquares,
               STLSQ, Lasso}
    for spec in get_args(get_args(table)[0]):
        kind = get_args(spec.model_fields["kind"].annotation)[0]
        strategy = family.from_name(kind)
        assert type(strategy) in members
        defaults = strategy.get_params(deep=False)  # from_name: the defaults
        fields = {name: f.default for name, f in spec.model_fields.items() if name != "kind"}
        assert fields == defaults, kind

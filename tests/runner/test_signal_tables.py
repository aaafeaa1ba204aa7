"""A scenario's excitation tables are the signal classes' parameters (issue 28): the same
names and defaults, and a table builds the class its ``type`` names."""

from __future__ import annotations

import inspect
import typing

import numpy as np
import pytest

from crm_cosim.control import excitation
from crm_cosim.runner.build import build_signal
from crm_cosim.scenario import schema

TABLES = typing.get_args(typing.get_args(schema.SignalSpec)[0])


@pytest.mark.parametrize("table", TABLES, ids=lambda t: t.__name__)
def test_each_table_has_its_signals_parameters_and_defaults(table):
    kind = typing.get_args(table.model_fields["type"].annotation)[0]
    signal = excitation.SIGNAL_KINDS[kind]
    parameters = inspect.signature(signal).parameters
    fields = {name: f for name, f in table.model_fields.items() if name != "type"}
    assert set(fields) == set(parameters)
    for name, spec_field in fields.items():
        if kind == "prbs" and name == "seed":  # None: the scenario's seeds.excitation
            assert spec_field.default is None
            continue
        if spec_field.is_required():
            continue
        assert spec_field.default == parameters[name].default, (kind, name)


def test_a_table_builds_its_signal():
    spec = schema.SumSpec(type="sum", terms=[
        schema.SchroederSpec(type="schroeder"), schema.PRBSSpec(type="prbs", hold=0.1)])
    signal = build_signal(spec, seed=7)
    t = np.linspace(0.0, 2.0, 201)
    expected = excitation.SchroederSweep()(t) + excitation.PRBS(hold=0.1, seed=7)(t)
    np.testing.assert_array_equal(signal(t), expected)

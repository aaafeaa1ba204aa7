"""A start value given for an input (``parameters={"u": 7.0}``) applies until something
drives the input, in this process and isolated, FMI 2 and 3, CS and ME (issue 25), as
FMPy's ``start_values`` do; the stair FMUs' ``y`` is their input ``u``."""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest

from crm_cosim.control.excitation import Constant, SignalController
from crm_cosim.cosim import Orchestrator, open_fmu_plant
from tests.cosim.conftest import RecordingObserver
from tests.cosim.stair import build_stair_fmu

RUNS = [(version, kind, isolation) for version in ("2.0", "3.0") for kind in ("cs", "me")
        for isolation in ("none", "process")]


@pytest.fixture(scope="module")
def stair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("stair-starts")
    return {version: build_stair_fmu(folder, version) for version in ("2.0", "3.0")}


@pytest.mark.parametrize(("version", "kind", "isolation"), RUNS)
def test_an_input_start_value_holds_until_it_is_driven(stair: dict[str, Path], version: str,
                                                       kind: str, isolation: str) -> None:
    plant = open_fmu_plant(stair[version], "st", parameters={"u": 7.0}, kind=kind,
                           isolation=isolation)
    assert plant.inputs.tolist() == [7.0]  # before initialisation already
    observer = RecordingObserver()
    with Orchestrator(plant, 0.25, observers=[observer]) as orchestrator:
        orchestrator.start()
        assert plant.outputs[0] == 7.0  # y at t = 0
        orchestrator.run_phase("free", 0.5)  # nothing drives u
        orchestrator.run_phase("driven", 0.5, SignalController("u", Constant(-2.0)))
    rows = np.array(observer.rows["st"])  # t, u, y, x, count
    np.testing.assert_array_equal(rows[:, 2], [7.0, 7.0, -2.0, -2.0])
    np.testing.assert_allclose(rows[:, 3], [1.75, 3.5, 3.0, 2.5])  # x' = u


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_the_start_value_gives_what_fmpy_gives(stair: dict[str, Path], version: str) -> None:
    result = fmpy.simulate_fmu(str(stair[version]), stop_time=1.0, output_interval=0.25,
                               start_values={"u": 7.0}, output=["y", "x"])
    plant = open_fmu_plant(stair[version], "st", parameters={"u": 7.0})
    with Orchestrator(plant, 0.25) as orchestrator:
        orchestrator.run_phase("free", 1.0)
    np.testing.assert_allclose(plant.outputs[:2], [result["y"][-1], result["x"][-1]])


def test_without_a_start_value_the_model_description_s_applies(
        stair: dict[str, Path]) -> None:
    plant = open_fmu_plant(stair["3.0"], "st", parameters={"stop": 5.0})
    assert plant.inputs.tolist() == [0.0]
    with Orchestrator(plant, 0.25) as orchestrator:
        orchestrator.run_phase("free", 0.5)
    assert plant.outputs[0] == 0.0

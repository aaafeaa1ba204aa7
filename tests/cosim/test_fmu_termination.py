"""An FMU that asks to terminate ends the run as a normal end (issue 25): FMI 2 and 3,
Co-Simulation and Model Exchange, in this process and isolated, with the test-only stair
FMUs (tests/cosim/data/stair*.c: the counter reaches ``stop`` at t = stop and the FMU asks
to terminate there)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crm_cosim.cosim import Orchestrator, PlantTerminated, open_fmu_plant
from crm_cosim.cosim.isolation import error_payload, rebuild_error
from tests.cosim.conftest import RecordingObserver
from tests.cosim.stair import build_stair_fmu

RUNS = [(version, kind, isolation) for version in ("2.0", "3.0") for kind in ("cs", "me")
        for isolation in ("none", "process")]
LINE = "plant 'st' ended the run at t=3: the FMU requested termination"


@pytest.fixture(scope="module")
def stair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("stair")
    return {version: build_stair_fmu(folder, version) for version in ("2.0", "3.0")}


def _run(fmu: Path, kind: str, isolation: str, step: float,
         phases: tuple[tuple[str, float], ...] = (("a", 2.0), ("b", 4.0), ("c", 1.0))):
    plant = open_fmu_plant(fmu, "st", parameters={"stop": 3.0}, kind=kind,
                           isolation=isolation)
    observer = RecordingObserver()
    with Orchestrator(plant, step, observers=[observer]) as orchestrator:
        results = [orchestrator.run_phase(name, duration) for name, duration in phases]
    return orchestrator, results, observer


@pytest.mark.parametrize(("version", "kind", "isolation"), RUNS)
def test_termination_at_a_communication_point_ends_the_run_there(
        stair: dict[str, Path], version: str, kind: str, isolation: str) -> None:
    orchestrator, results, observer = _run(stair[version], kind, isolation, 0.2)
    a, b, c = results
    assert (a.steps, a.t_end, a.ended_by) == (10, 2.0, None)
    assert (b.steps, b.t_end, b.ended_by) == (5, pytest.approx(3.0), LINE)
    assert (c.steps, c.t_start, c.t_end, c.ended_by) == (0, b.t_end, b.t_end, LINE)
    stop = orchestrator.termination
    assert isinstance(stop, PlantTerminated)
    assert (stop.plant, stop.t, stop.reason) == ("st", pytest.approx(3.0),
                                                 "the FMU requested termination")
    rows = observer.rows["st"]
    assert len(rows) == 15  # the terminating step is recorded: it reached t = 3
    t, u, y, x, count = rows[-1]
    assert t == pytest.approx(3.0) and count == 3.0  # the outputs at the end
    messages = [(e.level, e.source, e.message, e.details.get("kind"))
                for e in observer.events]
    assert ("info", "st", LINE, "plant_terminated") in messages
    assert ("info", "orchestrator", f"phase 'c' not run: {LINE}", "phase_not_run") \
        in messages
    assert "phase_start:c" not in observer.calls
    assert not [e for e in observer.events if e.level == "error"]
    assert observer.ends == [(pytest.approx(3.0), None)]  # a normal end


@pytest.mark.parametrize(("version", "kind", "isolation"), RUNS)
def test_termination_inside_a_step_ends_the_run_at_the_step_start(
        stair: dict[str, Path], version: str, kind: str, isolation: str) -> None:
    orchestrator, results, observer = _run(stair[version], kind, isolation, 0.4,
                                           (("a", 2.0), ("b", 4.0)))
    assert orchestrator.termination.t == pytest.approx(3.0)  # the FMU's time
    assert results[1].t_end == pytest.approx(2.8)  # the step to 3.2 did not complete
    assert observer.rows["st"][-1][0] == pytest.approx(2.8)
    assert observer.ends == [(pytest.approx(2.8), None)]


def test_the_other_plants_finish_the_step_a_plant_ended(stair: dict[str, Path]) -> None:
    first = open_fmu_plant(stair["2.0"], "st", parameters={"stop": 3.0})
    second = open_fmu_plant(stair["3.0"], "other", kind="me")
    observer = RecordingObserver()
    with Orchestrator([first, second], 0.5, observers=[observer],
                      connections={"st.y": "other.u"}) as orchestrator:
        orchestrator.run_phase("a", 10.0)
    assert orchestrator.time == pytest.approx(3.0)
    assert [len(observer.rows[name]) for name in ("st", "other")] == [6, 6]
    assert observer.rows["other"][-1][0] == pytest.approx(3.0)


def test_without_termination_the_stair_runs_through(stair: dict[str, Path]) -> None:
    plant = open_fmu_plant(stair["3.0"], "st")
    with Orchestrator(plant, 0.5) as orchestrator:
        result = orchestrator.run_phase("a", 5.0)
    assert orchestrator.termination is None and result.ended_by is None
    np.testing.assert_array_equal(plant.outputs, [0.0, 0.0, 5.0])


def test_the_signal_crosses_the_worker_channel() -> None:
    stop = rebuild_error(error_payload(PlantTerminated("p", 1.5, "why")))
    assert isinstance(stop, PlantTerminated)
    assert (stop.plant, stop.t, stop.reason, str(stop)) == (
        "p", 1.5, "why", "plant 'p' ended the run at t=1.5: why")


def test_skipping_a_phase_needs_an_ended_run(stair: dict[str, Path]) -> None:
    from crm_cosim.errors import UsageError

    with Orchestrator(open_fmu_plant(stair["2.0"], "st"), 0.5) as orchestrator, \
            pytest.raises(UsageError, match="only be skipped after a plant ended"):
        orchestrator.skip_phase("a")

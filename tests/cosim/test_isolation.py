"""``isolation = "process"``: the FMU in a worker process.

An isolated plant must do what the in-process one does, value for value (FMI 2.0 and 3.0,
CS and ME with both integrators, parameters, start values, FMU states and their
serialisation, the FMU's own error statuses and NaN outputs), and survive what the
in-process one cannot: a worker that aborts, segfaults, exits, hangs or is killed is a
one-line PlantError here, the worker is reaped (no orphan, no zombie) and nothing is left
behind (no shared memory segment, no extracted FMU).  These tests run the faults inside
the pytest process itself: that it survives them is part of the test.
"""

from __future__ import annotations

import os
import re
import signal
from pathlib import Path

import numpy as np
import pytest

from crm_cosim.cosim.fmu_plant import open_fmu_plant
from crm_cosim.cosim.isolated_plant import IsolatedPlant
from crm_cosim.cosim.orchestrator import Orchestrator
from crm_cosim.cosim.plant import Plant
from crm_cosim.cosim.protocols import Observer
from crm_cosim.errors import FMUError, PlantError
from tests.cosim.conftest import RecordingObserver
from tests.cosim.misbehaving import FAULTS, build_misbehaving_fmu

ME_RK4 = {"kind": "me", "integrator": "rk4", "integrator_step": 0.001}
KINDS = {"cs": {"kind": "cs"}, "me": ME_RK4}


@pytest.fixture(scope="session")
def misbehaving(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_misbehaving_fmu(tmp_path_factory.mktemp("misbehaving"))


def named_shared_memory() -> set[str]:
    """Python's named shared memory blocks (psm_*): the channel's memfd has no name, so a
    new one would be a regression; other names in /dev/shm belong to whatever else runs
    on the machine."""
    if not Path("/dev/shm").is_dir():
        return set()
    return {name for name in os.listdir("/dev/shm") if name.startswith("psm_")}


class _Extraction(Observer):
    """Remembers the folder each plant's FMU was extracted into (made in this process)."""

    def __init__(self, *plants: IsolatedPlant) -> None:
        self.plants, self.folders = plants, []

    def on_start(self, info):
        self.folders = [plant.unzip_dir for plant in self.plants]

    def removed(self) -> bool:
        return bool(self.folders) and all(f and not Path(f).exists() for f in self.folders)


def assert_reaped(pid: int | None) -> None:
    """The worker is gone: not running, not a zombie (a zombie keeps its /proc entry)."""
    assert pid is not None
    assert not Path(f"/proc/{pid}").exists(), Path(f"/proc/{pid}/status").read_text()[:200]


def run(plant: Plant, duration: float = 0.5, step: float = 0.01,
        inputs: list[float] | None = None, observers: tuple[Observer, ...] = ()
        ) -> np.ndarray:
    """Two phases (the second with ``inputs`` set); every step's (t, inputs, outputs)."""
    recorder = RecordingObserver()
    with Orchestrator([plant], step, observers=[recorder, *observers]) as orchestrator:
        orchestrator.run_phase("first", duration)
        if inputs is not None:
            plant.inputs[:] = inputs
        orchestrator.run_phase("second", duration)
    return recorder.array(plant.name)


# ------------------------------------------------------------------ same values


@pytest.mark.parametrize("version, options", [
    ("2.0", {"kind": "cs"}),
    ("2.0", {"kind": "me", "integrator": "cvode", "tolerance": 1e-8}),
    ("2.0", ME_RK4),
    ("3.0", {"kind": "cs"}),
    ("3.0", {"kind": "me", "integrator": "cvode", "tolerance": 1e-8}),
], ids=["fmi2-cs", "fmi2-me-cvode", "fmi2-me-rk4", "fmi3-cs", "fmi3-me-cvode"])
def test_isolated_plant_gives_the_in_process_values_exactly(version, options, lorenz_fmi2,
                                                            lorenz_fmi3):
    path = lorenz_fmi2 if version == "2.0" else lorenz_fmi3
    parameters = {"x0": 2.0, "rho": 26.0}
    rows = {}
    for isolation in ("none", "process"):
        plant = open_fmu_plant(path, "lorenz", parameters=parameters, isolation=isolation,
                               **options)
        rows[isolation] = run(plant, inputs=[3.0])
    # x0 = 2 reached the worker's FMU (default -8): x after the first 0.01 s step
    assert abs(rows["process"][0, 2] - 2.0) < 1.0, rows["process"][0]
    np.testing.assert_array_equal(rows["process"], rows["none"])


def test_isolated_plant_describes_itself_and_checks_names_before_any_worker(lorenz_fmi2):
    plant = open_fmu_plant(lorenz_fmi2, "lorenz", isolation="process")
    assert plant.description.endswith(", in a worker process")
    assert plant.worker_pid is None  # no worker before initialize
    with pytest.raises(FMUError, match="has no parameter or start value named 'sigmaa'"):
        open_fmu_plant(lorenz_fmi2, "lorenz", isolation="process", parameters={"sigmaa": 1.0})
    with pytest.raises(FMUError, match="unknown isolation 'thread'"):
        open_fmu_plant(lorenz_fmi2, "lorenz", isolation="thread")
    with pytest.raises(FMUError, match="step_timeout must be > 0"):
        open_fmu_plant(lorenz_fmi2, "lorenz", isolation="process", step_timeout=0)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_fmu_states_and_their_serialisation_cross_the_process_boundary(version, lorenz_fmi2,
                                                                       lorenz_fmi3):
    path = lorenz_fmi2 if version == "2.0" else lorenz_fmi3
    isolated = open_fmu_plant(path, "lorenz", isolation="process")
    local = open_fmu_plant(path, "local")
    with Orchestrator([isolated, local], 0.01) as orchestrator:
        orchestrator.run_phase("a", 0.3)
        state = isolated.get_state()
        saved = isolated.serialize_state(state)
        at_saved = isolated.outputs.copy()
        np.testing.assert_array_equal(at_saved, local.outputs)
        orchestrator.run_phase("b", 0.3)
        later, at_later = isolated.get_state(), isolated.outputs.copy()
        local_later = local.get_state()
        assert not np.array_equal(at_later, at_saved)
        isolated.set_state(state, 0.3)
        np.testing.assert_array_equal(isolated.outputs, at_saved)
        # the bytes restore anywhere: in the worker, and in an in-process plant
        isolated.set_state(later, 0.6)
        restored = isolated.deserialize_state(saved)
        isolated.set_state(restored, 0.3)
        np.testing.assert_array_equal(isolated.outputs, at_saved)
        local_restored = local.deserialize_state(saved)
        local.set_state(local_restored, 0.3)
        np.testing.assert_array_equal(local.outputs, at_saved)
        # back to t = 0.6 in both, and on together: the run goes on from there
        isolated.set_state(later, 0.6)
        local.set_state(local_later, 0.6)
        np.testing.assert_array_equal(isolated.outputs, at_later)
        for snapshot in (local_restored, local_later):
            local.free_state(snapshot)
        orchestrator.run_phase("c", 0.3)
        for snapshot in (state, later, restored):
            isolated.free_state(snapshot)


# ------------------------------------------------------------------ the FMU's own errors


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("fault", ["error", "nan"])
def test_error_statuses_and_nan_read_exactly_as_in_process(fault, kind, misbehaving):
    messages = {}
    for isolation in ("none", "process"):
        plant = open_fmu_plant(misbehaving, "m", isolation=isolation, **KINDS[kind],
                               parameters={"fault": FAULTS[fault], "fail_at": 0.05})
        with pytest.raises(PlantError) as failure:
            run(plant)
        messages[isolation] = str(failure.value)
        if isolation == "process":
            assert_reaped(plant.worker_pid)
    assert messages["process"] == messages["none"]
    assert ("the model broke at t=0.05" if fault == "error"
            else "output 'y' is nan at t=0.05") in messages["process"]


def test_a_binary_that_will_not_load_is_the_same_fmu_error(tmp_path, lorenz_fmi2):
    import zipfile

    broken = tmp_path / "broken.fmu"
    with zipfile.ZipFile(lorenz_fmi2) as source, zipfile.ZipFile(broken, "w") as target:
        for member in source.namelist():
            data = source.read(member)
            target.writestr(member, b"not a library" if member.endswith(".so") else data)
    messages = {}
    work_dir = os.getcwd()
    for isolation in ("none", "process"):
        plant = open_fmu_plant(broken, "lorenz", isolation=isolation)
        with pytest.raises(FMUError) as failure:
            run(plant)
        # FMPy changes into the binary's (deleted) folder and stays there when loading fails
        assert os.getcwd() == work_dir
        messages[isolation] = re.sub(r"crm-cosim-fmu-[\w-]+", "X", str(failure.value))
    assert messages["process"] == messages["none"]
    assert "cannot load its binary" in messages["process"] and "file too short" in \
        messages["process"]


# ------------------------------------------------------------------ what kills a process

#: fault -> what the error line says (CS: the step from t = 0.04 reaches fail_at = 0.05)
DEATHS = {
    "abort": "plant 'm' crashed at t=0.04 (SIGABRT)",
    "segfault": "plant 'm' crashed at t=0.04 (SIGSEGV)",
    "exit": "plant 'm' exited with status 3 at t=0.04",
    "hang": "plant 'm' did not finish its step at t=0.04 within 1 s (step_timeout): its "
            "worker was killed",
}


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("fault", list(DEATHS))
def test_a_worker_that_dies_is_one_plant_error_and_leaves_nothing(fault, kind, misbehaving):
    before = named_shared_memory()
    recorder = RecordingObserver()
    plant = open_fmu_plant(misbehaving, "m", isolation="process", step_timeout=1.0,
                           parameters={"fault": FAULTS[fault], "fail_at": 0.05,
                                 "hang_seconds": 60.0}, **KINDS[kind])
    extraction = _Extraction(plant)
    with pytest.raises(PlantError) as failure:
        with Orchestrator([plant], 0.01, observers=[recorder, extraction]) as orchestrator:
            orchestrator.run_phase("p", 0.5)
    assert str(failure.value) == DEATHS[fault]
    assert "\n" not in str(failure.value)
    assert recorder.ends[0][0] == pytest.approx(0.04)  # the run ended at the failed step
    errors = [e for e in recorder.events if e.level == "error"]
    assert errors and errors[0].message == DEATHS[fault] and errors[0].source == "m"
    assert_reaped(plant.worker_pid)
    assert extraction.removed() and named_shared_memory() <= before


class _Killer(Observer):
    """Kills the worker of ``plant`` from outside after the step that ends at ``at``."""

    def __init__(self, plant: IsolatedPlant, at: float) -> None:
        self.plant, self.at, self.done = plant, at, False

    def on_step(self, t, plant, inputs, outputs):
        if not self.done and t >= self.at - 1e-9:
            self.done = True
            os.kill(self.plant.worker_pid, signal.SIGKILL)


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_worker_killed_from_outside_is_named_as_killed(kind, misbehaving):
    before = named_shared_memory()
    plant = open_fmu_plant(misbehaving, "m", isolation="process", **KINDS[kind])
    extraction = _Extraction(plant)
    with pytest.raises(PlantError) as failure:
        with Orchestrator([plant], 0.01, observers=[_Killer(plant, 0.1),
                                                    extraction]) as orchestrator:
            orchestrator.run_phase("p", 0.5)
    assert re.fullmatch(r"plant 'm' was killed at t=0\.1 \(SIGKILL\)", str(failure.value))
    assert_reaped(plant.worker_pid)
    assert extraction.removed() and named_shared_memory() <= before


def test_a_finished_run_stops_its_worker(lorenz_fmi2):
    before = named_shared_memory()
    plant = open_fmu_plant(lorenz_fmi2, "lorenz", isolation="process")
    extraction = _Extraction(plant)
    run(plant, duration=0.05, observers=(extraction,))
    assert_reaped(plant.worker_pid)
    assert extraction.removed() and named_shared_memory() <= before
    with pytest.raises(PlantError, match="has no worker"):
        plant.get_state()


def test_connected_isolated_plants_equal_connected_in_process_ones(lorenz_fmi2):
    """Two Lorenz FMUs, A.x driving B.u, each in its own worker: the same steps as the
    in-process pair (connections write straight into the shared block)."""
    rows = {}
    for isolation in ("none", "process"):
        plants = [open_fmu_plant(lorenz_fmi2, name, isolation=isolation) for name in "AB"]
        recorder = RecordingObserver()
        with Orchestrator(plants, 0.01, connections={"A.x": "B.u"},
                          observers=[recorder]) as orchestrator:
            orchestrator.run_phase("p", 0.5)
        rows[isolation] = (recorder.array("A"), recorder.array("B"))
        if isolation == "process":
            assert len({p.worker_pid for p in plants}) == 2
            for plant in plants:
                assert_reaped(plant.worker_pid)
    for isolated, local in zip(rows["process"], rows["none"], strict=True):
        np.testing.assert_array_equal(isolated, local)
    assert np.abs(rows["process"][1][:, 1]).max() > 1.0  # B's input is A's x

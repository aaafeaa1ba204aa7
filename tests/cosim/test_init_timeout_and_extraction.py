"""Initialisation under a timeout when isolated (``init_timeout``), and no extraction
folder left behind: not by an orchestrator never closed, and not for long by a killed run
(the next plant removes the folders of processes that are gone) (issue 25)."""

from __future__ import annotations

import gc
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from crm_cosim.cosim import FMUSettings, Orchestrator, open_fmu_plant
from crm_cosim.cosim.extraction import PREFIX, extraction_folder, remove_stale_folders
from crm_cosim.errors import FMUError, PlantError
from tests.cosim.stair import build_stair_fmu

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def stair(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("stair-init")
    return {version: build_stair_fmu(folder, version) for version in ("2.0", "3.0")}


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_a_hanging_initialisation_is_killed_after_init_timeout(stair: dict[str, Path],
                                                               version: str) -> None:
    plant = open_fmu_plant(stair[version], "st", parameters={"init_hang": 120.0},
                           isolation="process", init_timeout=3.0)
    started = time.perf_counter()
    with pytest.raises(PlantError) as caught, Orchestrator(plant, 0.5) as orchestrator:
        orchestrator.start()
    assert time.perf_counter() - started < 30.0
    assert caught.value.one_line() == ("plant 'st' did not finish its initialisation at t=0 "
                                       "within 3 s (init_timeout): its worker was killed")
    assert plant.unzip_dir is None  # the extraction folder went with the plant


def test_a_slow_initialisation_within_init_timeout_runs(stair: dict[str, Path]) -> None:
    plant = open_fmu_plant(stair["3.0"], "st", parameters={"init_hang": 0.5, "u": 1.0},
                           isolation="process", init_timeout=20.0, step_timeout=5.0)
    with Orchestrator(plant, 0.5) as orchestrator:
        orchestrator.run_phase("a", 1.0)
    assert plant.outputs.tolist() == [1.0, 1.0, 1.0]


def test_init_timeout_defaults_to_the_step_timeout_and_at_least_300_s() -> None:
    assert FMUSettings(isolation="process").init_timeout_seconds == 300.0
    assert FMUSettings(isolation="process", step_timeout=900.0).init_timeout_seconds == 900.0
    assert FMUSettings(isolation="process", step_timeout=1.0).init_timeout_seconds == 300.0
    assert FMUSettings(isolation="process", step_timeout=42.0,
                       init_timeout=7.0).init_timeout_seconds == 7.0
    assert FMUSettings(isolation="process").in_process().init_timeout is None


def test_init_timeout_is_refused_where_it_does_not_apply(stair: dict[str, Path]) -> None:
    with pytest.raises(FMUError, match="^'init_timeout' only applies to isolation = "
                       '"process"$'):
        open_fmu_plant(stair["2.0"], "st", init_timeout=5.0)
    with pytest.raises(FMUError, match=r"^init_timeout must be > 0 seconds \(or None\), "
                       "got 0$"):
        open_fmu_plant(stair["2.0"], "st", isolation="process", init_timeout=0)


def _folders() -> set[str]:
    import tempfile

    return {p.name for p in Path(tempfile.gettempdir()).glob(f"{PREFIX}*")}


@pytest.mark.parametrize("isolation", ["none", "process"])
def test_a_dropped_orchestrator_leaves_no_folder(stair: dict[str, Path],
                                                 isolation: str) -> None:
    plant = open_fmu_plant(stair["2.0"], "st", isolation=isolation)
    orchestrator = Orchestrator(plant, 0.5)
    orchestrator.start()
    folder = plant.unzip_dir
    assert folder and Path(folder).name.startswith(f"{PREFIX}{os.getpid()}-")
    assert Path(folder).is_dir()
    del plant, orchestrator
    gc.collect()
    assert not Path(folder).exists()


_NEVER_CLOSED = '''
    import sys
    from crm_cosim.cosim import Orchestrator, open_fmu_plant
    plant = open_fmu_plant(sys.argv[1], "st", isolation=sys.argv[2])
    orchestrator = Orchestrator(plant, 0.5)
    orchestrator.run_phase("a", 1.0)
    print(plant.unzip_dir, flush=True)
    if sys.argv[3] == "hang":
        import time
        time.sleep(600)
    _keep = (plant, orchestrator)  # alive at exit: never closed
'''


def _script(tmp_path: Path, fmu: Path, isolation: str, how: str) -> subprocess.Popen[str]:
    script = tmp_path / "never_closed.py"
    script.write_text(textwrap.dedent(_NEVER_CLOSED))
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, str(script), str(fmu), isolation, how],
                            env=env, stdout=subprocess.PIPE, text=True)


@pytest.mark.parametrize("isolation", ["none", "process"])
def test_an_orchestrator_never_closed_leaves_no_folder_at_exit(
        stair: dict[str, Path], tmp_path: Path, isolation: str) -> None:
    process = _script(tmp_path, stair["3.0"], isolation, "exit")
    folder = process.stdout.readline().strip()
    assert process.wait(timeout=60) == 0
    assert folder.startswith(str(Path(folder).parent / f"{PREFIX}{process.pid}-"))
    assert not Path(folder).exists()


@pytest.mark.parametrize("isolation", ["none", "process"])
def test_a_killed_run_s_folder_goes_at_the_next_start(stair: dict[str, Path],
                                                      tmp_path: Path, isolation: str) -> None:
    process = _script(tmp_path, stair["2.0"], isolation, "hang")
    folder = Path(process.stdout.readline().strip())
    assert folder.is_dir()
    process.send_signal(signal.SIGKILL)
    process.wait(timeout=30)
    assert folder.is_dir()  # nothing ran in the killed process
    plant = open_fmu_plant(stair["2.0"], "st")  # the next start
    with Orchestrator(plant, 0.5) as orchestrator:
        orchestrator.start()
        assert not folder.exists()


def test_only_folders_of_processes_that_are_gone_are_removed(tmp_path: Path) -> None:
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        gone = subprocess.Popen([sys.executable, "-c", "pass"])
        gone.wait()
        alive = tmp_path / f"{PREFIX}{sleeper.pid}-abc"
        stale = tmp_path / f"{PREFIX}{gone.pid}-def"
        old_style = tmp_path / f"{PREFIX}xyz"  # no owner in its name: never touched
        other = tmp_path / "something-else"
        for folder in (alive, stale, old_style, other):
            folder.mkdir()
            (folder / "file").write_text("x")
        assert remove_stale_folders(tmp_path) == [stale]
        assert {p.name for p in tmp_path.iterdir()} == {alive.name, old_style.name,
                                                        other.name}
    finally:
        sleeper.kill()
        sleeper.wait()


def test_an_extraction_folder_goes_with_its_owner() -> None:
    class Owner:
        pass

    owner = Owner()
    folder = Path(extraction_folder(owner))
    assert folder.is_dir() and folder.name in _folders()
    del owner
    gc.collect()
    assert not folder.exists()

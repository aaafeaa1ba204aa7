"""The shipped scenarios work from an installed package: the wheel carries ``scenarios/``
(as ``crm_cosim/scenarios``) and the shipped force log; ``crm-cosim scenarios`` lists and
copies them; ``crm-cosim run NAME`` finds one by name; a copy runs from any folder."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from tests.e2e.conftest import ROOT, SHORT, cli, one_error_line, sets

SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))
SWEEPS = sorted((ROOT / "scenarios" / "sweeps").glob("*.toml"))


def _source_files() -> list[str]:
    """The checkout's files as git sees them (tracked, or new and not ignored)."""
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                            cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout: the wheel is built from git's list of files")
    return [line for line in listed.stdout.splitlines() if (ROOT / line).is_file()]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A wheel built by ``pip wheel --no-deps`` from a copy of the checkout's files."""
    work = tmp_path_factory.mktemp("wheel")
    source = work / "source"
    for name in _source_files():
        target = source / name
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / name, target)
    built = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q",
                            "-w", str(work / "dist"), str(source)],
                           capture_output=True, text=True, timeout=300)
    assert built.returncode == 0, built.stdout + built.stderr
    (found,) = (work / "dist").glob("crm_cosim-*.whl")
    return found


@pytest.fixture(scope="module")
def installed(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The wheel unpacked as site-packages would hold it (put first on the path)."""
    site = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(site)
    return site


def installed_cli(site: Path, *args: str | Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    """``python -m crm_cosim ARGS`` importing the unpacked wheel, not the checkout."""
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run([sys.executable, "-m", "crm_cosim", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=120)


def test_the_wheel_carries_every_shipped_scenario_and_the_force_log(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
    for path in SCENARIOS + SWEEPS:
        inside = "crm_cosim/scenarios/" + path.relative_to(ROOT / "scenarios").as_posix()
        assert inside in names, inside
    assert "crm_cosim/plate/data/plate_force_log.csv" in names


def test_an_installed_package_lists_copies_and_runs_by_name(installed: Path,
                                                            tmp_path: Path) -> None:
    listed = installed_cli(installed, "scenarios", cwd=tmp_path)
    assert listed.returncode == 0, listed.stderr
    for path in SCENARIOS:
        document = tomllib.loads(path.read_text())
        line = next(line for line in listed.stdout.splitlines()
                    if line.split()[:1] == [document["name"]])
        assert document["description"] in line
    assert "sweeps/lorenz_training_time" in listed.stdout
    # the replayed log is found by its name inside the installed package
    found = installed_cli(installed, "validate", "plate_replay_fit", cwd=tmp_path)
    assert found.returncode == 0 and "plate_replay_fit: ok" in found.stdout, found.stderr
    copied = installed_cli(installed, "scenarios", "--copy", "all", "-o", "mine", cwd=tmp_path)
    assert copied.returncode == 0, copied.stderr
    for path in SCENARIOS + SWEEPS:
        assert (tmp_path / "mine" / path.relative_to(ROOT / "scenarios")).is_file(), path
    again = installed_cli(installed, "validate", "mine/plate_replay_fit.toml", cwd=tmp_path)
    assert again.returncode == 0, again.stderr


def test_run_finds_a_shipped_scenario_by_name(tmp_path: Path) -> None:
    result = cli("run", "lorenz_fixed_point", *sets(*SHORT), "--no-record", "--quiet",
                 cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert "lorenz_fixed_point" in result.stdout and "completed" in result.stdout


def test_an_existing_path_wins_over_a_shipped_name(tmp_path: Path) -> None:
    own = tmp_path / "lorenz_hopping"  # a file of that name in the working directory
    own.write_text('step_size = "not a number"\n')
    one_error_line(cli("validate", "lorenz_hopping", cwd=tmp_path), 2, "step_size")


def test_a_mistyped_shipped_name_gets_a_suggestion(tmp_path: Path) -> None:
    one_error_line(cli("run", "lorenz_hoping", cwd=tmp_path), 2,
                   "did you mean 'lorenz_hopping'?", "crm-cosim scenarios")
    one_error_line(cli("scenarios", "--copy", "lorenz_hoping", cwd=tmp_path), 2,
                   "did you mean 'lorenz_hopping'?")


def test_copy_one_refuses_to_overwrite_without_force(tmp_path: Path) -> None:
    first = cli("scenarios", "--copy", "lorenz_hopping", "-o", tmp_path / "a")
    assert first.returncode == 0, first.stderr
    copy = tmp_path / "a" / "lorenz_hopping.toml"
    assert copy.read_text() == (ROOT / "scenarios" / "lorenz_hopping.toml").read_text()
    one_error_line(cli("scenarios", "--copy", "lorenz_hopping", "-o", tmp_path / "a"), 2,
                   "exists already", "--force")
    forced = cli("scenarios", "--copy", "lorenz_hopping", "-o", tmp_path / "a", "--force")
    assert forced.returncode == 0, forced.stderr
    sweep = cli("scenarios", "--copy", "sweeps/plate_actuator", "-o", tmp_path / "b")
    assert sweep.returncode == 0 and (tmp_path / "b" / "sweeps" / "plate_actuator.toml").is_file()


def test_output_without_copy_is_a_usage_error(tmp_path: Path) -> None:
    one_error_line(cli("scenarios", "-o", tmp_path), 2, "--copy")


def test_run_help_names_the_shipped_scenarios() -> None:
    shown = cli("run", "--help").stdout
    assert "see scenarios/" not in shown
    assert "shipped" in shown and "crm-cosim scenarios" in shown
